"""The robot worker's evaluation (ens3/worker/robot/robot_worker.py), in memory: an emulated Khepera behind
the link, no zenoh. The zenoh side is tests/integration/test_robot.py."""

from __future__ import annotations

import json
import os
import threading
from typing import Any

import pytest
import serial

from ens3.common.errors import Ens3Error
from ens3.common.messages import JobSpec, LeasedJob
from ens3.common.robot import RobotConfig
from ens3.common.task import TaskConfig
from ens3.worker.robot.emulator import EmulatedKhepera
from ens3.worker.robot.protocol import KheperaLink, LinkError, SerialSettings
from ens3.worker.robot.reposition import RepositionSettings
from ens3.worker.robot.robot_worker import Fatal, RobotEvaluator, open_robot, wait_for_enter
from tests.worker.robot.fakes import ScriptedPort
from tests.worker.robot.test_emulator import EmulatorPort, FakeBody

FAST = RobotConfig(dt=0.001)  # the control step of the jobs here: 30 steps in 30 ms


def _genome(left: float = 0.5, right: float = 0.5, inputs: int = 8) -> dict[str, Any]:
    """No synapses: the wheels run at tanh(bias) from the first step on."""
    return {"format": "ens3.network/1", "inputs": inputs, "outputs": 2,
            "neurons": [{"id": inputs, "bias": left}, {"id": inputs + 1, "bias": right}]}


def _job(job_id: int = 7, steps: int = 30, trace: bool = True, **spec: Any) -> LeasedJob:
    payload = {"genome": _genome(), "world": {}, "robot": FAST.model_dump(mode="json"),
               "task": TaskConfig(steps=steps).model_dump(mode="json"), "seed": 11,
               "steps": steps, "trace": trace, **spec}
    return LeasedJob(job_id=job_id, deadline=0.0, target="robot",
                     spec=JobSpec.model_validate(payload))


class DyingPort(EmulatorPort):
    """The emulator's far end, until the cable is pulled after ``writes`` commands."""

    def __init__(self, emulator: EmulatedKhepera, writes: int) -> None:
        super().__init__(emulator)
        self.left = writes

    def write(self, data: bytes, /) -> int:
        self.left -= 1
        if self.left < 0:
            raise serial.SerialException("device disconnected")
        return super().write(data)


def _evaluator(
    port: EmulatorPort | None = None, **kw: Any
) -> tuple[RobotEvaluator, EmulatedKhepera, list[str]]:
    emu = port.emulator if port is not None else EmulatedKhepera(FakeBody())
    lines: list[str] = []
    link = KheperaLink(port or EmulatorPort(emu))
    kw.setdefault("between", "none")
    return RobotEvaluator(link, threading.Event(), out=lines.append, **kw), emu, lines


def _speeds(emu: EmulatedKhepera) -> list[tuple[int, int]]:
    return [(left, right) for _, left, right in emu.speed_log]


def test_a_job_runs_on_the_robot_and_returns_its_trace() -> None:
    """The result is the robot's (target robot, the steps run) with a JSON-able trace of every
    step; the wheels got round(tanh(0.5)·10) = 5 units and the motors ended stopped."""
    evaluate, emu, lines = _evaluator()
    result = evaluate(_job(steps=30))
    assert result.error is None and result.target == "robot"
    assert (result.steps, result.bumped) == (30, False)
    assert result.fitness == pytest.approx(30 * 2 * 0.4621, rel=1e-3)  # k1·(m1+m2), no turn
    trace = result.trace
    assert trace is not None and trace["format"] == "ens3.trace/1" and trace["steps"] == 30
    assert len(trace["proximity"]) == 30 and "pose" not in trace  # a real robot has no pose
    assert json.loads(json.dumps(trace, allow_nan=False)) == trace
    assert _speeds(emu)[0] == (5, 5) and _speeds(emu)[-1] == (0, 0)
    assert lines == [lines[0]] and lines[0].startswith("job 7: fitness 27.73, 30 steps")


def test_no_trace_unless_the_job_asks() -> None:
    """A job with trace=False gets a result without one."""
    evaluate, _, _ = _evaluator()
    assert evaluate(_job(trace=False)).trace is None


def test_a_bad_job_fails_alone() -> None:
    """A payload that is no genome, or a network that does not fit the task, fails that job
    (an error result) and nothing else: the worker goes on, the robot never moved."""
    evaluate, emu, _ = _evaluator()
    bad = evaluate(_job(genome={"inputs": "many"}))
    unfit = evaluate(_job(genome=_genome(inputs=16)))
    assert bad.error is not None and bad.error.startswith("bad job: inputs")
    assert unfit.error is not None and "16 inputs" in unfit.error
    assert evaluate.fatal is None and not evaluate.stop.is_set()
    assert _speeds(emu) == []


def test_a_lost_link_fails_the_job_and_stops_the_worker() -> None:
    """The cable pulled mid-episode for good: the job gets an error result (the coordinator
    retries it), the robot does not answer the probe, ``fatal`` says why and the worker's stop
    is set."""
    emu = EmulatedKhepera(FakeBody())
    evaluate, _, lines = _evaluator(DyingPort(emu, writes=12), recover_s=0.0)
    result = evaluate(_job())
    assert result.error is not None and "device disconnected" in result.error
    assert evaluate.fatal is not None and "device disconnected" in evaluate.fatal
    assert evaluate.stop.is_set()
    assert lines[-1].startswith("job 7: failed: robot link failed")


class GlitchPort(EmulatorPort):
    """The emulator's far end with the cable out for writes ``start`` .. ``start + length - 1``:
    those commands never arrive and nothing answers them (the read times out)."""

    def __init__(self, emulator: EmulatedKhepera, start: int, length: int) -> None:
        super().__init__(emulator)
        self.writes, self.start, self.length = 0, start, length

    def write(self, data: bytes, /) -> int:
        self.writes += 1
        if self.start <= self.writes < self.start + self.length:
            return len(data)
        return super().write(data)


def test_the_worker_serves_on_when_the_link_comes_back() -> None:
    """A glitch longer than one exchange's tries fails the episode at hand; the robot answers
    the probe that follows, so the motors are stopped, the worker is not stopped, and the next
    job runs to its end."""
    emu = EmulatedKhepera(FakeBody())
    port = GlitchPort(emu, start=10, length=8)  # 4 tries of one command, 4 of the stop
    evaluate, _, lines = _evaluator(port)
    failed = evaluate(_job(7))
    assert failed.error is not None and "no reply" in failed.error
    assert evaluate.fatal is None and not evaluate.stop.is_set()
    assert any("answers again" in line for line in lines)
    assert _speeds(emu)[-1] == (0, 0)  # the probe stopped the motors
    ok = evaluate(_job(8))
    assert ok.error is None and ok.steps == 30


def test_prompt_comes_before_every_episode() -> None:
    """With ``prompt`` the operator is asked before each episode, the first one too."""
    asked: list[str] = []
    evaluate, _, _ = _evaluator(between="prompt", prompt=asked.append)
    evaluate(_job(1))
    evaluate(_job(2))
    assert [a.split(":")[0] for a in asked] == ["job 1", "job 2"]
    assert "place the robot" in asked[0]


def test_a_stop_during_the_prompt_runs_no_episode() -> None:
    """SIGINT while waiting for the operator (the stop flag) unwinds; the robot never moved,
    and ``current`` still names the job for the worker's last line."""
    stop = threading.Event()
    evaluate, emu, _ = _evaluator(between="prompt", prompt=lambda _: stop.set())
    evaluate.stop = stop
    with pytest.raises(KeyboardInterrupt):
        evaluate(_job(3))
    assert _speeds(emu) == [] and evaluate.current == 3


def test_reposition_comes_between_episodes_only() -> None:
    """With ``reposition`` the first episode starts where the robot stands; before the second
    the robot backs off (negative speeds) and turns, then stops."""
    moves = RepositionSettings(back_time=0.005, min_turn=20, max_turn=20)
    evaluate, emu, _ = _evaluator(between="reposition", moves=moves)
    evaluate(_job(1, steps=5))
    first = _speeds(emu)
    assert all(left >= 0 and right >= 0 for left, right in first)
    evaluate(_job(2, steps=5))
    between = _speeds(emu)[len(first):-6]  # the second episode: 5 steps and its stop
    assert between[0] == (-5, -5) and (0, 0) in between
    assert any(left == -right != 0 for left, right in between)  # the turn on the spot


def test_wait_for_enter_returns_on_a_line() -> None:
    """A line on the stream (the operator pressed Enter) ends the wait."""
    read, write = os.pipe()
    with os.fdopen(read) as stream, os.fdopen(write, "w") as sink:
        sink.write("\n")
        sink.flush()
        shown: list[str] = []
        wait_for_enter("place it", threading.Event(), stream, out=shown.append)
    assert shown == ["place it"]


def test_wait_for_enter_gives_way_to_stop_and_to_eof() -> None:
    """A set stop flag raises KeyboardInterrupt; a closed stdin is fatal (nobody to ask)."""
    read, write = os.pipe()
    stop = threading.Event()
    stop.set()
    with os.fdopen(read) as stream:
        with pytest.raises(KeyboardInterrupt):
            wait_for_enter("?", stop, stream, out=lambda _: None)
        os.close(write)
        with pytest.raises(Fatal, match="stdin closed"):
            wait_for_enter("?", threading.Event(), stream, out=lambda _: None)


def test_open_robot_refuses_a_port_that_is_no_robot() -> None:
    """Opening asks the firmware's version: a port that only echoes (no Khepera) is refused."""
    with pytest.raises(LinkError, match="loop://"):
        open_robot(SerialSettings(port="loop://", timeout=0.05, retries=0))


def test_unknown_between_is_refused() -> None:
    """Only prompt, reposition and none exist."""
    with pytest.raises(Ens3Error, match="prompt, reposition, none"):
        RobotEvaluator(KheperaLink(ScriptedPort([])), threading.Event(), "sometimes")  # type: ignore[arg-type]
