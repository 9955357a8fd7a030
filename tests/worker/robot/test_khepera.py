"""The real-robot Body (ens3/worker/robot/khepera.py): units, pacing, and the motors-stop guard."""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest
import serial

from ens3.common.robot import RobotConfig
from ens3.worker.robot.khepera import KheperaBody, motors_guard
from ens3.worker.robot.protocol import KheperaLink, LinkError
from tests.worker.robot.fakes import ScriptedPort

OK_D = b"d\r\n"


class FakeClock:
    """A monotonic clock that only moves when slept on or pushed."""

    def __init__(self) -> None:
        self.now = 100.0
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        self.now += seconds


def _body(replies: list[bytes | Exception], **kw: object) -> tuple[KheperaBody, ScriptedPort]:
    port = ScriptedPort(replies)
    return KheperaBody(KheperaLink(port), RobotConfig(), **kw), port  # type: ignore[arg-type]


def test_wheel_commands_become_clamped_units() -> None:
    """out ∈ (−1, 1) is sent as round(out · max_speed) units, clamped to ±clamp."""
    body, port = _body([OK_D] * 3, clamp=5, realtime=False)
    body.set_wheel_speeds(0.2, -0.34)
    body.set_wheel_speeds(0.99, -1.0)
    body.set_wheel_speeds(0.0, 0.04)
    assert port.written == [b"D,2,-3\n", b"D,5,-5\n", b"D,0,0\n"]
    assert body.last_speed == (0, 0)


def test_clamp_must_fit_the_protocol() -> None:
    """A clamp beyond the firmware's ±127 units is refused."""
    with pytest.raises(ValueError, match="clamp"):
        _body([], clamp=200)


def test_sensors_come_from_n_and_o() -> None:
    """read_proximity is the N reply, read_light the O reply, as float arrays of 8."""
    body, port = _body([b"n,0,1,2,3,4,5,6,1023\r\n", b"o,500,50,9,9,9,9,9,9\r\n"])
    assert np.array_equal(body.read_proximity(), [0, 1, 2, 3, 4, 5, 6, 1023])
    assert body.read_light()[:2].tolist() == [500.0, 50.0]
    assert port.written == [b"N\n", b"O\n"]
    assert body.touching() is False and body.pose() is None


def test_advance_paces_at_dt_and_counts_overruns() -> None:
    """advance sleeps to the next dt boundary; a step that ran late is an overrun, not slept."""
    clock = FakeClock()
    body, _ = _body([OK_D] * 3, clock=clock, sleep=clock.sleep)
    body.set_wheel_speeds(0.1, 0.1)  # starts the control clock at t = 100
    clock.now += 0.03
    body.advance()
    assert clock.sleeps == [pytest.approx(0.07)]
    clock.now += 0.25  # this step took far longer than dt
    body.advance()
    assert body.overruns == 1 and len(clock.sleeps) == 1
    clock.now += 0.01
    body.advance()
    assert clock.sleeps[-1] == pytest.approx(0.09)


def test_no_pacing_when_not_realtime() -> None:
    """realtime=False: advance never sleeps."""
    clock = FakeClock()
    body, _ = _body([], realtime=False, clock=clock, sleep=clock.sleep)
    body.advance()
    assert clock.sleeps == []


def test_stop_sends_zero_speeds() -> None:
    """stop() is D,0,0."""
    body, port = _body([OK_D])
    body.stop()
    assert port.written == [b"D,0,0\n"] and body.last_speed == (0, 0)


def test_stop_tolerates_a_dead_link() -> None:
    """stop() on a dead port records the failure instead of raising."""
    body, _ = _body([serial.SerialException("gone")])
    body.stop()
    assert body.stop_error is not None and "gone" in body.stop_error


def test_lost_link_attempts_a_stop_then_raises() -> None:
    """A LinkError during a reading makes the body send D,0,0 before it propagates."""
    body, port = _body([b""] * 4 + [OK_D])  # the N gets no reply to any try; the stop does
    with pytest.raises(LinkError):
        body.read_proximity()
    assert port.written == [b"N\n"] * 4 + [b"D,0,0\n"]
    assert body.last_speed == (0, 0)


class RecordingBody:
    """Counts stop() calls: the guard works for any Body."""

    def __init__(self) -> None:
        self.stops = 0

    def stop(self) -> None:
        self.stops += 1


def test_guard_stops_on_normal_exit_and_on_exceptions() -> None:
    """The guard stops the motors when the block ends, and when it raises (the error goes on)."""
    body = RecordingBody()
    with motors_guard(body):  # type: ignore[type-var]
        pass
    assert body.stops == 1
    with pytest.raises(RuntimeError), motors_guard(body):  # type: ignore[type-var]
        raise RuntimeError("controller crashed")
    assert body.stops == 2


@pytest.mark.parametrize(
    ("signum", "exc"), [(signal.SIGINT, KeyboardInterrupt), (signal.SIGTERM, SystemExit)]
)
def test_guard_turns_signals_into_exceptions_and_restores_handlers(
    signum: int, exc: type[BaseException]
) -> None:
    """SIGINT/SIGTERM inside the guard unwind the block, stop the motors, restore handlers."""
    before = signal.getsignal(signum)
    body = RecordingBody()
    with pytest.raises(exc), motors_guard(body):  # type: ignore[type-var]
        os.kill(os.getpid(), signum)
        raise AssertionError("the signal did not interrupt the block")
    assert body.stops == 1
    assert signal.getsignal(signum) is before


class SignalsInItsFinaliser:
    """Sends ``signum`` to this process from ``__del__``: the handler's raise lands in a
    finaliser, where Python prints the exception and drops it (llvmlite's finalisers did this)."""

    def __init__(self, signum: int) -> None:
        self.signum = signum

    def __del__(self) -> None:
        signal.raise_signal(self.signum)


DROPPED = pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")


@DROPPED
@pytest.mark.parametrize(
    ("signum", "exc"), [(signal.SIGINT, KeyboardInterrupt), (signal.SIGTERM, SystemExit)]
)
def test_a_signal_swallowed_by_a_finaliser_still_ends_the_block(
    signum: int, exc: type[BaseException]
) -> None:
    """A signal whose exception a finaliser dropped is raised at the guard's end, after the stop."""
    body = RecordingBody()
    with pytest.raises(exc), motors_guard(body):  # type: ignore[type-var]
        SignalsInItsFinaliser(signum)  # collected at once: the raise is printed and dropped
    assert body.stops == 1


@DROPPED
def test_a_swallowed_signal_stops_the_next_link_request() -> None:
    """After a finaliser dropped SIGTERM's exception, the body's next request raises it: the
    episode does not drive on until its last step."""
    body, port = _body([OK_D, OK_D])
    with pytest.raises(SystemExit) as info, motors_guard(body):
        SignalsInItsFinaliser(signal.SIGTERM)
        body.set_wheel_speeds(0.5, 0.5)
        raise AssertionError("the episode drove on after the signal")
    assert info.value.code == 143
    assert port.written == [b"D,0,0\n"]  # the guard's stop, and no drive command before it


def test_a_dead_link_is_logged_once(caplog: pytest.LogCaptureFixture) -> None:
    """The loop, the guard and the lost-link path each try a stop: one warning, not three."""
    body, _ = _body([serial.SerialException("gone")] * 3)
    for _ in range(3):
        body.stop()
    assert [r.getMessage() for r in caplog.records] == ["could not stop the motors: robot: "
                                                        "writing b'D,0,0\\n' failed: gone"]


def test_a_robot_episode_loads_its_kernels_before_the_motors_start(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``run_robot_episode`` warms the loop's kernels before its first command to the robot:
    nothing has been written to the link when the warm-up runs."""
    from ens3.common.network import Genome
    from ens3.common.task import TaskConfig
    from ens3.worker.robot import episode

    port = ScriptedPort([])
    written_at_warm_up: list[int] = []

    def warm_up() -> None:
        written_at_warm_up.append(len(port.written))
        raise RuntimeError("warmed")

    monkeypatch.setattr(episode, "warm_up", warm_up)
    genome = Genome.model_validate({"inputs": 8, "outputs": 2, "neurons": [{"id": 8}, {"id": 9}]})
    with pytest.raises(RuntimeError, match="warmed"):
        episode.run_robot_episode(genome, KheperaLink(port), TaskConfig())  # type: ignore[arg-type]
    assert written_at_warm_up == [0]
