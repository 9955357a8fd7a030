"""The simulator's per-step work for a whole batch, compiled: IR rays, distances, lamps.

Each kernel loops over the batch's robots and, per robot, over its own world's capsules only:
its scene's rows ``lo..hi`` of the static table, then its own movable obstacles' rows. A
robot's numbers therefore come from its own iterations alone — bit-identical whichever robots
share the batch — and the per-robot cost is compiled arithmetic instead of dozens of numpy
calls, which is what makes small batches cheap (docs/lockstep.md). Capsules are addressed as
(table, row) rather than row views: a view costs a reference count per use.

Culls are conservative, so they change the cost, never the result: a capsule farther than a
sensor's IR range from it cannot return an IR hit, and a capsule that blocks the line from a
sensor to a lamp ``d`` away lies within ``d`` of the lamp and within ``d`` + the sensor radius
of the robot's centre.
"""

from __future__ import annotations

import math

import numpy as np

from ens3.worker.jit import jit
from ens3.worker.sim.geometry import box_corners_into, capsule_distance, ray_capsule, set_capsule
from ens3.worker.sim.sensors import bearing_at, ir_reading_at, lamp_drop_at, lamp_visible_at

MARGIN = 1e-6  # mm added to reaches, so rounding never drops a capsule at the edge
FAR = 1e9  # padding capsules sit here, out of everyone's reach


@jit
def _place(points: np.ndarray, x: float, y: float, c: float, s: float,
           px: np.ndarray, py: np.ndarray) -> None:
    """Robot-frame points placed at the pose (x, y, heading with cos c and sin s)."""
    for i in range(len(points)):
        lx, ly = points[i, 0], points[i, 1]
        px[i] = x + (c * lx - s * ly)
        py[i] = y + (s * lx + c * ly)


@jit
def cast_ir(x: np.ndarray, y: np.ndarray, angle: np.ndarray, scene: np.ndarray,
            seg: np.ndarray, lo: np.ndarray, hi: np.ndarray, mov: np.ndarray,
            sensors: np.ndarray, ends: np.ndarray, reach: float, ir: np.ndarray,
            noise: np.ndarray, out: np.ndarray, nearest: np.ndarray) -> None:
    """Per robot k and sensor i, ``out[k, i]``: the raw IR reading from the nearest hit of the
    sensor's rays, with ``noise[k, i]`` (``ir``: ``IRModel.params``); ``nearest[k]``: the
    distance from the robot's centre to the nearest capsule. ``sensors`` (n, 2) and ``ends``
    (n·rays, 2) are the rays' starts and ends in the robot's frame."""
    n = len(sensors)
    rays = len(ends) // n
    sx, sy = np.empty(n), np.empty(n)
    ex, ey = np.empty(len(ends)), np.empty(len(ends))
    frac = np.empty(n)
    ir_range = ir[0] * 10.0
    for k in range(len(x)):
        c, s = math.cos(angle[k]), math.sin(angle[k])
        _place(sensors, x[k], y[k], c, s, sx, sy)
        _place(ends, x[k], y[k], c, s, ex, ey)
        frac[:] = math.inf
        best = math.inf
        for t in range(2):  # the world's static capsules, then the robot's movable ones
            tab = seg if t == 0 else mov[k]
            first, last = (lo[scene[k]], hi[scene[k]]) if t == 0 else (0, mov.shape[1])
            for j in range(first, last):
                d = capsule_distance(x[k], y[k], tab, j)
                best = min(best, d)
                if d >= reach + MARGIN:
                    continue
                for i in range(n):
                    if capsule_distance(sx[i], sy[i], tab, j) < ir_range + MARGIN:
                        for r in range(i * rays, (i + 1) * rays):
                            frac[i] = min(frac[i], ray_capsule(sx[i], sy[i], ex[r], ey[r], tab, j))
        nearest[k] = best
        for i in range(n):
            out[k, i] = ir_reading_at(frac[i], noise[k, i], ir[0], ir[1], ir[2], ir[3], ir[4])


@jit
def nearest_distance(x: np.ndarray, y: np.ndarray, scene: np.ndarray, seg: np.ndarray,
                     lo: np.ndarray, hi: np.ndarray, mov: np.ndarray, out: np.ndarray) -> None:
    """Distance from each robot's centre to the nearest capsule of its world."""
    for k in range(len(x)):
        best = math.inf
        for j in range(lo[scene[k]], hi[scene[k]]):
            best = min(best, capsule_distance(x[k], y[k], seg, j))
        own = mov[k]
        for j in range(mov.shape[1]):
            best = min(best, capsule_distance(x[k], y[k], own, j))
        out[k] = best


@jit
def lamp_drops(x: np.ndarray, y: np.ndarray, angle: np.ndarray, scene: np.ndarray,
               seg: np.ndarray, lo: np.ndarray, hi: np.ndarray, mov: np.ndarray,
               lamps: np.ndarray, count: np.ndarray, lamp_seg: np.ndarray,
               sensors: np.ndarray, headings: np.ndarray, radius: float,
               light: np.ndarray, out: np.ndarray) -> None:
    """``out[k, i]``: the summed drops (in lamp order) of the lamps sensor i of robot k sees
    unoccluded. ``lamps`` (scenes, L, 2) with ``count`` lamps per scene; ``lamp_seg``
    (scenes, L, S): lamp-to-static-capsule distances; ``light``: range, fov, scale, ref,
    gain (``LightModel.params``)."""
    reach, fov, scale, ref, gain = light[0], light[1], light[2], light[3], light[4]
    n = len(sensors)
    sx, sy = np.empty(n), np.empty(n)
    far = reach + radius + MARGIN
    for k in range(len(x)):
        out[k, :] = 0.0
        sc = scene[k]
        lit = False
        for m in range(count[sc]):
            cx, cy = lamps[sc, m, 0] - x[k], lamps[sc, m, 1] - y[k]
            lit = lit or cx * cx + cy * cy < far * far
        if not lit:  # no lamp within light reach of any sensor: all dark
            continue
        _place(sensors, x[k], y[k], math.cos(angle[k]), math.sin(angle[k]), sx, sy)
        own = mov[k]
        for i in range(n):
            heading = angle[k] + headings[i]
            total = 0.0
            for m in range(count[sc]):
                lx, ly = lamps[sc, m, 0], lamps[sc, m, 1]
                dx, dy = lx - sx[i], ly - sy[i]
                d = math.hypot(dx, dy)
                off = bearing_at(dx, dy, heading)
                if not lamp_visible_at(d, off, reach, fov):
                    continue
                blocked = False  # does a capsule cut the line from the sensor to the lamp?
                for j in range(lo[sc], hi[sc]):
                    if lamp_seg[sc, m, j] < d + MARGIN \
                            and capsule_distance(x[k], y[k], seg, j) < d + radius + MARGIN \
                            and ray_capsule(sx[i], sy[i], lx, ly, seg, j) != math.inf:
                        blocked = True
                        break
                for j in range(mov.shape[1]):
                    if blocked:
                        break
                    blocked = capsule_distance(x[k], y[k], own, j) < d + radius + MARGIN \
                        and ray_capsule(sx[i], sy[i], lx, ly, own, j) != math.inf
                if not blocked:
                    total += lamp_drop_at(d, off, reach, scale, ref, gain)
            out[k, i] = total


@jit
def distances_to(px: np.ndarray, py: np.ndarray, seg: np.ndarray, out: np.ndarray) -> None:
    """``out[p, j]``: distance from point p to capsule j."""
    for p in range(len(px)):
        for j in range(len(seg)):
            out[p, j] = capsule_distance(px[p], py[p], seg, j)


@jit
def mover_capsules(pose: np.ndarray, shape: np.ndarray, out: np.ndarray) -> None:
    """Each row's movable obstacles at their poses (K, M, 3: x, y, angle) as capsules
    (K, 4·M, 8): a box's four edges, a cylinder's disc and three far paddings.
    ``shape`` (K, M, 3): kind (1 box, 0 cylinder, −1 none), then width, height or radius."""
    corners = np.empty((4, 2))
    for k in range(pose.shape[0]):
        rows = out[k]
        for m in range(pose.shape[1]):
            x, y, first = pose[k, m, 0], pose[k, m, 1], 0
            if shape[k, m, 0] == 1.0:
                box_corners_into(corners, x, y, shape[k, m, 1], shape[k, m, 2], pose[k, m, 2])
                for e in range(4):
                    a, b = corners[e], corners[(e + 1) % 4]
                    set_capsule(rows, 4 * m + e, a[0], a[1], b[0], b[1], 0.0)
                continue
            if shape[k, m, 0] == 0.0:
                set_capsule(rows, 4 * m, x, y, x, y, shape[k, m, 1])
                first = 1
            for e in range(first, 4):
                set_capsule(rows, 4 * m + e, FAR, FAR, FAR + 1.0, FAR, 0.0)


@jit
def wheel_velocities(left: np.ndarray, right: np.ndarray, noise: np.ndarray, angle: np.ndarray,
                     speed: float, dt: float, wheel_base: float, out: np.ndarray) -> None:
    """Per robot the body velocity (vx, vy, omega) that takes it, in one step ``dt``, exactly
    where its wheels (commands clipped to [−1, 1] × max speed × noise) would: the unicycle
    moves along the chord of its arc (mid-step heading, shortened by sin(h)/h), so a pure
    turn stays on the spot."""
    for k in range(len(angle)):
        vl = min(max(left[k], -1.0), 1.0) * speed * noise[k, 0]
        vr = min(max(right[k], -1.0), 1.0) * speed * noise[k, 1]
        omega = (vr - vl) / wheel_base
        half = 0.5 * omega * dt
        v = 0.5 * (vl + vr)
        if abs(half) > 1e-9:
            v *= math.sin(half) / half
        heading = angle[k] + half
        out[k, 0], out[k, 1], out[k, 2] = v * math.cos(heading), v * math.sin(heading), omega
