"""An emulated Khepera in simulated time: a serial port straight into :class:`EmulatedKhepera`.

``ens3 calibrate --emulate ROBOT.toml`` and the calibration tests talk to the emulator's firmware
through the real codec and :class:`KheperaLink` (retries included), but without a pty or a
clock: :class:`VirtualTime` steps the emulator one ``dt`` for every ``dt`` of sleep, so a run
takes no wall time and is the same every time for the same seed. A reply the emulator drops
(``drop_every``) reads as a timeout at once.
"""

from __future__ import annotations

from ens3.worker.robot.emulator import EmulatedKhepera, LineSplitter


class VirtualTime:
    """A clock and a sleep for :class:`KheperaBody`: sleeping steps the emulator."""

    def __init__(self, emulator: EmulatedKhepera) -> None:
        self.emulator = emulator
        self.dt = emulator.body.config.dt
        self.now = 0.0
        self._next_step = self.dt
        emulator.wait = self.sleep  # the emulator's reply latency passes in simulated time too

    def clock(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.now += max(0.0, seconds)
        while self._next_step <= self.now + 1e-12:
            self.emulator.step()
            self._next_step += self.dt


class VirtualPort:
    """The :class:`SerialPort` of a link to ``emulator``: each write is answered at once."""

    def __init__(self, emulator: EmulatedKhepera) -> None:
        self.emulator = emulator
        self._splitter = LineSplitter()
        self._pending = b""

    def write(self, data: bytes, /) -> int:
        for line in self._splitter.feed(data):
            self._pending += self.emulator.handle(line)
        return len(data)

    def read_until(self, expected: bytes = b"\n", size: int | None = None) -> bytes:
        end = self._pending.find(expected)
        cut = len(self._pending) if end < 0 else end + len(expected)
        if size is not None:
            cut = min(cut, size)
        line, self._pending = self._pending[:cut], self._pending[cut:]
        return line

    def reset_input_buffer(self) -> None:
        self._pending = b""

    def close(self) -> None:
        pass
