"""The one-episode loop as it was before lockstep batches: bench/batch_speed.py's baseline.

Kept here only, verbatim in behaviour: scalar Python sensors with chipmunk ray casts through
pymunk's cffi handle, ``Network.step`` (two BLAS mat-vecs), one episode at a time. Nothing in
``ens3`` imports this; ``bench/batch_speed.py`` runs it side by side with the lockstep loop.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pymunk

from ens3.common.network import Genome, Network
from ens3.common.robot import RobotConfig
from ens3.common.task import TaskConfig
from ens3.common.world import World
from ens3.worker.sim.physics import SENSE_FILTER, add_robot, build_space

try:  # pymunk's compiled chipmunk binding (pymunk 6.x and 7.x)
    from pymunk._chipmunk_cffi import ffi as _ffi
    from pymunk._chipmunk_cffi import lib as _lib
except ImportError:  # pragma: no cover - depends on the installed pymunk
    _ffi = _lib = None

Point = tuple[float, float]


class RayCaster:
    """A fixed set of segments cast together; their end points live in ``points``.

    The caller writes the start points into ``points[:n]`` and the end points into
    ``points[n:]`` (numpy, in place) and calls ``cast``. On the fast path chipmunk reads the
    points straight from that buffer (a float64 (2n, 2) array has ``cpVect[2n]``'s layout).
    """

    def __init__(self, space: pymunk.Space, shape_filter: pymunk.ShapeFilter, n: int,
                 fast: bool = True):
        self.points = np.zeros((2 * n, 2))
        self._n = n
        self._space, self._filter = space, shape_filter
        self.fast = fast and _lib is not None
        if self.fast:
            self._cp = space._space
            self._cfilter = _ffi.new("cpShapeFilter *", tuple(shape_filter))[0]
            self._info = _ffi.new("cpSegmentQueryInfo *")
            vec = _ffi.cast("cpVect *", _ffi.from_buffer(self.points))
            self._pairs = [(vec[k], vec[n + k]) for k in range(n)]  # views into the buffer

    def cast(self) -> list[float]:
        """Per segment, the fraction (0..1) of the way to the first shape hit; inf for none."""
        if not self.fast:
            pts = [(a, b) for a, b in self.points.tolist()]
            q, flt, n = self._space.segment_query_first, self._filter, self._n
            hits = [q(pts[k], pts[n + k], 0.0, flt) for k in range(n)]
            return [math.inf if h is None else h.alpha for h in hits]
        query, cp, flt, info = _lib.cpSpaceSegmentQueryFirst, self._cp, self._cfilter, self._info
        null, inf = _ffi.NULL, math.inf
        return [info.alpha if query(cp, a, b, 0.0, flt, info) != null else inf
                for a, b in self._pairs]


class Queries:
    """Single segment and nearest-point queries on one space, with one shape filter."""

    def __init__(self, space: pymunk.Space, shape_filter: pymunk.ShapeFilter, fast: bool = True):
        self._space = space
        self._filter = shape_filter
        self.fast = fast and _lib is not None
        if self.fast:
            self._cp = space._space
            self._cfilter = _ffi.new("cpShapeFilter *", tuple(shape_filter))[0]
            self._seg_info = _ffi.new("cpSegmentQueryInfo *")
            self._point_info = _ffi.new("cpPointQueryInfo *")

    def blocked(self, start: Point, end: Point) -> bool:
        """Does any shape lie on the segment?"""
        if not self.fast:
            return self._space.segment_query_first(start, end, 0.0, self._filter) is not None
        hit = _lib.cpSpaceSegmentQueryFirst(
            self._cp, start, end, 0.0, self._cfilter, self._seg_info
        )
        return bool(hit != _ffi.NULL)

    def nearest(self, point: Point, max_distance: float) -> float | None:
        """Distance from a point to the nearest shape surface within ``max_distance``, or None."""
        if not self.fast:
            hit = self._space.point_query_nearest(point, max_distance, self._filter)
            return None if hit is None else hit.distance
        found = _lib.cpSpacePointQueryNearest(
            self._cp, point, max_distance, self._cfilter, self._point_info
        )
        return None if found == _ffi.NULL else float(self._point_info.distance)
class SensorLayout:
    """Sensor geometry in the robot's frame (x forward, y left), computed once per robot.

    ``rays`` is (2·n_rays, 2): the start points of all rays, then their end points; the rays
    of sensor i are rows ``i·k .. i·k + k − 1`` for k rays per sensor.
    """

    def __init__(self, robot: RobotConfig):
        layout = np.array(robot.ir_layout, dtype=float)
        self.count = len(layout)
        self.positions = layout[:, :2]
        self.headings = np.radians(layout[:, 2])
        offsets = np.radians(np.array(robot.ir_rays, dtype=float))
        self.rays_per_sensor = len(offsets)
        angles = (self.headings[:, None] + offsets[None, :]).ravel()
        starts = np.repeat(self.positions, self.rays_per_sensor, axis=0)
        ends = starts + robot.ir_range * np.column_stack((np.cos(angles), np.sin(angles)))
        self.rays = np.vstack((starts, ends))
        self._rays_z = self.rays[:, 0] + 1j * self.rays[:, 1]
        # Anything a ray can hit lies within this distance of the robot's centre.
        self.reach = float(np.max(np.hypot(*self.positions.T))) + robot.ir_range

    def rays_to_world(self, x: float, y: float, theta: float, out: np.ndarray) -> None:
        """``rays`` placed at the pose, written into ``out`` ((2n, 2) float64, C order).

        Points as complex numbers: one multiply rotates them all, one add moves them — a
        third of the cost of a matrix product for 48 points.
        """
        z = out.view(np.complex128).reshape(-1)
        np.multiply(self._rays_z, complex(math.cos(theta), math.sin(theta)), out=z)
        np.add(z, complex(x, y), out=z)


class IRModel:
    """Enki's IR response and the 3-ray combination, in plain Python floats.

    Plain floats, not numpy: for 24 rays a list comprehension is several times cheaper than
    numpy's per-call overhead, and this runs every control step.
    """

    def __init__(self, robot: RobotConfig):
        self.numerator = robot.ir_m * (robot.ir_c - robot.ir_x0**2)
        self.x0, self.c = robot.ir_x0, robot.ir_c
        self.range_mm = robot.ir_range
        self.rays = len(robot.ir_rays)
        self.max = robot.ir_max

    def response(self, distance_mm: float) -> float:
        """Noiseless response to an obstacle at this distance; 0 beyond range (or inf)."""
        if not distance_mm <= self.range_mm:
            return 0.0
        x = distance_mm / 10.0  # the formula takes centimetres
        return self.numerator / (x * x - 2.0 * self.x0 * x + self.c)

    def readings(self, ray_fractions: list[float], noise: Sequence[float]) -> list[float]:
        """Raw readings from each ray's hit (fraction 0..1 of the range, inf for none).

        Each sensor reads its strongest ray, plus noise, clamped to 0..max. ``F`` falls with
        distance, so the strongest ray is the nearest hit: one ``F`` per sensor, not per ray.
        The formula is inlined (same as ``response``); a miss (inf) gives ``numerator/inf = 0``.
        """
        num, b, c, top = self.numerator, 2.0 * self.x0, self.c, self.max
        scale = self.range_mm / 10.0
        rays = iter(ray_fractions)
        out = []
        for nearest, n in zip(map(min, *[rays] * self.rays), noise, strict=True):
            x = nearest * scale
            v = num / (x * (x - b) + c) + n
            out.append(0.0 if v < 0.0 else (top if v > top else v))
        return out


class LightModel:
    """The ambient-light model for one sensor and one lamp, in plain Python floats."""

    def __init__(self, robot: RobotConfig):
        self.range = robot.light_range
        self.fov = math.radians(robot.light_fov)
        self.scale = 0.5 * math.pi / self.fov  # 1.5 for a ±60° view: cos reaches 0 at its edge
        self.gain, self.dark, self.floor = robot.light_gain, robot.light_dark, robot.light_floor

    def sees(self, distance: float, bearing: float) -> bool:
        """Is a lamp at this distance and bearing (rad off the heading) in range and in view?"""
        return distance < self.range and abs(bearing) < self.fov

    def drop(self, distance: float, bearing: float) -> float:
        """How much one visible lamp lowers the reading: cos(1.5·angle)·(range − d)/range·gain."""
        return math.cos(self.scale * bearing) * (self.range - distance) / self.range * self.gain

    def reading(self, total_drop: float, noise: float) -> float:
        """The raw reading from the summed drops of the visible lamps, floored, times noise."""
        return max(self.floor, self.dark - total_drop) * noise


def bearing(dx: float, dy: float, heading: float) -> float:
    """Angle of the direction (dx, dy) off ``heading``, wrapped to [−π, π)."""
    return (math.atan2(dy, dx) - heading + math.pi) % (2.0 * math.pi) - math.pi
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

    def pose(self) -> tuple[float, float, float]:
        """``(x mm, y mm, theta rad)``, theta in (−π, π]."""
        x, y, theta = self._pose()
        return x, y, math.atan2(math.sin(theta), math.cos(theta))

    def stop(self) -> None:
        self._command = (0.0, 0.0)
        self._body.velocity = (0.0, 0.0)
        self._body.angular_velocity = 0.0

    def _pose(self) -> tuple[float, float, float]:
        p = self._body.position
        return p.x, p.y, self._body.angle

    def _look_around(self) -> None:
        self._near = self._queries.nearest(self._body.position, self._layout.reach)


LIGHT_OFFSET, FRONT, REAR = 8, (0, 2, 3, 5), (6, 7)


def step_fitness(task: TaskConfig) -> Callable[[float, float, np.ndarray], float]:
    if task.kind == "obstacle":
        def obstacle(left: float, right: float, _inputs: np.ndarray) -> float:
            m1, m2 = max(0.0, left), max(0.0, right)
            return task.k1 * (m1 + m2) - task.k2 * abs(m1 - m2)
        return obstacle

    def photo(_left: float, _right: float, inputs: np.ndarray) -> float:
        light = inputs[LIGHT_OFFSET: LIGHT_OFFSET + 8].tolist()
        in_f = light[FRONT[0]] + light[FRONT[1]] + light[FRONT[2]] + light[FRONT[3]]
        in_r = light[REAR[0]] + light[REAR[1]]
        return task.k3 * in_f + task.k4 * abs(in_f - in_r)
    return photo


def preprocess(prox_raw: np.ndarray, light_raw: np.ndarray | None, robot: RobotConfig) -> np.ndarray:
    prox = prox_raw * (2.0 / robot.ir_max) - 1.0
    if light_raw is None:
        return prox
    light = np.clip((light_raw - robot.light_dark) / robot.light_gain, -1.0, 0.0)
    return np.concatenate((prox, light))


def run_episode(net: Network, body: SimBody, task: TaskConfig, steps: int | None = None) -> tuple[float, int, bool]:
    """The old loop: (fitness, steps, bumped)."""
    robot = body.config
    n_steps = task.steps if steps is None else steps
    with_light = task.kind == "phototaxis"
    term, bump = step_fitness(task), robot.bump_ir
    net.reset()
    fitness, done, bumped = 0.0, 0, False
    while done < n_steps and not bumped:
        prox = body.read_proximity()
        light = body.read_light() if with_light else None
        inputs = preprocess(prox, light, robot)
        out = net.step(inputs)
        left, right = out[:2].tolist()
        body.set_wheel_speeds(left, right)
        body.advance()
        fitness += term(left, right, inputs)
        bumped = body.touching() or max(prox.tolist()) >= bump
        done += 1
    body.stop()
    return float(fitness), done, bumped


def evaluate_episode(genome: Genome, world: World, robot: RobotConfig, task: TaskConfig,
                     seed: int, steps: int | None = None) -> tuple[float, int, bool]:
    """The old ``worker.evaluate.evaluate_episode`` (start drawn from the world)."""
    rng = np.random.default_rng(seed)
    pose = world.sample_start(rng)
    return run_episode(Network(genome), SimBody(world, robot, rng, start=pose), task, steps)
