"""The Khepera's sensor models (docs/design.md §3), as pure numpy functions of distances and angles.

The IR response works on arrays with one row per robot of a lockstep batch
(``ens3/worker/sim/khepera.py``), elementwise; the lamp response is scalar and compiled, looped
over the batch by ``ens3/worker/sim/kernels.py``. Either way a robot's readings do not depend on
which robots share its batch.

* IR proximity — Enki's response (S. Magnenat et al., Enki, ``IRSensor::responseFunction``):
  ``F(x) = m·(c − x0²) / (x² − 2·x0·x + c)``, x in cm from the sensor, ``F = 0`` beyond the
  range. Each sensor casts 3 rays (−15°, 0°, +15° about its heading). **A sensor reads its
  strongest ray** (the nearest reflection dominates): a flat wall facing the sensor reads
  exactly ``F(d)``, and a thin wall end caught by one ray reads as strongly as a wall at the
  same distance. (A mean over the rays would make such a wall end read a third as strong —
  robots then drove into wall ends they could not see — and Enki's centre-minus-sides
  kernel can even go negative.) Then Gaussian noise (sd 20) and a clamp to ``0..1023``.
* Ambient light — the Khepera's ambient sensors read 500 in the dark and fall towards 50 next
  to a lamp. Each lamp that a sensor sees (``lamp_visible``: within ``light_range`` and
  ``±light_fov`` of its heading; and not occluded, which the simulator decides) lowers the
  reading by ``lamp_drop``: an irradiance ``E = cos(angle·90°/fov)·(ref/d)²·(1 − (d/range)²)``
  — Lambert's cosine for the angle, the inverse square for the distance (``ref`` =
  ``light_ref`` = 100 mm), a taper to 0 at the range — saturating as ``gain·(1 − e^−E)``.
  So a lamp is bright only close by (head-on: 59 % of the full drop at 100 mm, 98 % at 50 mm,
  5 % at 250 mm, about the noise): the light does not fill the arena, and the sensor
  saturates near a lamp. The drops add, floor 50, then ×U[0.95, 1.05] noise.
  ``lamp_visible_at`` and ``lamp_drop_at`` are the whole lamp response: change them to change it.
"""

from __future__ import annotations

import math

import numpy as np

from ens3.common.robot import RobotConfig
from ens3.worker.jit import jit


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
        # Anything a ray can hit lies within this distance of the robot's centre.
        self.radius = float(np.max(np.hypot(*self.positions.T)))
        self.reach = self.radius + robot.ir_range


class IRModel:
    """Enki's IR response and the 3-ray combination."""

    def __init__(self, robot: RobotConfig):
        self.numerator = robot.ir_m * (robot.ir_c - robot.ir_x0**2)
        self.x0, self.c = robot.ir_x0, robot.ir_c
        self.range_mm = robot.ir_range
        self.rays = len(robot.ir_rays)
        self.max = robot.ir_max
        # what the compiled IR kernel takes (ens3/worker/sim/kernels.py ``cast_ir``)
        self.params = np.array([self.range_mm / 10.0, self.numerator, self.x0, self.c, self.max])

    def response(self, distance_mm: float) -> float:
        """Noiseless response to an obstacle at this distance; 0 beyond range (or inf)."""
        if not distance_mm <= self.range_mm:
            return 0.0
        return float(ir_response_at(distance_mm / 10.0, self.numerator, self.x0, self.c))

    def readings(self, ray_fractions: np.ndarray, noise: np.ndarray) -> np.ndarray:
        """Raw readings (K, 8) from each ray's hit (K, 24; fraction 0..1 of the range, inf for
        none) and the noise (K, 8), as the IR kernel computes them.

        Each sensor reads its strongest ray, plus noise, clamped to 0..max. ``F`` falls with
        distance, so the strongest ray is the nearest hit: one ``F`` per sensor, not per ray.
        """
        fractions = np.asarray(ray_fractions, dtype=float)
        nearest = fractions.reshape(*np.shape(noise), self.rays).min(axis=-1)
        return np.asarray(_reading(nearest, np.asarray(noise, dtype=float), *self.params))


@jit
def ir_response_at(x_cm: float, numerator: float, x0: float, c: float) -> float:
    """Enki's response ``F(x)`` to a reflection x cm away (0 for x = inf: no hit)."""
    return numerator / (x_cm * (x_cm - 2.0 * x0) + c)


@jit
def ir_reading_at(fraction: float, noise: float, range_cm: float, numerator: float, x0: float,
                  c: float, top: float) -> float:
    """A sensor's raw reading from its nearest ray hit (fraction of the range, inf: none):
    the response plus noise, clamped to 0..top."""
    v = ir_response_at(fraction * range_cm, numerator, x0, c) + noise
    return min(max(v, 0.0), top)


_reading = np.vectorize(ir_reading_at, otypes=[float])


class LightModel:
    """The ambient-light model: the dark level, the floor, and the lamp response."""

    def __init__(self, robot: RobotConfig):
        self.range = robot.light_range
        self.fov = math.radians(robot.light_fov)
        self.scale = 0.5 * math.pi / self.fov  # 1.5 for a ±60° view: cos reaches 0 at its edge
        self.ref = robot.light_ref
        self.gain, self.dark, self.floor = robot.light_gain, robot.light_dark, robot.light_floor
        # what the compiled lamp kernel takes (ens3/worker/sim/kernels.py ``lamp_drops``)
        self.params = np.array([self.range, self.fov, self.scale, self.ref, self.gain])

    def sees(self, distance: np.ndarray | float, angle: np.ndarray | float) -> np.ndarray:
        """Is a lamp at this distance and bearing (rad off the heading) in range and in view?"""
        return lamp_visible(distance, angle, self)

    def drop(self, distance: np.ndarray | float, angle: np.ndarray | float) -> np.ndarray:
        """How much one visible lamp lowers the reading."""
        return lamp_drop(distance, angle, self)

    def reading(self, total_drop: np.ndarray | float, noise: np.ndarray | float) -> np.ndarray:
        """The raw reading from the summed drops of the visible lamps, floored, times noise."""
        return np.maximum(self.floor, self.dark - np.asarray(total_drop)) * noise


@jit
def lamp_visible_at(distance: float, angle: float, reach: float, fov: float) -> bool:
    """Could a sensor see a lamp at this distance (mm) and angle off its heading (rad)? Within
    ``reach`` (``light_range``) and ``±fov``. Only these lamps are checked for occlusion."""
    return distance < reach and abs(angle) < fov


@jit
def lamp_drop_at(distance: float, angle: float, reach: float, scale: float, ref: float,
                 gain: float) -> float:
    """The lamp response: how much one visible, unoccluded lamp lowers the reading,
    ``gain·(1 − exp(−E))``, ``E = cos(scale·angle)·(ref/d)²·(1 − (d/reach)²)``, d at least
    1 mm (a lamp closer than that saturates the sensor as fully)."""
    d = max(distance, 1.0)
    e = math.cos(scale * angle) * (ref / d) ** 2 * (1.0 - (d / reach) ** 2)
    # E ≥ 0 wherever the lamp is visible; clip anyway, so exp(−E) can never overflow.
    return gain * (1.0 - math.exp(-max(e, 0.0)))


@jit
def bearing_at(dx: float, dy: float, heading: float) -> float:
    """Angle of the direction (dx, dy) off ``heading``, wrapped to [−π, π)."""
    return (math.atan2(dy, dx) - heading + math.pi) % (2.0 * math.pi) - math.pi


_drop = np.vectorize(lamp_drop_at, otypes=[float])
_visible = np.vectorize(lamp_visible_at, otypes=[bool])
_bearing = np.vectorize(bearing_at, otypes=[float])


def lamp_visible(distance: np.ndarray | float, angle: np.ndarray | float,
                 light: LightModel) -> np.ndarray:
    """:func:`lamp_visible_at` over arrays (for tests and plots)."""
    return np.asarray(_visible(distance, angle, light.range, light.fov))


def lamp_drop(distance: np.ndarray | float, angle: np.ndarray | float,
              light: LightModel) -> np.ndarray:
    """:func:`lamp_drop_at` over arrays (for tests and plots)."""
    return np.asarray(_drop(distance, angle, light.range, light.scale, light.ref, light.gain))


def bearing(dx: np.ndarray | float, dy: np.ndarray | float,
            heading: np.ndarray | float) -> np.ndarray:
    """:func:`bearing_at` over arrays."""
    return np.asarray(_bearing(dx, dy, heading))
