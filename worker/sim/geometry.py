"""A world's shapes as numpy arrays, and vectorised ray and distance queries against them.

Every shape of a world becomes one or more **capsules** — a segment ``a → b`` with a radius
``r`` (DESIGN §3 geometry, as pymunk builds it in ``worker/sim/physics.py``): the four arena
walls (r = 0), the inside walls (rounded slabs, r = half the wall thickness), the four edges
of every box (r = 0), and every cylinder (a = b, r = its radius). One kind of primitive means
one formula per query for everything in the world.

A ray's first hit on the shapes is the smallest hit over the capsules, and the distance to the
shapes is the smallest distance to a capsule, so each query is one elementwise formula and a
``min``. The formulas are chipmunk's (``cpSegmentShapeSegmentQuery`` with its round ends,
``CircleSegmentQuery``, ``cpClosetPointOnSegment``), branch for branch: they agree with
pymunk's own queries to rounding (tests check it) — including chipmunk's quirk that a ray
whose line crosses a rounded wall's flat side is tested against that side only, never against
the round ends. Everything is elementwise — no reduction whose order depends on the array's
length — so a robot's numbers do not depend on which other robots share the arrays.

Rays start on the robot's body, which never overlaps a shape while the episode runs (contact
ends it), so the "ray starts inside a shape" case needs no handling; nor does a robot centre
inside a box (it would have touched the box first).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ens3.common.world import Box, Cylinder, World


@dataclass
class Primitives:
    """Capsules as a column table ``seg`` (8, S): rows a_x, a_y, b_x, b_y, the unit normal
    n_x, n_y (0, 0 for a disc), the radius r, and 1/|b − a|² (0 for a disc). Indexing the
    columns (``seg[:, idx]``) gathers every component at once, contiguous."""

    seg: np.ndarray

    @property
    def segments(self) -> int:
        return int(self.seg.shape[1])


def world_primitives(world: World, include_movable: bool = True) -> Primitives:
    """The static geometry of ``world`` (and its movable obstacles at their start poses)."""
    a = world.arena
    corners = [(0.0, 0.0), (a.width, 0.0), (a.width, a.height), (0.0, a.height)]
    segs: list[tuple[tuple[float, float], tuple[float, float], float]] = [
        (p, q, 0.0) for p, q in zip(corners, corners[1:] + corners[:1], strict=True)]
    half = world.wall_thickness / 2
    segs += [(w.start, w.end, half) for w in world.walls]
    items: list[Box | Cylinder] = [*world.boxes, *world.cylinders]
    for item in items:
        if item.movable and not include_movable:
            continue
        if isinstance(item, Cylinder):
            segs.append((item.center, item.center, item.radius))
        else:
            c = item.corners()
            segs += [(c[i], c[(i + 1) % 4], 0.0) for i in range(4)]
    return Primitives(seg=segment_table([s[0] for s in segs], [s[1] for s in segs],
                                        [s[2] for s in segs]))


def segment_table(starts: object, ends: object, radii: object) -> np.ndarray:
    """(8, S) from start points (S, 2), end points (S, 2) and radii (S,)."""
    a = np.asarray(starts, dtype=float).reshape(-1, 2)
    b = np.asarray(ends, dtype=float).reshape(-1, 2)
    d = b - a
    length2 = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]
    length = np.sqrt(length2)
    disc = length2 == 0.0
    safe = np.where(disc, 1.0, length)
    # chipmunk's normal: the right-hand perpendicular of the unit direction
    nx, ny = np.where(disc, 0.0, d[:, 1] / safe), np.where(disc, 0.0, -d[:, 0] / safe)
    inv = np.where(disc, 0.0, 1.0 / np.where(disc, 1.0, length2))
    return np.array([a[:, 0], a[:, 1], b[:, 0], b[:, 1], nx, ny,
                     np.broadcast_to(np.asarray(radii, dtype=float), nx.shape), inv]).reshape(8, -1)


def box_corners(center: tuple[float, float], size: tuple[float, float], angle: float) -> np.ndarray:
    """The four corners (4, 2) of a box at a pose (angle in radians), counter-clockwise."""
    c, s = math.cos(angle), math.sin(angle)
    hw, hh = size[0] / 2, size[1] / 2
    local = np.array([(-hw, -hh), (hw, -hh), (hw, hh), (-hw, hh)])
    return np.column_stack((center[0] + c * local[:, 0] - s * local[:, 1],
                            center[1] + s * local[:, 0] + c * local[:, 1]))


def segment_distance(px: np.ndarray, py: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """Distance from points ``(px, py)`` to capsules (``seg`` rows broadcast against them)."""
    ax, ay, bx, by, r = seg[0], seg[1], seg[2], seg[3], seg[6]
    dx, dy = ax - bx, ay - by
    qx, qy = px - bx, py - by
    t = (dx * qx + dy * qy) * seg[7]
    np.minimum(np.maximum(t, 0.0, out=t), 1.0, out=t)  # (np.clip's wrapper costs more)
    ex, ey = qx - dx * t, qy - dy * t
    return np.sqrt(ex * ex + ey * ey) - r


def ray_segment(ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray,
                seg: np.ndarray) -> np.ndarray:
    """Fraction (0..1) along each ray ``a → b`` to the first hit on a capsule; inf for a miss.

    chipmunk's ``cpSegmentShapeSegmentQuery``, branch for branch: if the ray's line crosses
    the capsule's side facing the ray start between its ends, the hit on that side (or none);
    otherwise the nearer round end (a disc has no side: only its round end counts). The
    crossing is solved as two cross products (fewer array operations than chipmunk's dot
    products, the same point to rounding). Fastest with every
    argument the same shape (numpy's broadcasting loops are several times slower).
    """
    nx, ny, sr = seg[4], seg[5], seg[6]
    ux, uy = seg[0] - ax, seg[1] - ay  # segment start relative to the ray start
    off = np.where(ux * nx + uy * ny > 0.0, -sr, sr)  # the side facing the ray start
    px, py = ux + nx * off, uy + ny * off
    ex, ey = seg[2] - seg[0], seg[3] - seg[1]
    dx, dy = bx - ax, by - ay
    with np.errstate(divide="ignore", invalid="ignore"):  # parallel: no crossing
        inv = 1.0 / (dx * ey - dy * ex)
        s = (px * dy - py * dx) * inv  # where along the side the line crosses it
        t = (px * ey - py * ex) * inv  # where along the ray
    side = (s >= 0.0) & (s <= 1.0)
    t = np.where(side & (t > 0.0) & (t < 1.0), t, np.inf)
    rounded = ~side & (sr != 0.0)
    if rounded.any():  # the round ends, only where they count (a small share of the rays)
        pick = np.nonzero(rounded)
        shape = t.shape
        each = [(v if v.shape == shape else np.broadcast_to(v, shape))[pick]
                for v in (ax, ay, bx, by, seg[0], seg[1], seg[2], seg[3], sr)]
        a_x, a_y, b_x, b_y, s_ax, s_ay, s_bx, s_by, r = each
        two = lambda u: np.concatenate((u, u))  # noqa: E731
        ends = np.array([np.concatenate((s_ax, s_bx)), np.concatenate((s_ay, s_by)), two(r)])
        both = ray_disc(two(a_x), two(a_y), two(b_x), two(b_y), ends)
        t[pick] = np.minimum(both[: len(r)], both[len(r):])
    return t


def ray_disc(ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray,
             disc: np.ndarray) -> np.ndarray:
    """Fraction (0..1) along each ray to the first crossing of a circle (rows c_x, c_y, r of
    ``disc``); inf for a miss. chipmunk's ``CircleSegmentQuery`` (query radius 0)."""
    dax, day = ax - disc[0], ay - disc[1]
    dbx, dby = bx - disc[0], by - disc[1]
    r = disc[2]
    aa, ab, bb = dax * dax + day * day, dax * dbx + day * dby, dbx * dbx + dby * dby
    qa = aa - 2.0 * ab + bb
    qb = ab - aa
    det = qb * qb - qa * (aa - r * r)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (-qb - np.sqrt(det)) / qa
    return np.where((det >= 0.0) & (qa > 0.0) & (t >= 0.0) & (t <= 1.0), t, np.inf)
