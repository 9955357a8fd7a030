"""The Khepera's sensor models (DESIGN §3), as pure numpy functions of distances and angles.

* IR proximity — Enki's response (S. Magnenat et al., Enki, ``IRSensor::responseFunction``):
  ``F(x) = m·(c − x0²) / (x² − 2·x0·x + c)``, x in cm from the sensor, ``F = 0`` beyond the
  range. Each sensor casts 3 rays (−15°, 0°, +15° about its heading). **A sensor reads its
  strongest ray** (the nearest reflection dominates): a flat wall facing the sensor reads
  exactly ``F(d)``, and a thin wall end caught by one ray reads as strongly as a wall at the
  same distance. (A mean over the rays would make such a wall end read a third as strong —
  robots then drove into wall ends they could not see — and Enki's centre-minus-sides
  kernel can even go negative.) Then Gaussian noise (sd 20) and a clamp to ``0..1023``.
* Ambient light — the Khepera's ambient sensors (TSL-type photodiodes) read 500 in the dark
  and fall towards 50 next to a lamp. Each lamp that a sensor sees (within ``light_range`` and
  ``±light_fov`` of its heading, not occluded) lowers the reading by :func:`lamp_response`:
  an irradiance ``E = cos(angle·90°/fov) · (ref/d)² · (1 − (d/range)²)`` — Lambert's cosine
  for the angle, the inverse square for the distance (``ref`` = ``light_ref`` = 100 mm), a
  taper to 0 at the range — saturating as ``gain·(1 − e^−E)``. So a lamp is bright only close
  by (head-on: 59 % of the full drop at 100 mm, 98 % at 50 mm, 5 % at 250 mm, about the
  noise): the light does not fill the arena, and the sensor saturates near the lamp. The
  drops add, floor 50, then ×U[0.95, 1.05] noise. Occlusion is decided by the simulator.

Both are plain Python floats, not numpy: for 8 sensors numpy's per-call overhead costs more
than the arithmetic, and this runs every control step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ens3.common.robot import RobotConfig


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
        self.ref = robot.light_ref
        self.gain, self.dark, self.floor = robot.light_gain, robot.light_dark, robot.light_floor

    def sees(self, distance: float, bearing: float) -> bool:
        """Is a lamp at this distance and bearing (rad off the heading) in range and in view?"""
        return distance < self.range and abs(bearing) < self.fov

    def drop(self, distance: float, bearing: float) -> float:
        """How much one visible lamp lowers the reading (:func:`lamp_response`)."""
        return float(lamp_response(distance, bearing, self))

    def reading(self, total_drop: float, noise: float) -> float:
        """The raw reading from the summed drops of the visible lamps, floored, times noise."""
        return max(self.floor, self.dark - total_drop) * noise


def lamp_response(distance: Any, angle: Any, light: LightModel) -> Any:
    """The drop one visible lamp causes at ``distance`` mm and ``angle`` rad off the sensor's
    heading: ``gain·(1 − exp(−E))``, ``E = cos(scale·angle)·(ref/d)²·(1 − (d/range)²)``, d at
    least 1 mm. Elementwise: floats in, a float out (math, cheap per step); arrays in, an
    array out (numpy)."""
    xp: Any = math if isinstance(distance, float | int) and isinstance(angle, float | int) \
        else np
    d = xp.maximum(distance, 1.0) if xp is np else max(distance, 1.0)
    taper = 1.0 - (d / light.range) ** 2
    e = xp.cos(light.scale * angle) * (light.ref / d) ** 2 * taper
    return light.gain * (1.0 - xp.exp(-e))


def bearing(dx: float, dy: float, heading: float) -> float:
    """Angle of the direction (dx, dy) off ``heading``, wrapped to [−π, π)."""
    return (math.atan2(dy, dx) - heading + math.pi) % (2.0 * math.pi) - math.pi
