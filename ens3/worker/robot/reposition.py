"""Between two episodes on a real robot: back off a little, turn a random angle, stop.

A real Khepera cannot be teleported to a start pose. After an episode (often ended by a bump)
this routine moves it off the obstacle and gives the next episode a fresh, random heading, which
is what an experimenter would otherwise do by hand. The rear IR sensors cut the back-off short
when something is close behind. It works on any Body, so the simulator can use it too.

After the random turn the robot keeps turning (same way, at most one more full turn) until its
front sensors read less than ``clear_ir``: backing off 40 mm from a wall and turning 30° leaves
the wall in view, and an episode started there bumps within a few steps, which no start the
simulator draws asks of a controller (issue 38's transfer test: every robot episode bumped).
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from ens3.common.robot import RobotConfig
from ens3.worker.body import Body
from ens3.worker.robot.khepera import KheperaBody
from ens3.worker.robot.protocol import KheperaLink

REAR = (6, 7)  # the two IR sensors at the back (docs/design.md §3 layout)
FRONT = (0, 1, 2, 3, 4, 5)  # the six that look sideways and ahead


class RepositionSettings(BaseModel):
    """How far to back off and how much to turn. Speeds are wheel commands in (0, 1]."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    back_speed: float = Field(0.5, gt=0, le=1)
    back_time: float = Field(1.0, ge=0, description="seconds of backing off")
    rear_stop: float = Field(800.0, description="stop backing when a rear IR reads this much")
    turn_speed: float = Field(0.5, gt=0, le=1)
    min_turn: float = Field(30.0, ge=0, le=180, description="degrees")
    max_turn: float = Field(180.0, ge=0, le=180, description="degrees")
    clear_ir: float = Field(
        200.0, gt=0, description="turn on until every front IR reads below this (0..1023)")

    @model_validator(mode="after")
    def _turn_range(self) -> RepositionSettings:
        if self.min_turn > self.max_turn:
            raise ValueError(f"min_turn {self.min_turn} exceeds max_turn {self.max_turn}")
        return self


def turn_steps(angle: float, settings: RepositionSettings, robot: RobotConfig) -> int:
    """Control steps to turn on the spot by ``angle`` radians: ω = 2·v / wheel base."""
    wheel = settings.turn_speed * robot.speed_mm  # mm/s, one wheel forward, one back
    omega = 2.0 * wheel / robot.wheel_base
    return round(abs(angle) / omega / robot.dt)


def _back_off(body: Body, settings: RepositionSettings) -> int:
    """Reverse for ``back_time``, or until something is close behind; return the steps taken."""
    steps = round(settings.back_time / body.config.dt)
    for taken in range(steps):
        if max(body.read_proximity()[list(REAR)]) >= settings.rear_stop:
            return taken
        body.set_wheel_speeds(-settings.back_speed, -settings.back_speed)
        body.advance()
    return steps


def _turn(body: Body, angle: float, settings: RepositionSettings) -> None:
    """Turn on the spot; a positive angle is counter-clockwise (right wheel forward)."""
    sign = 1.0 if angle > 0 else -1.0
    for _ in range(turn_steps(angle, settings, body.config)):
        body.set_wheel_speeds(-sign * settings.turn_speed, sign * settings.turn_speed)
        body.advance()


def _turn_until_clear(body: Body, angle: float, settings: RepositionSettings) -> int:
    """Keep turning the way ``angle`` turned until the front is clear; return the steps taken
    (none if it already is; at most one full turn, then the episode starts anyway)."""
    sign = 1.0 if angle >= 0 else -1.0
    most = turn_steps(2 * math.pi, settings, body.config)
    for taken in range(most):
        if max(body.read_proximity()[list(FRONT)]) < settings.clear_ir:
            return taken
        body.set_wheel_speeds(-sign * settings.turn_speed, sign * settings.turn_speed)
        body.advance()
    return most


def _move_clear(body: Body, settings: RepositionSettings) -> int:
    """Drive forward (the front is clear) until nothing is in view behind either, for at most
    ``back_time``: a back-off that ended against something leaves a rear IR at the bump level,
    and the next episode would bump in its first step. Return the steps taken."""
    steps = round(settings.back_time / body.config.dt)
    for taken in range(steps):
        readings = body.read_proximity()
        if max(readings) < settings.clear_ir or max(readings[list(FRONT)]) >= settings.clear_ir:
            return taken
        body.set_wheel_speeds(settings.back_speed, settings.back_speed)
        body.advance()
    return steps


def reposition(
    target: Body | KheperaLink,
    rng: np.random.Generator,
    settings: RepositionSettings | None = None,
    robot: RobotConfig | None = None,
) -> float:
    """Back off, turn by a random angle in ±[min_turn, max_turn], turn on until the front is
    clear, move forward until the rear is too, stop; return the random angle (rad).

    ``target`` is a Body, or a KheperaLink (then driven through a real-time KheperaBody with
    ``robot``, default RobotConfig()). The motors are stopped however this ends.
    """
    settings = settings or RepositionSettings()
    body = KheperaBody(target, robot or RobotConfig()) if isinstance(target, KheperaLink) else target
    degrees = rng.uniform(settings.min_turn, settings.max_turn) * rng.choice([-1.0, 1.0])
    angle = math.radians(degrees)
    try:
        _back_off(body, settings)
        _turn(body, angle, settings)
        _turn_until_clear(body, angle, settings)
        _move_clear(body, settings)
    finally:
        body.stop()
    return angle
