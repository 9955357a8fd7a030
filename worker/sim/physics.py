"""A pymunk space built from a :class:`~common.world.World`: walls, obstacles and the robot's disc.

Top-down physics in millimetres, grams and seconds. Walls, static boxes and cylinders are
shapes on the space's static body. A movable obstacle is a dynamic body held back by
top-down floor friction: a pivot joint and a gear joint to the static body with ``max_bias = 0``
(they only resist motion, they never pull back) and ``max_force`` = μ·m·g, the way pymunk's
top-down examples model friction. The robot is a dynamic disc whose velocity the simulator
sets every control step from the wheel speeds; pymunk resolves its contacts.
"""

from __future__ import annotations

import math

import pymunk

from ens3.common.robot import RobotConfig
from ens3.common.world import Box, Cylinder, World

ROBOT_CATEGORY = 0b10
# Sensor queries see every shape except the robot's own body.
SENSE_FILTER = pymunk.ShapeFilter(mask=pymunk.ShapeFilter.ALL_MASKS() ^ ROBOT_CATEGORY)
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
    shape.filter = pymunk.ShapeFilter(categories=ROBOT_CATEGORY)
    space.add(body, shape)
    return body
