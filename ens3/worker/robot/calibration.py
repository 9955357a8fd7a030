"""The calibration protocol of ``ens3 calibrate``: scripted moves, and the recording of them.

The robot starts at a stated pose (the calibration world's one start, docs/robot.md
"Calibration") and runs :data:`PROTOCOL`, a fixed list of moves (wheel speeds for a duration):
approaches to the east wall at three speeds past a lamp, back-offs, then a turn in place beside
the wall. Every control step it samples the wheel counters (``H``), the IR (``N``) and the
ambient light (``O``), then ``H`` again: a sample whose counters moved during the reads is kept
but not fitted (the robot moved between the readings). The counters, not the clock, tell how far
into a move a sample is, so the simulator's replay (``ens3/worker/robot/calibfit.py``) is not
thrown off by a slow link, a retried command or a late step.

Safety as in the robot worker: the moves run inside :func:`motors_guard`, so the motors stop
however the recording ends (a lost link, Ctrl-C, SIGTERM, any exception).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ens3.common.errors import Ens3Error
from ens3.common.robot import RobotConfig
from ens3.worker.robot.khepera import KheperaBody, motors_guard
from ens3.worker.robot.protocol import SPEED, KheperaLink, LinkError

TRACE_FORMAT = "ens3.calibration-trace/1"
PULSES_PER_UNIT_SECOND = 100.0  # the firmware's counters: a speed unit is 1 pulse per 10 ms
MAX_SAMPLES = 100_000  # a trace file larger than this is not a calibration trace


@dataclass(frozen=True)
class Move:
    """One move of the protocol: wheel speeds (units of the firmware) for ``seconds``, or
    until a front IR sensor (1-4) reads ``until_ir`` or more (the robot is near a wall: the
    move ends there, so the protocol never drives into a wall whatever the robot's speed)."""

    name: str
    left: int
    right: int
    seconds: float
    until_ir: float | None = None

    @property
    def moving(self) -> bool:
        return self.left != 0 or self.right != 0


FRONT = (1, 2, 3, 4)  # the IR sensors that look ahead (±45° and the two straight ahead)

# The start pose: the calibration world's start, (400 mm, 300 mm) facing +x: the east wall's
# face 500 mm ahead; the lamp at (650, 480), 180 mm to the left of the path.
START: tuple[float, float, float] = (400.0, 300.0, 0.0)  # mm, mm, degrees
WORLD = "calibration"
NEAR = 700.0  # front IR reading at which an approach ends (about 15 mm from the wall)

PROTOCOL: tuple[Move, ...] = (
    Move("still (dark levels, offsets)", 0, 0, 1.0),
    Move("approach slowly, past the lamp", 4, 4, 25.0, NEAR),
    Move("pause", 0, 0, 0.5),
    Move("back off", -6, -6, 2.5),
    Move("pause", 0, 0, 0.5),
    Move("approach fast", 10, 10, 5.0, NEAR),
    Move("pause", 0, 0, 0.5),
    Move("back off", -6, -6, 2.0),
    Move("pause", 0, 0, 0.5),
    Move("approach very slowly", 2, 2, 15.0, NEAR),
    Move("pause", 0, 0, 0.5),
    Move("back off beside the wall", -4, -4, 1.0),
    Move("pause", 0, 0, 0.5),
    Move("turn in place (counter-clockwise)", -3, 3, 12.0),
    Move("stop", 0, 0, 0.5),
)


def protocol_seconds(moves: tuple[Move, ...] = PROTOCOL) -> float:
    """How long the protocol runs on the robot at most, in seconds (approaches end early)."""
    return sum(m.seconds for m in moves)


@dataclass
class Recording:
    """What the robot read during the protocol, one row per sample.

    ``move[i]``: the index of the move sample i was taken in; ``before``/``after``: the wheel
    counters read before and after the sensors; ``ir``, ``light``: the 8 raw readings each.
    """

    dt: float
    moves: tuple[Move, ...]
    move: np.ndarray
    before: np.ndarray
    after: np.ndarray
    ir: np.ndarray
    light: np.ndarray

    def __len__(self) -> int:
        return len(self.move)

    @property
    def steady(self) -> np.ndarray:
        """Samples whose counters did not move during the reads (the ones fitted)."""
        return np.all(self.before == self.after, axis=1)

    def to_dict(self) -> dict[str, Any]:
        return {"format": TRACE_FORMAT, "dt": self.dt,
                "moves": [[m.name, m.left, m.right, m.seconds, m.until_ir] for m in self.moves],
                "move": self.move.tolist(), "before": self.before.tolist(),
                "after": self.after.tolist(), "ir": self.ir.tolist(),
                "light": self.light.tolist()}

    @classmethod
    def from_dict(cls, data: Any, origin: str = "trace") -> Recording:
        """A recording from its JSON form; any problem is one Ens3Error line."""
        try:
            if data.get("format") != TRACE_FORMAT:
                raise ValueError(f"format is not {TRACE_FORMAT}")
            moves = tuple(Move(str(n), int(lt), int(rt), float(s), None if u is None else float(u))
                          for n, lt, rt, s, u in data["moves"])
            n = len(data["move"])
            if not 0 < n <= MAX_SAMPLES:
                raise ValueError(f"{n} samples (1..{MAX_SAMPLES})")
            rec = cls(float(data["dt"]), moves, np.asarray(data["move"], dtype=int),
                      np.asarray(data["before"], dtype=float).reshape(n, 2),
                      np.asarray(data["after"], dtype=float).reshape(n, 2),
                      np.asarray(data["ir"], dtype=float).reshape(n, -1),
                      np.asarray(data["light"], dtype=float).reshape(n, -1))
            if rec.move.min() < 0 or rec.move.max() >= len(moves) or np.any(np.diff(rec.move) < 0):
                raise ValueError("move indices out of order or out of range")
            if not (rec.dt > 0 and all(np.isfinite(a).all() for a in
                                       (rec.before, rec.after, rec.ir, rec.light))):
                raise ValueError("dt or a reading is not a finite number")
        except (AttributeError, KeyError, TypeError, ValueError) as exc:
            raise Ens3Error(f"{origin}: not a calibration trace: {exc}") from None
        return rec

    def save(self, path: Path) -> None:
        path.write_text(json.dumps(self.to_dict()))

    @classmethod
    def load(cls, path: Path) -> Recording:
        try:
            data = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise Ens3Error(f"{path}: cannot read a calibration trace: {exc}") from None
        return cls.from_dict(data, str(path))


def record(
    link: KheperaLink,
    moves: tuple[Move, ...] = PROTOCOL,
    dt: float = 0.1,
    speedup: float = 1.0,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
    out: Callable[[str], None] | None = None,
) -> Recording:
    """Drive the robot behind ``link`` through ``moves``, one sample every ``dt / speedup``
    seconds (``speedup``: an emulator's, which runs that much faster than real time).

    The counters are zeroed first. The motors stop however this ends (``motors_guard``).
    """
    if not 0 < speedup <= 1000 or not 0 < dt <= 10:
        raise Ens3Error(f"bad pacing: dt {dt}, speedup {speedup}")
    for m in moves:
        if not (SPEED[0] <= m.left <= SPEED[1] and SPEED[0] <= m.right <= SPEED[1]):
            raise Ens3Error(f"move {m.name!r}: speeds out of {SPEED}")
    body = KheperaBody(link, RobotConfig(max_speed=float(SPEED[1]), dt=dt / speedup),
                       clamp=SPEED[1], clock=clock, sleep=sleep)
    rows: list[tuple[int, tuple[int, int], tuple[int, ...], tuple[int, ...], tuple[int, int]]] = []
    try:
        with motors_guard(body):
            _run(body, link, moves, dt, rows, out)
    except LinkError as exc:  # the guard has tried D,0,0 by now: say whether it got through
        state = "motors stopped" if body.stop_error is None else \
            f"motors NOT confirmed stopped ({body.stop_error})"
        raise LinkError(f"{exc}; {state}") from None
    return Recording(
        dt, tuple(moves), np.array([r[0] for r in rows], dtype=int),
        np.array([r[1] for r in rows], dtype=float), np.array([r[4] for r in rows], dtype=float),
        np.array([r[2] for r in rows], dtype=float), np.array([r[3] for r in rows], dtype=float))


def _run(body: KheperaBody, link: KheperaLink, moves: tuple[Move, ...], dt: float,
         rows: list[Any], out: Callable[[str], None] | None) -> None:
    """The protocol's moves and samples (inside the motors guard)."""
    body._call(link.set_speed, 0, 0)
    body._call(link.set_position, 0, 0)
    for index, move in enumerate(moves):
        if out is not None:
            out(f"move {index + 1}/{len(moves)}: {move.name} "
                f"({move.left}, {move.right}) for {move.seconds:g} s")
        body._call(link.set_speed, move.left, move.right)
        for _ in range(max(1, round(move.seconds / dt))):
            body.advance()
            before = body._call(link.read_position)
            ir = body._call(link.read_proximity)
            light = body._call(link.read_light)
            after = body._call(link.read_position)
            rows.append((index, before, ir, light, after))
            if move.until_ir is not None and max(ir[i] for i in FRONT) >= move.until_ir:
                break
