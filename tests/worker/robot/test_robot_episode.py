"""Episodes on the emulated robot: the motors end stopped (D,0,0) on every way out.

Each test runs ``ens3 robot-emulator`` as a separate process on a real pty and checks its D log:
the last D command it received must be 0,0 — after a normal end, a bump, an exception in the
loop, SIGINT/SIGTERM to a robot-episode process, and (as far as a dead link allows) a lost link.
"""

from __future__ import annotations

import json
import signal
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from ens3.common.network import Genome, Network, save_genome
from ens3.common.robot import RobotConfig
from ens3.common.task import TaskConfig
from ens3.worker.episode import run_episode
from ens3.worker.robot.episode import run_robot_episode
from ens3.worker.robot.khepera import KheperaBody, motors_guard
from ens3.worker.robot.protocol import KheperaLink, LinkError
from tests.worker.robot.procs import (
    Emulator,
    emulator,
    ens3_command,
    read_line,
    stop_process,
    wait_for,
)

FAST = RobotConfig(dt=0.01)  # the client's control step; the emulator runs 10x too
SPEEDUP = "10"
OPEN = """
name = "big"
arena = { width = 3000, height = 3000 }
starts = [ { pose = [1500, 1500, 0] } ]
"""
CORRIDOR = """
name = "short"
arena = { width = 300, height = 120 }
starts = [ { pose = [60, 60, 0] } ]
"""


def _genome(bias: float) -> Genome:
    """No synapses: both wheels driven forward by the output biases, out = tanh(bias)."""
    return Genome.model_validate({
        "format": "ens3.network/1", "inputs": 8, "outputs": 2,
        "neurons": [{"id": 8, "bias": bias}, {"id": 9, "bias": bias}], "synapses": [],
    })  # fmt: skip


def _world(tmp_path: Path, text: str) -> str:
    path = tmp_path / "world.toml"
    path.write_text(text)
    return str(path)


@pytest.fixture(scope="module")
def open_emu(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Emulator]:
    """One emulator in a big empty arena, shared by the tests that leave it running."""
    tmp_path = tmp_path_factory.mktemp("open")
    with emulator(tmp_path, "--world", _world(tmp_path, OPEN), speedup=float(SPEEDUP)) as emu:
        yield emu


def _moved_then_stopped(emu: Emulator, since: int = 0) -> None:
    """Since the ``since``-th D command, the robot drove, and the last command is 0,0."""
    speeds = emu.speeds(since)
    assert any(s != (0, 0) for s in speeds), "the robot never drove"
    assert speeds[-1] == (0, 0)


def test_normal_end_stops_the_motors(open_emu: Emulator) -> None:
    """A 20-step episode runs all its steps and leaves the last D at 0,0."""
    since = len(open_emu.speeds())
    with KheperaLink.open(open_emu.where, timeout=2.0) as link:
        episode = run_robot_episode(_genome(0.3), link, TaskConfig(steps=20), FAST)
    assert episode.result.steps == 20 and not episode.result.bumped
    assert episode.result.trace is not None and len(episode.result.trace) == 20
    _moved_then_stopped(open_emu, since)


def test_bump_ends_the_episode_and_stops(tmp_path: Path) -> None:
    """Driving into the end wall: an IR reading ≥ bump_ir ends the episode early, stopped."""
    with emulator(tmp_path, "--world", _world(tmp_path, CORRIDOR), speedup=float(SPEEDUP)) as emu:
        with KheperaLink.open(emu.where, timeout=2.0) as link:
            episode = run_robot_episode(_genome(2.0), link, TaskConfig(steps=3000), FAST)
        assert episode.result.bumped and episode.result.steps < 3000
        _moved_then_stopped(emu)


class FailingBody(KheperaBody):
    """A body whose control step raises after a few steps (a crash inside the loop)."""

    def __init__(self, link: KheperaLink, robot: RobotConfig, steps: int) -> None:
        super().__init__(link, robot)
        self.left = steps

    def advance(self) -> None:
        self.left -= 1
        if self.left < 0:
            raise RuntimeError("controller crashed")
        super().advance()


def test_exception_in_the_loop_stops(open_emu: Emulator) -> None:
    """An exception inside the episode loop propagates, and the motors are stopped."""
    since = len(open_emu.speeds())
    with KheperaLink.open(open_emu.where, timeout=2.0) as link:
        body = FailingBody(link, FAST, 5)
        with pytest.raises(RuntimeError, match="crashed"), motors_guard(body):
            run_episode(Network(_genome(0.5)), body, TaskConfig(steps=100))
    _moved_then_stopped(open_emu, since)


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_to_a_robot_episode_process_stops(
    tmp_path: Path, open_emu: Emulator, signum: int, code: int
) -> None:
    """SIGINT/SIGTERM to `ens3 robot-episode` mid-episode: it exits (130/143) and the
    emulator's last D is 0,0."""
    genome = tmp_path / "forward.json"
    save_genome(_genome(0.3), genome)
    since = len(open_emu.speeds())
    argv = ens3_command("robot-episode", str(genome), "--port", open_emu.where,
                        "--steps", "100000", "--timeout", "2")  # fmt: skip
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert wait_for(lambda: any(s != (0, 0) for s in open_emu.speeds(since)), timeout=60)
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == code, err
    _moved_then_stopped(open_emu, since)


def test_robot_episode_cli_prints_the_result(tmp_path: Path, open_emu: Emulator) -> None:
    """`ens3 robot-episode` prints one JSON line with the result; the robot ends stopped."""
    genome = tmp_path / "forward.json"
    save_genome(_genome(0.3), genome)
    since = len(open_emu.speeds())
    argv = ens3_command("robot-episode", str(genome), "--port", open_emu.where,
                        "--steps", "5", "--dt", "0.01")  # fmt: skip
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    summary = json.loads(read_line(proc))
    assert proc.wait(30) == 0
    stop_process(proc)  # closes its pipes
    assert summary["steps"] == 5 and summary["bumped"] is False
    _moved_then_stopped(open_emu, since)


class KillingBody(KheperaBody):
    """A body that kills the emulator process after a few steps: the link is lost."""

    def __init__(self, link: KheperaLink, robot: RobotConfig, emu: Emulator, steps: int) -> None:
        super().__init__(link, robot)
        self.emu, self.left = emu, steps

    def advance(self) -> None:
        self.left -= 1
        if self.left == 0:
            self.emu.proc.kill()
            self.emu.proc.wait()
        super().advance()


def test_lost_link_raises_and_attempts_a_stop(tmp_path: Path) -> None:
    """The emulator dies mid-episode: LinkError comes out, after the body tried D,0,0."""
    with emulator(tmp_path, "--world", _world(tmp_path, OPEN)) as emu:
        with KheperaLink.open(emu.where, timeout=0.5) as link:
            body = KillingBody(link, FAST, emu, 5)
            with pytest.raises(LinkError), motors_guard(body):
                run_episode(Network(_genome(0.5)), body, TaskConfig(steps=100))
        assert body.stop_error is not None  # the stop was attempted, and could not get through
        assert emu.last_speed() != (0, 0)  # a real robot would keep driving: hence the attempt


def test_a_real_robot_is_scored_without_the_search_term(open_emu: Emulator) -> None:
    """A phototaxis task with the search term (k8, which reads the robot's position) still
    runs on a robot, whose position nobody knows: scored by the terms its sensors and wheels
    give, all its steps run, the motors stopped at the end."""
    since = len(open_emu.speeds())
    genome = Genome.model_validate({
        "format": "ens3.network/1", "inputs": 16, "outputs": 2,
        "neurons": [{"id": 16, "bias": 0.3}, {"id": 17, "bias": 0.3}], "synapses": [],
    })  # fmt: skip
    task = TaskConfig(kind="phototaxis", steps=20, k8=1000.0)
    with KheperaLink.open(open_emu.where, timeout=2.0) as link:
        episode = run_robot_episode(genome, link, task, FAST)
    assert episode.result.steps == 20 and not episode.result.bumped
    # the start cell alone would pay 1000; eq. (3) on sensor noise in the dark pays ~0
    assert abs(episode.result.fitness) < 100
    _moved_then_stopped(open_emu, since)
