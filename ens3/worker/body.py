"""The seam between the episode loop and robots: simulated (pymunk) or real (serial).

The episode loop (``ens3/worker/episode.py``) is written once, against :class:`Bodies` — K robots
stepped in lockstep, one row each. The simulator is a ``Bodies`` of any K
(``ens3/worker/sim/khepera.py``); a single robot, such as a real Khepera, is a :class:`Body` and
runs as a batch of one through :class:`OneBody`.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from ens3.common.robot import RobotConfig

Pose = tuple[float, float, float]  # x mm, y mm, heading rad


class Body(Protocol):
    """A Khepera, simulated or real. Readings are raw sensor values, as the robot gives them."""

    config: RobotConfig

    def read_proximity(self) -> np.ndarray:
        """8 raw IR proximity readings, 0..1023 (higher = nearer)."""
        ...

    def read_light(self) -> np.ndarray:
        """8 raw ambient-light readings, about 50..500 (lower = brighter)."""
        ...

    def set_wheel_speeds(self, left: float, right: float) -> None:
        """Wheel commands in (−1, 1), scaled by ``config.max_speed``."""
        ...

    def advance(self) -> None:
        """Let one control step ``config.dt`` pass (simulate it, or wait for it in real time)."""
        ...

    def touching(self) -> bool:
        """Is the body in contact with a wall or obstacle (after the last advance)?"""
        ...

    def pose(self) -> Pose | None:
        """Where the robot is, if known (a real robot without tracking returns None)."""
        ...

    def stop(self) -> None:
        """Stop the motors. Called on every way out of an episode."""
        ...


class Bodies(Protocol):
    """K robots stepped together; every array has one row per robot still running.

    ``keep`` drops the robots whose episodes ended: later calls return only the rows kept.
    """

    config: RobotConfig

    def __len__(self) -> int: ...

    def read_proximity(self) -> np.ndarray:
        """(K, 8) raw IR readings."""
        ...

    def read_light(self) -> np.ndarray:
        """(K, 8) raw ambient-light readings."""
        ...

    def set_wheel_speeds(self, left: np.ndarray, right: np.ndarray) -> None:
        """Wheel commands (K,) each, in (−1, 1)."""
        ...

    def advance(self) -> None:
        """One control step for every robot."""
        ...

    def touching(self) -> np.ndarray:
        """(K,) bool: in contact after the last advance."""
        ...

    def poses(self) -> np.ndarray | None:
        """(K, 3) x mm, y mm, theta rad in (−π, π], or None if unknown."""
        ...

    def keep(self, rows: np.ndarray) -> None:
        """Keep only the robots at these row indices (ascending)."""
        ...

    def stop(self) -> None:
        """Stop every robot still kept. Called on every way out of the loop."""
        ...


class OneBody:
    """One :class:`Body` as a batch of one."""

    def __init__(self, body: Body):
        self.body = body
        self.config = body.config
        self._alive = True

    def __len__(self) -> int:
        return int(self._alive)

    def read_proximity(self) -> np.ndarray:
        return np.asarray(self.body.read_proximity(), dtype=float).reshape(1, -1)

    def read_light(self) -> np.ndarray:
        return np.asarray(self.body.read_light(), dtype=float).reshape(1, -1)

    def set_wheel_speeds(self, left: np.ndarray, right: np.ndarray) -> None:
        self.body.set_wheel_speeds(float(left[0]), float(right[0]))

    def advance(self) -> None:
        self.body.advance()

    def touching(self) -> np.ndarray:
        return np.array([bool(self.body.touching())])

    def poses(self) -> np.ndarray | None:
        pose = self.body.pose()
        return None if pose is None else np.array([pose], dtype=float)

    def keep(self, rows: np.ndarray) -> None:
        self._alive = self._alive and len(rows) == 1

    def stop(self) -> None:
        self.body.stop()
