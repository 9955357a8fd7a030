"""The seam between the episode loop and a robot: simulated (pymunk) or real (serial).

The episode loop (``worker/episode.py``) is written once against this interface.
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
