"""The emulator core (ens3/worker/robot/emulator.py), driven without a pty: replies, steps, log."""

from __future__ import annotations

import io
import threading
import time

import numpy as np
import pytest

from ens3.common.robot import RobotConfig
from ens3.worker.robot.emulator import EmulatedKhepera, LineSplitter, Stepper
from ens3.worker.robot.protocol import MAX_LINE, KheperaLink, parse_reply


class FakeBody:
    """A Body with fixed readings that records wheel commands and steps."""

    def __init__(self, proximity: list[float] | None = None) -> None:
        self.config = RobotConfig()
        self.proximity = np.array(proximity or [0.0] * 8)
        self.wheels: list[tuple[float, float]] = []
        self.advances = 0
        self.stops = 0

    def read_proximity(self) -> np.ndarray:
        return self.proximity

    def read_light(self) -> np.ndarray:
        return np.full(8, 499.6)

    def set_wheel_speeds(self, left: float, right: float) -> None:
        self.wheels.append((left, right))

    def advance(self) -> None:
        self.advances += 1

    def touching(self) -> bool:
        return False

    def pose(self) -> None:
        return None

    def stop(self) -> None:
        self.stops += 1


class EmulatorPort:
    """A serial port whose far end is an EmulatedKhepera, in memory; can garble replies."""

    def __init__(self, emulator: EmulatedKhepera, garble: int = 0) -> None:
        self.emulator = emulator
        self.garble = garble
        self.pending = b""

    def write(self, data: bytes, /) -> int:
        if self.garble:
            self.garble -= 1
            data = b"?" + data  # line noise on the way out: the firmware sees junk
        self.pending += self.emulator.handle(data)
        return len(data)

    def read_until(self, expected: bytes = b"\n", size: int | None = None) -> bytes:
        cut = self.pending.find(expected) + 1 or len(self.pending)
        line, self.pending = self.pending[:cut], self.pending[cut:]
        return line

    def reset_input_buffer(self) -> None:
        self.pending = b""

    def close(self) -> None:
        pass


def _emulator(**kw: object) -> EmulatedKhepera:
    return EmulatedKhepera(FakeBody(**kw))  # type: ignore[arg-type]


def test_replies_to_every_command() -> None:
    """Each supported command gets its lower-case reply with the right fields."""
    emu = _emulator(proximity=[1030.7, -3, 12.4, 0, 0, 0, 0, 1000])
    assert emu.handle(b"B\n") == b"b,5.02,ens3-emulator\r\n"
    assert emu.handle(b"D,4,-4\n") == b"d\r\n"
    assert emu.handle(b"E\n") == b"e,4,-4\r\n"
    assert emu.handle(b"G,100,-7\n") == b"g\r\n"
    assert emu.handle(b"H\n") == b"h,100,-7\r\n"
    assert emu.handle(b"L,1,1\n") == b"l\r\n" and emu.leds == [0, 1]
    assert emu.handle(b"L,1,2\r") == b"l\r\n" and emu.leds == [0, 0]
    assert parse_reply("N", emu.handle(b"N\n")) == (1023, 0, 12, 0, 0, 0, 0, 1000)
    assert parse_reply("O", emu.handle(b"O\r\n")) == (500,) * 8


@pytest.mark.parametrize("line", [b"X\n", b"D,1\n", b"D,1,x\n", b"D,500,0\n", b"n\n", b"\xff\n"])
def test_bad_commands_get_the_firmware_error_line(line: bytes) -> None:
    """Unknown letters, wrong arguments and junk are answered `z,Protocol error`, no crash."""
    emu = _emulator()
    assert emu.handle(line) == b"z,Protocol error\r\n"
    assert emu.last_speed == (0, 0)


def test_d_commands_are_logged_with_a_timestamp() -> None:
    """Every D goes to the log as `<unix time> D <l> <r>` and to the in-memory speed log."""
    log = io.StringIO()
    emu = EmulatedKhepera(FakeBody(), log=log)
    before = time.time()
    emu.handle(b"D,3,2\n")
    emu.handle(b"D,0,0\n")
    lines = log.getvalue().splitlines()
    assert [line.split()[1:] for line in lines] == [["D", "3", "2"], ["D", "0", "0"]]
    assert float(lines[0].split()[0]) >= before - 1
    assert [entry[1:] for entry in emu.speed_log] == [(3, 2), (0, 0)]


def test_step_drives_the_body_and_counts_pulses() -> None:
    """A step applies units / max_speed to the body and adds speed·10 pulses per 0.1 s."""
    emu = _emulator()
    emu.handle(b"D,5,-10\n")
    emu.step()
    emu.step()
    body = emu.body
    assert body.wheels == [(0.5, -1.0), (0.5, -1.0)] and body.advances == 2  # type: ignore[attr-defined]
    assert emu.handle(b"H\n") == b"h,100,-200\r\n"


def test_link_tolerates_error_lines_from_the_emulator() -> None:
    """A command garbled on the wire draws `z,...`; the link retries and gets through."""
    emu = _emulator()
    link = KheperaLink(EmulatorPort(emu, garble=2), retries=3)
    link.set_speed(2, 2)
    assert emu.last_speed == (2, 2)


def test_line_splitter() -> None:
    """Lines end at LF or CR (CR LF gives one line); partial input waits; overlong junk is cut."""
    split = LineSplitter()
    assert list(split.feed(b"N\nD,1,1\r\nE")) == [b"N", b"D,1,1"]
    assert list(split.feed(b"\r")) == [b"E"]
    assert list(split.feed(b"x" * (MAX_LINE + 1))) == [b"x" * (MAX_LINE + 1)]
    assert list(split.feed(b"B\n")) == [b"B"]


def test_stepper_advances_until_stopped() -> None:
    """The stepper thread steps the emulator with the last D speeds and ends on the stop flag."""
    emu = _emulator()
    emu.handle(b"D,1,1\n")
    stop = threading.Event()
    stepper = Stepper(emu, stop, speedup=50.0)
    stepper.start()
    for _ in range(2000):
        if emu.steps >= 3:
            break
        time.sleep(0.005)
    stop.set()
    stepper.join(5)
    assert not stepper.is_alive() and emu.steps >= 3


def test_stepper_rejects_a_bad_speedup() -> None:
    """speedup must be positive."""
    with pytest.raises(ValueError, match="speedup"):
        Stepper(_emulator(), threading.Event(), speedup=0)
