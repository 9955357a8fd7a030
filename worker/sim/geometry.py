"""A world's shapes as numpy arrays, and vectorised ray and distance queries against them.

Every shape of a world becomes one or more *primitives* (DESIGN §3 geometry, as pymunk builds it
in ``worker/sim/physics.py``):

* **segments** ``a → b`` with a radius ``r`` (a capsule): the four arena walls (r = 0), the
  inside walls (rounded slabs, r = half the wall thickness), and the four edges of every box
  (r = 0);
* **discs** (centre, radius): every cylinder.

A ray's first hit on the shapes is the smallest hit over the primitives, and the distance to
the shapes is the smallest distance to a primitive, so each query is one elementwise formula
per primitive kind and a ``min``. The formulas are chipmunk's (``cpSegmentShapeSegmentQuery``
with its round ends, ``CircleSegmentQuery``, ``cpClosetPointOnSegment``), branch for branch:
they agree with pymunk's own queries to rounding (tests check it) — including chipmunk's
quirk that a ray whose line crosses a rounded wall's flat side is tested against that side
only, never against the round ends. Everything is elementwise — no reduction whose order depends on
the array's length — so a robot's numbers do not depend on which other robots share the arrays.

Rays start on the robot's body, which never overlaps a shape while the episode runs (contact
ends it), so the "ray starts inside a shape" case needs no handling; nor does a robot centre
inside a box (it would have touched the box first).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ens3.common.world import Box, Cylinder, World

_RAD = np.float64


@dataclass
class Primitives:
    """Segments (``sa``, ``sb``: (S, 2), unit normals ``sn``, radii ``sr``) and discs (``dc``:
    (D, 2), radii ``dr``). Movable shapes come last in each kind (``moving_*`` index them)."""

    sa: np.ndarray
    sb: np.ndarray
    sn: np.ndarray
    sr: np.ndarray
    dc: np.ndarray
    dr: np.ndarray

    @property
    def segments(self) -> int:
        return len(self.sr)

    @property
    def discs(self) -> int:
        return len(self.dr)


def world_primitives(world: World, include_movable: bool = True) -> Primitives:
    """The static geometry of ``world`` (and its movable obstacles at their start poses)."""
    a = world.arena
    corners = [(0.0, 0.0), (a.width, 0.0), (a.width, a.height), (0.0, a.height)]
    segs: list[tuple[tuple[float, float], tuple[float, float], float]] = [
        (p, q, 0.0) for p, q in zip(corners, corners[1:] + corners[:1], strict=True)]
    discs: list[tuple[tuple[float, float], float]] = []
    half = world.wall_thickness / 2
    segs += [(w.start, w.end, half) for w in world.walls]
    items: list[Box | Cylinder] = [*world.boxes, *world.cylinders]
    for item in items:
        if item.movable and not include_movable:
            continue
        if isinstance(item, Cylinder):
            discs.append((item.center, item.radius))
        else:
            c = item.corners()
            segs += [(c[i], c[(i + 1) % 4], 0.0) for i in range(4)]
    sa = np.array([s[0] for s in segs], dtype=_RAD)
    sb = np.array([s[1] for s in segs], dtype=_RAD)
    return Primitives(sa=sa, sb=sb, sn=_normals(sa, sb), sr=np.array([s[2] for s in segs]),
                      dc=np.array([d[0] for d in discs], dtype=_RAD).reshape(-1, 2),
                      dr=np.array([d[1] for d in discs], dtype=_RAD))


def moved_box(center: tuple[float, float], size: tuple[float, float], angle: float) -> np.ndarray:
    """The four corners (4, 2) of a box at a pose (angle in radians), counter-clockwise."""
    c, s = math.cos(angle), math.sin(angle)
    hw, hh = size[0] / 2, size[1] / 2
    local = np.array([(-hw, -hh), (hw, -hh), (hw, hh), (-hw, hh)])
    return np.column_stack((center[0] + c * local[:, 0] - s * local[:, 1],
                            center[1] + s * local[:, 0] + c * local[:, 1]))


def _normals(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """chipmunk's segment normal: the right-hand perpendicular of the unit direction."""
    d = b - a
    length = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]).reshape(-1, 1)
    u = d / length
    return np.column_stack((u[:, 1], -u[:, 0])).reshape(-1, 2)


def segment_distance(px: np.ndarray, py: np.ndarray, a: np.ndarray, b: np.ndarray,
                     r: np.ndarray) -> np.ndarray:
    """Distance from points ``(px, py)`` to capsules ``a → b`` of radius ``r`` (broadcast)."""
    ax, ay, bx, by = a[..., 0], a[..., 1], b[..., 0], b[..., 1]
    dx, dy = ax - bx, ay - by
    t = (dx * (px - bx) + dy * (py - by)) / (dx * dx + dy * dy)
    np.clip(t, 0.0, 1.0, out=t)
    ex, ey = px - (bx + dx * t), py - (by + dy * t)
    return np.sqrt(ex * ex + ey * ey) - r


def disc_distance(px: np.ndarray, py: np.ndarray, c: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Distance from points to disc edges (negative inside)."""
    ex, ey = px - c[..., 0], py - c[..., 1]
    return np.sqrt(ex * ex + ey * ey) - r


def ray_segment(ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray,
                sa: np.ndarray, sb: np.ndarray, sn: np.ndarray, sr: np.ndarray) -> np.ndarray:
    """Fraction (0..1) along each ray ``a → b`` to the first hit on a capsule; inf for a miss.

    chipmunk's ``cpSegmentShapeSegmentQuery``: if the ray's line passes between the ends of
    the side facing it, the hit on that side (or none); otherwise the nearer round end.
    """
    nx, ny = sn[..., 0], sn[..., 1]
    d = (sa[..., 0] - ax) * nx + (sa[..., 1] - ay) * ny
    flip = np.where(d > 0.0, -1.0, 1.0)
    ox, oy = flip * nx * sr - ax, flip * ny * sr - ay  # move the side towards the ray by r
    dx, dy = bx - ax, by - ay
    cross_a = dx * (sa[..., 1] + oy) - dy * (sa[..., 0] + ox)
    cross_b = dx * (sb[..., 1] + oy) - dy * (sb[..., 0] + ox)
    d_offset = d + flip * sr
    ad = -d_offset
    bd = dx * nx + dy * ny - d_offset
    side = cross_a * cross_b <= 0.0
    hit = side & (ad * bd < 0.0)
    t = np.where(hit, ad / np.where(hit, ad - bd, 1.0), np.inf)
    rounded = ~side & (sr != 0.0)
    if rounded.any():  # the round ends, only where they count (a small share of the rays)
        shape = np.broadcast_shapes(ax.shape, sa.shape[:-1])
        pick = np.nonzero(rounded)
        a_x, a_y = np.broadcast_to(ax, shape)[pick], np.broadcast_to(ay, shape)[pick]
        b_x, b_y = np.broadcast_to(bx, shape)[pick], np.broadcast_to(by, shape)[pick]
        r = np.broadcast_to(sr, shape)[pick]
        ends = np.minimum(
            ray_disc(a_x, a_y, b_x, b_y, np.broadcast_to(sa, (*shape, 2))[pick], r),
            ray_disc(a_x, a_y, b_x, b_y, np.broadcast_to(sb, (*shape, 2))[pick], r))
        t[pick] = ends
    return t


def ray_disc(ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray,
             c: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Fraction (0..1) along each ray to the first crossing of a circle; inf for a miss.

    chipmunk's ``CircleSegmentQuery`` (query radius 0).
    """
    dax, day = ax - c[..., 0], ay - c[..., 1]
    dbx, dby = bx - c[..., 0], by - c[..., 1]
    aa, ab, bb = dax * dax + day * day, dax * dbx + day * dby, dbx * dbx + dby * dby
    qa = aa - 2.0 * ab + bb
    qb = ab - aa
    det = qb * qb - qa * (aa - r * r)
    t = (-qb - np.sqrt(np.maximum(det, 0.0))) / np.where(qa > 0.0, qa, 1.0)
    return np.where((det >= 0.0) & (qa > 0.0) & (t >= 0.0) & (t <= 1.0), t, np.inf)
