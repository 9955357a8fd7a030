"""A pymunk space built from a :class:`~common.world.World`: walls, obstacles and the robot's disc.

Top-down physics in millimetres, grams and seconds. Walls, static boxes and cylinders are
shapes on the space's static body. A movable obstacle is a dynamic body held back by
top-down floor friction: a pivot joint and a gear joint to the static body with ``max_bias = 0``
(they only resist motion, they never pull back) and ``max_force`` = μ·m·g, the way pymunk's
top-down examples model friction. The robot is a dynamic disc whose velocity the simulator
sets every control step from the wheel speeds; pymunk resolves its contacts.

A lockstep batch (``ens3/worker/sim/khepera.py``) puts the robots of episodes in the same world into
one shared space — robots never collide with robots (their filter masks each other out), and
the sensors never see them (they are computed from the world's own geometry) — and gives an
episode whose world has movable obstacles a space of its own, since its obstacles must feel
only its robot. :class:`Drive` sets the velocities, steps the spaces and reads the poses back.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk

try:  # pymunk's compiled chipmunk binding (pymunk 6.x and 7.x): skips the per-call wrapping
    from pymunk._chipmunk_cffi import lib as _lib
except ImportError:  # pragma: no cover - depends on the installed pymunk
    _lib = None

from ens3.common.robot import RobotConfig
from ens3.common.world import Box, Cylinder, World

ROBOT_CATEGORY = 0b10
# Sensor queries see every shape except the robot's own body.
SENSE_FILTER = pymunk.ShapeFilter(mask=pymunk.ShapeFilter.ALL_MASKS() ^ ROBOT_CATEGORY)
# A robot collides with everything but other robots (robots of a batch share a space).
ROBOT_FILTER = pymunk.ShapeFilter(categories=ROBOT_CATEGORY,
                                  mask=pymunk.ShapeFilter.ALL_MASKS() ^ ROBOT_CATEGORY)
ROBOT_MASS = 80.0  # g, a Khepera I
OBSTACLE_DENSITY = 0.002  # g/mm² of floor area (a 100 mm × 100 mm box weighs 20 g)
FLOOR_FRICTION = 0.6  # μ between a pushed obstacle and the floor
GRAVITY = 9810.0  # mm/s²
# Remaining overlap after 1 s: tiny, so a contact is pushed apart within about one step.
COLLISION_BIAS = 1e-12


def build_space(world: World) -> tuple[pymunk.Space, list[pymunk.Body]]:
    """The static geometry and the movable obstacles; returns the space and the movable bodies."""
    space = pymunk.Space()
    space.collision_bias = COLLISION_BIAS
    static = space.static_body
    a = world.arena
    corners = [(0.0, 0.0), (a.width, 0.0), (a.width, a.height), (0.0, a.height)]
    edges = list(zip(corners, corners[1:] + corners[:1], strict=True))
    segments = [pymunk.Segment(static, p, q, 0.0) for p, q in edges]
    # Inside walls are rounded slabs: a wall end has a width the IR rays can catch.
    half = world.wall_thickness / 2
    segments += [pymunk.Segment(static, w.start, w.end, half) for w in world.walls]
    space.add(*segments)
    movable: list[pymunk.Body] = []
    items: list[Box | Cylinder] = [*world.boxes, *world.cylinders]
    for item in items:
        if item.movable:
            movable.append(_add_movable(space, item))
        else:
            space.add(_static_shape(static, item))
    return space, movable


def _static_shape(static: pymunk.Body, item: Box | Cylinder) -> pymunk.Shape:
    if isinstance(item, Cylinder):
        return pymunk.Circle(static, item.radius, offset=item.center)
    return pymunk.Poly(static, item.corners())


def _add_movable(space: pymunk.Space, item: Box | Cylinder) -> pymunk.Body:
    if isinstance(item, Cylinder):
        mass = OBSTACLE_DENSITY * math.pi * item.radius**2
        body = pymunk.Body(mass, pymunk.moment_for_circle(mass, 0.0, item.radius))
        shape: pymunk.Shape = pymunk.Circle(body, item.radius)
        reach = item.radius
    else:
        w, h = item.size
        mass = OBSTACLE_DENSITY * w * h
        body = pymunk.Body(mass, pymunk.moment_for_box(mass, (w, h)))
        shape = pymunk.Poly.create_box(body, (w, h))
        body.angle = math.radians(item.angle)
        reach = 0.5 * math.hypot(w, h)
    body.position = item.center
    friction = FLOOR_FRICTION * mass * GRAVITY
    pivot = pymunk.PivotJoint(space.static_body, body, (0.0, 0.0), (0.0, 0.0))
    gear = pymunk.GearJoint(space.static_body, body, 0.0, 1.0)
    pivot.max_bias, pivot.max_force = 0.0, friction
    gear.max_bias, gear.max_force = 0.0, friction * reach / 2.0
    space.add(body, shape, pivot, gear)
    return body


def add_robot(space: pymunk.Space, robot: RobotConfig, pose: tuple[float, float, float]) -> pymunk.Body:
    """The Khepera's disc at ``(x, y, theta_rad)``."""
    body = pymunk.Body(ROBOT_MASS, pymunk.moment_for_circle(ROBOT_MASS, 0.0, robot.radius))
    body.position = pose[:2]
    body.angle = pose[2]
    shape = pymunk.Circle(body, robot.radius)
    shape.filter = ROBOT_FILTER
    space.add(body, shape)
    return body


class Drive:
    """The robots' bodies of a batch, row by row, in their spaces.

    ``spaces[i]`` is the space of row i (shared rows share a space object). ``fast`` calls
    chipmunk through pymunk's cffi handle (a fifth of the cost of the property setters); both
    paths do the same chipmunk calls (``cpBodySetVelocity``, ``cpSpaceStep``, ...).
    """

    def __init__(self, bodies: list[pymunk.Body], spaces: list[pymunk.Space], fast: bool = True):
        self.bodies, self.spaces = bodies, spaces
        self.fast = fast and _lib is not None
        self._unique = _unique(spaces)
        self._every = self._unique  # kept through keep(), for close()
        self._handles = [b._body for b in bodies]
        self._cp_spaces = [sp._space for sp in self._unique]

    def close(self) -> None:
        """Empty every space the batch had (shapes and bodies out) while none is locked.

        Left to themselves, a space, its bodies and shapes are freed by pymunk's finalizers in
        whatever order the cyclic garbage collector picks; a body freed while its space is being
        iterated (locked) aborts the whole process in chipmunk. Emptied, nothing is left to
        remove then."""
        for space in self._every:
            space.remove(*space.shapes, *space.bodies)

    def poses(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x, y, angle (raw, unwrapped) of every row."""
        return body_poses(self.bodies, self.fast)

    def step(self, vx: np.ndarray, vy: np.ndarray, omega: np.ndarray, dt: float) -> None:
        """Set each row's velocity and step every space once."""
        if self.fast:
            set_v, set_w, step = _lib.cpBodySetVelocity, _lib.cpBodySetAngularVelocity, \
                _lib.cpSpaceStep
            for h, x, y, w in zip(self._handles, vx.tolist(), vy.tolist(), omega.tolist(),
                                  strict=True):
                set_v(h, (x, y))
                set_w(h, w)
            for space in self._cp_spaces:
                step(space, dt)
            return
        for body, x, y, w in zip(self.bodies, vx.tolist(), vy.tolist(), omega.tolist(),
                                 strict=True):
            body.velocity = (x, y)
            body.angular_velocity = w
        for sp in self._unique:
            sp.step(dt)

    def halt(self) -> None:
        """Zero every row's velocity (no step)."""
        for body in self.bodies:
            body.velocity = (0.0, 0.0)
            body.angular_velocity = 0.0

    def replace(self, row: int, body: pymunk.Body, space: pymunk.Space) -> None:
        """Row's body leaves its space; ``body`` (already in ``space``) takes the row."""
        old = self.bodies[row]
        self.spaces[row].remove(old, *old.shapes)
        self.bodies[row], self.spaces[row] = body, space
        if all(space is not s for s in self._every):
            self._every = [*self._every, space]
        self._index()

    def discard(self, space: pymunk.Space) -> None:
        """A space no row uses any more: emptied now (see :meth:`close`) and forgotten."""
        if any(space is s for s in self.spaces):
            return
        space.remove(*space.shapes, *space.bodies)
        self._every = [s for s in self._every if s is not space]

    def keep(self, rows: list[int]) -> None:
        """Keep these rows; the bodies of the others leave their spaces."""
        kept = set(rows)
        for i, (body, space) in enumerate(zip(self.bodies, self.spaces, strict=True)):
            if i not in kept:
                space.remove(body, *body.shapes)
        self.bodies = [self.bodies[i] for i in rows]
        self.spaces = [self.spaces[i] for i in rows]
        self._index()

    def _index(self) -> None:
        self._unique = _unique(self.spaces)
        self._handles = [b._body for b in self.bodies]
        self._cp_spaces = [sp._space for sp in self._unique]


def body_poses(bodies: list[pymunk.Body], fast: bool = True) -> tuple[np.ndarray, np.ndarray,
                                                                         np.ndarray]:
    """x, y, angle (raw, unwrapped) of these bodies."""
    if fast and _lib is not None:
        get_p, get_a = _lib.cpBodyGetPosition, _lib.cpBodyGetAngle
        handles = [b._body for b in bodies]
        ps = [get_p(h) for h in handles]
        return (np.array([p.x for p in ps]), np.array([p.y for p in ps]),
                np.array([get_a(h) for h in handles]))
    qs = [b.position for b in bodies]
    return (np.array([p.x for p in qs]), np.array([p.y for p in qs]),
            np.array([b.angle for b in bodies]))


def _unique(spaces: list[pymunk.Space]) -> list[pymunk.Space]:
    return list({id(s): s for s in spaces}.values())
