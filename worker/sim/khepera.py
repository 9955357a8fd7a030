"""The simulated Khepera: :class:`worker.body.Body` on a pymunk space (DESIGN §3).

Each control step the wheel commands (× max speed × per-wheel noise U[0.95, 1.05]) set the
disc's velocity exactly — the unicycle integrated over the step, so a pure turn stays on the
spot — and one ``space.step(dt)`` lets pymunk resolve contacts and push movable obstacles.

Speed (the simulator is the inner loop of evolution): one nearest-shape query per step both
answers ``touching()`` and tells whether anything is within IR reach at all; only then are the
3 rays × 8 sensors cast (through chipmunk directly, ``worker/sim/queries.py``). Sensor
geometry is precomputed (``SensorLayout``) and noise is drawn from the episode's generator in
blocks.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ens3.common.robot import RobotConfig
from ens3.common.world import World
from ens3.worker.body import Pose
from ens3.worker.sim.physics import SENSE_FILTER, add_robot, build_space
from ens3.worker.sim.queries import Queries, RayCaster
from ens3.worker.sim.sensors import IRModel, LightModel, SensorLayout, bearing
from ens3.worker.trace import wheel_positions

CONTACT_TOLERANCE = 0.1  # mm: pymunk's default collision slop; closer than this is contact
_BLOCK = 256  # control steps of noise drawn at a time


class _Draws:
    """Rows of random numbers, drawn ``_BLOCK`` rows at a time (one generator call, not 256).

    ``as_lists`` hands rows out as Python floats, cheaper for scalar arithmetic.
    """

    def __init__(self, draw: Callable[[int], np.ndarray], as_lists: bool = False):
        self._draw = (lambda k: draw(k).tolist()) if as_lists else draw
        self._rows: Any = self._draw(_BLOCK)
        self._next = 0

    def row(self) -> Any:
        if self._next == len(self._rows):
            self._rows, self._next = self._draw(_BLOCK), 0
        self._next += 1
        return self._rows[self._next - 1]


class SimBody:
    """A Khepera in a simulated world. Distances mm, times s, angles rad."""

    def __init__(
        self,
        world: World,
        robot: RobotConfig,
        rng: np.random.Generator,
        start: tuple[float, float, float] | None = None,
    ):
        self.config = robot
        self.world = world
        pose = start if start is not None else world.sample_start(rng)
        self._space, self._movable = build_space(world)
        self._body = add_robot(self._space, robot, pose)
        self._layout = SensorLayout(robot)
        self._lamps = [lamp.position for lamp in world.lights]
        self._light = LightModel(robot)
        self._sensors = [(float(px), float(py), math.radians(h)) for px, py, h in robot.ir_layout]
        # A lamp farther than this from the centre is out of every sensor's range.
        reach = robot.light_range + max(math.hypot(px, py) for px, py, _ in self._sensors)
        self._light_reach2 = reach * reach
        n = self._layout.count
        lo, hi = robot.wheel_noise
        self._ir = IRModel(robot)
        self._ir_noise = _Draws(lambda k: rng.normal(0.0, robot.ir_noise_sd, (k, n)), as_lists=True)
        self._light_noise = _Draws(
            lambda k: rng.uniform(1.0 - robot.light_noise, 1.0 + robot.light_noise, (k, n)),
            as_lists=True,
        )
        self._wheel_noise = _Draws(lambda k: rng.uniform(lo, hi, (k, 2)), as_lists=True)
        self._command = (0.0, 0.0)
        self._speed, self._dt, self._wheel_base = robot.speed_mm, robot.dt, robot.wheel_base
        self._queries = Queries(self._space, SENSE_FILTER)
        self._rays = RayCaster(self._space, SENSE_FILTER, len(self._layout.rays) // 2)
        self._near: float | None = None  # distance to the nearest shape within IR reach
        self._contact = robot.radius + CONTACT_TOLERANCE
        self._look_around()

    # --- Body interface -------------------------------------------------------------------

    def read_proximity(self) -> np.ndarray:
        """8 raw IR readings, 0..1023; noise only when nothing is within reach."""
        noise = self._ir_noise.row()
        if self._near is None:  # nothing within reach: every ray misses, F = 0
            return np.array([n if n > 0.0 else 0.0 for n in noise])
        self._layout.rays_to_world(*self._pose(), out=self._rays.points)
        return np.array(self._ir.readings(self._rays.cast(), noise))

    def read_light(self) -> np.ndarray:
        """8 raw ambient-light readings (500 dark, lower is brighter)."""
        noise = self._light_noise.row()
        x, y, theta = self._pose()
        near = [(lx, ly) for lx, ly in self._lamps
                if (lx - x) ** 2 + (ly - y) ** 2 < self._light_reach2]
        if not near:  # no lamp within any sensor's range: dark
            return np.array([self._light.dark * n for n in noise])
        c, s = math.cos(theta), math.sin(theta)
        light, blocked = self._light, self._queries.blocked
        out = []
        for (px, py, heading), n in zip(self._sensors, noise, strict=True):
            sx, sy = x + c * px - s * py, y + s * px + c * py
            drop = 0.0
            for lx, ly in near:
                d = math.hypot(lx - sx, ly - sy)
                b = bearing(lx - sx, ly - sy, theta + heading)
                if light.sees(d, b) and not blocked((sx, sy), (lx, ly)):
                    drop += light.drop(d, b)
            out.append(light.reading(drop, n))
        return np.array(out)

    def set_wheel_speeds(self, left: float, right: float) -> None:
        """Commands in (−1, 1), clipped; applied at the next ``advance``."""
        self._command = (min(1.0, max(-1.0, float(left))), min(1.0, max(-1.0, float(right))))

    def advance(self) -> None:
        """One control step: wheel noise, exact unicycle velocity, one physics step."""
        nl, nr = self._wheel_noise.row()
        left, right = self._command
        vl, vr = left * self._speed * nl, right * self._speed * nr
        dt = self._dt
        omega = (vr - vl) / self._wheel_base
        half = 0.5 * omega * dt
        # Moving along the chord of the arc (mid-step heading, shortened by sin(h)/h) lands
        # exactly where the wheels would have taken the robot.
        v = 0.5 * (vl + vr) * (math.sin(half) / half if abs(half) > 1e-9 else 1.0)
        heading = self._body.angle + half
        self._body.velocity = (v * math.cos(heading), v * math.sin(heading))
        self._body.angular_velocity = omega
        self._space.step(dt)
        self._look_around()

    def touching(self) -> bool:
        """Is the disc in contact with a wall or an obstacle?"""
        near = self._near
        return near is not None and near <= self._contact

    def pose(self) -> Pose:
        """``(x mm, y mm, theta rad)``, theta in (−π, π]."""
        x, y, theta = self._pose()
        return x, y, math.atan2(math.sin(theta), math.cos(theta))

    def stop(self) -> None:
        self._command = (0.0, 0.0)
        self._body.velocity = (0.0, 0.0)
        self._body.angular_velocity = 0.0

    # --- extras for drawing and tests ----------------------------------------------------

    def wheel_positions(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """Where the left and right wheels touch the floor."""
        return wheel_positions(*self._pose(), self.config.wheel_base)

    def movable_positions(self) -> list[tuple[float, float]]:
        """Centres of the movable obstacles, in world order (boxes, then cylinders)."""
        return [(float(b.position.x), float(b.position.y)) for b in self._movable]

    # --- internals --------------------------------------------------------------------------

    def _pose(self) -> tuple[float, float, float]:
        p = self._body.position
        return p.x, p.y, self._body.angle

    def _look_around(self) -> None:
        """The nearest shape within IR reach, or None: feeds ``touching`` and the ray casts."""
        self._near = self._queries.nearest(self._body.position, self._layout.reach)
