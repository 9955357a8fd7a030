"""A world's shapes as a capsule table, and compiled ray and distance queries against it.

Every shape of a world becomes one or more **capsules** — a segment ``a → b`` with a radius
``r`` (docs/design.md §3 geometry, as pymunk builds it in ``ens3/worker/sim/physics.py``): the four arena
walls (r = 0), the inside walls (rounded slabs, r = half the wall thickness), the four edges
of every box (r = 0), and every cylinder (a = b, r = its radius). One kind of primitive means
one formula per query for everything in the world.

A ray's first hit on the shapes is the smallest hit over the capsules, and the distance to the
shapes is the smallest distance to a capsule. The formulas are chipmunk's
(``cpSegmentShapeSegmentQuery`` with its round ends, ``CircleSegmentQuery``,
``cpClosetPointOnSegment``), branch for branch: they agree with pymunk's own queries to
rounding (tests check it) — including chipmunk's quirk that a ray whose line crosses a rounded
wall's flat side is tested against that side only, never against the round ends.

The queries are scalar functions compiled by numba (``ens3/worker/sim/kernels.py`` loops them over
a batch's robots): one robot's numbers come from its own loop iterations only, so they cannot
depend on which other robots share the batch (``ens3/worker/jit.py`` says how they are compiled).

Rays start on the robot's body, which never overlaps a shape while the episode runs (contact
ends it), so the "ray starts inside a shape" case needs no handling; nor does a robot centre
inside a box (it would have touched the box first).
"""

from __future__ import annotations

import math

import numpy as np

from ens3.common.world import Box, Cylinder, World
from ens3.worker.jit import jit

# Columns of a capsule row.
AX, AY, BX, BY, NX, NY, R, INV = range(8)


def world_primitives(world: World, include_movable: bool = True) -> np.ndarray:
    """The static geometry of ``world`` (and its movable obstacles at their start poses) as a
    capsule table (S, 8): per row a_x, a_y, b_x, b_y, the unit normal n_x, n_y (0, 0 for a
    disc), the radius r, and 1/|b − a|² (0 for a disc)."""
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
    table = np.empty((len(segs), 8))
    for i, (p, q, r) in enumerate(segs):
        set_capsule(table, i, p[0], p[1], q[0], q[1], r)
    return table


@jit
def box_corners_into(out: np.ndarray, x: float, y: float, w: float, h: float,
                     angle: float) -> None:
    """The four corners of a box centred at (x, y), counter-clockwise, into ``out`` (4, 2)."""
    c, s = math.cos(angle), math.sin(angle)
    hw, hh = w / 2, h / 2
    for i, (lx, ly) in enumerate(((-hw, -hh), (hw, -hh), (hw, hh), (-hw, hh))):
        out[i, 0] = x + (c * lx - s * ly)
        out[i, 1] = y + (s * lx + c * ly)


@jit
def set_capsule(tab: np.ndarray, j: int, ax: float, ay: float, bx: float, by: float,
                r: float) -> None:
    """Fill capsule row ``tab[j]`` from its ends and radius."""
    dx, dy = bx - ax, by - ay
    length2 = dx * dx + dy * dy
    tab[j, AX], tab[j, AY], tab[j, BX], tab[j, BY], tab[j, R] = ax, ay, bx, by, r
    if length2 == 0.0:  # a disc
        tab[j, NX] = tab[j, NY] = tab[j, INV] = 0.0
    else:  # chipmunk's normal: the right-hand perpendicular of the unit direction
        length = math.sqrt(length2)
        tab[j, NX], tab[j, NY], tab[j, INV] = dy / length, -dx / length, 1.0 / length2


@jit
def capsule_distance(px: float, py: float, tab: np.ndarray, j: int) -> float:
    """Distance from the point (px, py) to capsule ``tab[j]`` (negative inside)."""
    dx, dy = tab[j, AX] - tab[j, BX], tab[j, AY] - tab[j, BY]
    qx, qy = px - tab[j, BX], py - tab[j, BY]
    t = min(max((dx * qx + dy * qy) * tab[j, INV], 0.0), 1.0)
    ex, ey = qx - dx * t, qy - dy * t
    return math.sqrt(ex * ex + ey * ey) - tab[j, R]


@jit
def ray_capsule(ax: float, ay: float, bx: float, by: float, tab: np.ndarray, j: int) -> float:
    """Fraction (0..1) along the ray ``a → b`` to its first hit on capsule ``tab[j]``; inf for
    a miss.

    chipmunk's ``cpSegmentShapeSegmentQuery``, branch for branch: if the ray's line crosses
    the capsule's side facing the ray start between its ends, the hit on that side (or none);
    otherwise the nearer round end (a disc has no side: only its round end counts). The
    crossing is solved as two cross products (the same point as chipmunk's dot products, to
    rounding)."""
    nx, ny, sr = tab[j, NX], tab[j, NY], tab[j, R]
    cax, cay, cbx, cby = tab[j, AX], tab[j, AY], tab[j, BX], tab[j, BY]
    ux, uy = cax - ax, cay - ay  # segment start relative to the ray start
    off = -sr if ux * nx + uy * ny > 0.0 else sr  # the side facing the ray start
    px, py = ux + nx * off, uy + ny * off
    ex, ey = cbx - cax, cby - cay
    dx, dy = bx - ax, by - ay
    inv = 1.0 / (dx * ey - dy * ex)  # parallel: inf or nan, and no crossing below
    s = (px * dy - py * dx) * inv  # where along the side the line crosses it
    if s >= 0.0 and s <= 1.0:
        t = (px * ey - py * ex) * inv  # where along the ray
        return t if t > 0.0 and t < 1.0 else math.inf
    if sr == 0.0:
        return math.inf
    return min(ray_disc(ax, ay, bx, by, cax, cay, sr), ray_disc(ax, ay, bx, by, cbx, cby, sr))


@jit
def ray_disc(ax: float, ay: float, bx: float, by: float, cx: float, cy: float,
             r: float) -> float:
    """Fraction (0..1) along the ray to its first crossing of the circle (c, r); inf for a
    miss. chipmunk's ``CircleSegmentQuery`` (query radius 0)."""
    dax, day = ax - cx, ay - cy
    dbx, dby = bx - cx, by - cy
    aa, ab, bb = dax * dax + day * day, dax * dbx + day * dby, dbx * dbx + dby * dby
    qa = aa - 2.0 * ab + bb
    qb = ab - aa
    det = qb * qb - qa * (aa - r * r)
    if det >= 0.0 and qa > 0.0:
        t = (-qb - math.sqrt(det)) / qa
        if t >= 0.0 and t <= 1.0:
            return t
    return math.inf
