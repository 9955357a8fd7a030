"""A real Khepera as a :class:`worker.body.Body`: sensors and motors over the serial link.

The episode loop (``ens3/worker/episode.py``) is the same as in simulation; only the body differs:
readings come from ``N``/``O``, wheel commands go out as ``D``, and ``advance`` waits in real
time for the control step ``robot.dt`` instead of simulating it.

Safety first: the motors are stopped (``D,0,0``) on every way out — the episode loop calls
``stop()`` in ``finally``; a lost link makes the body try a stop before it raises; and
:func:`motors_guard` turns SIGINT/SIGTERM into exceptions (so the same ``finally`` runs) and stops
the motors once more on leaving.
"""

from __future__ import annotations

import contextlib
import logging
import signal
import threading
import time
from collections.abc import Callable, Iterator
from types import FrameType
from typing import TypeVar

import numpy as np

from ens3.common.robot import RobotConfig
from ens3.worker.body import Body, Pose
from ens3.worker.robot.protocol import SPEED, KheperaLink, LinkError

log = logging.getLogger(__name__)

_T = TypeVar("_T")
_B = TypeVar("_B", bound=Body)


class KheperaBody:
    """The Body of a Khepera on a :class:`KheperaLink`.

    ``clamp`` caps |speed| in units (8 mm/s each) whatever the network asks: a safety limit for a
    robot on a table. ``realtime=False`` skips the pacing (for tests and for replaying logs).
    ``overruns`` counts control steps that took longer than ``robot.dt``. ``speedup``: an
    emulator's ``--speedup`` (it runs that much faster than real time), so a step is
    ``robot.dt / speedup`` of real time.
    """

    def __init__(
        self,
        link: KheperaLink,
        robot: RobotConfig,
        clamp: int = 10,
        realtime: bool = True,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        speedup: float = 1.0,
    ) -> None:
        if not 0 <= clamp <= SPEED[1]:
            raise ValueError(f"clamp {clamp} must lie in [0, {SPEED[1]}] speed units")
        self.link = link
        self.config = robot
        self.clamp = clamp
        self.realtime = realtime
        if not 0 < speedup <= 1000:
            raise ValueError(f"speedup {speedup} must lie in (0, 1000]")
        self.period = robot.dt / speedup  # an emulator run faster than real time: its speedup
        self.overruns = 0
        self.last_speed: tuple[int, int] | None = None  # the last D the robot acknowledged
        self.stop_error: str | None = None  # why the last stop failed, if it did
        self._clock = clock
        self._sleep = sleep
        self._tick: float | None = None

    # --- Body ---

    def read_proximity(self) -> np.ndarray:
        """``N``: 8 raw IR readings, 0..1023."""
        return np.asarray(self._call(self.link.read_proximity), dtype=float)

    def read_light(self) -> np.ndarray:
        """``O``: 8 raw ambient readings, lower = brighter."""
        return np.asarray(self._call(self.link.read_light), dtype=float)

    def set_wheel_speeds(self, left: float, right: float) -> None:
        """Send ``D`` with ``round(out · max_speed)`` units per wheel, clamped to ±clamp."""
        units = (self.units(left), self.units(right))
        self._call(self.link.set_speed, *units)
        self.last_speed = units

    def advance(self) -> None:
        """Wait until ``dt`` has passed since the previous step (monotonic clock)."""
        if not self.realtime:
            return
        now = self._clock()
        deadline = (now if self._tick is None else self._tick) + self.period
        if self._tick is not None and now > deadline:
            self.overruns += 1  # late: start the next step now, do not try to catch up
            self._tick = now
            return
        self._sleep(deadline - now)
        self._tick = deadline

    def touching(self) -> bool:
        """A Khepera I has no contact sensor; bumps are IR readings ≥ bump_ir (episode loop)."""
        return False

    def pose(self) -> Pose | None:
        """Unknown without external tracking."""
        return None

    def stop(self) -> None:
        """Send ``D,0,0``. A dead link is logged (once: the loop, the guard and the lost-link
        path all try) and remembered in ``stop_error``, not raised."""
        try:
            self.link.set_speed(0, 0)
        except LinkError as exc:
            if self.stop_error is None:
                log.warning("could not stop the motors: %s", exc)
            self.stop_error = str(exc)
            return
        self.last_speed = (0, 0)
        self.stop_error = None

    # --- helpers ---

    def units(self, out: float) -> int:
        """A wheel command in (−1, 1) as integer speed units, clamped to ±clamp."""
        value = round(float(out) * self.config.max_speed)
        return max(-self.clamp, min(self.clamp, value))

    def _call(self, request: Callable[..., _T], *args: int) -> _T:
        """Run one link request; on a lost link try to stop the motors, then re-raise.

        A signal the guard caught is raised (again) first: its first raise may have landed in
        a finaliser, where Python prints and drops exceptions, and the episode must end anyway.
        """
        raise_if_signalled()
        if self._tick is None and self.realtime:
            self._tick = self._clock()  # the first exchange starts the control clock
        try:
            return request(*args)
        except LinkError:
            self.stop()
            raise


# --- signals --------------------------------------------------------------------------------

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_caught: list[int] = []  # signals caught inside a guard, until the guard ends (main thread)


def _exception_for(signum: int) -> BaseException:
    """SIGINT → KeyboardInterrupt, SIGTERM → SystemExit(143): both unwind through ``finally``."""
    return KeyboardInterrupt() if signum == signal.SIGINT else SystemExit(128 + signum)


def _raise_for_signal(signum: int, frame: FrameType | None) -> None:
    """Remember the signal, then raise it where the main thread is."""
    _caught.append(signum)
    raise _exception_for(signum)


def raise_if_signalled() -> None:
    """Raise the first signal the active guard caught, if any (a no-op outside a guard)."""
    if _caught:
        raise _exception_for(_caught[0])


def _set_handlers(handler: Callable[[int, FrameType | None], object] | int) -> dict[int, object]:
    """Install ``handler`` for SIGINT/SIGTERM; return the ones it replaced."""
    return {s: signal.signal(s, handler) for s in _SIGNALS}


@contextlib.contextmanager
def motors_guard(body: _B) -> Iterator[_B]:
    """Stop ``body``'s motors however the block ends, SIGINT and SIGTERM included.

    Inside the block SIGINT raises KeyboardInterrupt and SIGTERM SystemExit(143). The signal is
    also remembered: the body's next link request raises it again, and so does the guard's end if
    the block got out without it, because a raise that lands in a finaliser (``__del__``, a weakref
    callback) is printed and dropped. On the way out
    both signals are ignored while ``body.stop()`` runs (a second Ctrl-C must not cut the stop
    short; it is bounded by the link timeout), then the previous handlers come back. Signal
    handlers can only be set from the main thread; elsewhere the guard still stops on exit.
    """
    main = threading.current_thread() is threading.main_thread()
    previous = _set_handlers(_raise_for_signal) if main else {}
    try:
        yield body
    finally:
        if main:
            _set_handlers(signal.SIG_IGN)
        try:
            body.stop()
        finally:
            caught = _caught.copy()
            _caught.clear()
            for signum, handler in previous.items():
                signal.signal(signum, handler)  # type: ignore[arg-type]
    if caught:  # the block ended without the signal's exception (a finaliser swallowed it)
        raise _exception_for(caught[0])
