"""The simulated Khepera: driving, contacts, pushing, and what its sensors see."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ens3.common.robot import RobotConfig
from ens3.common.task import TaskConfig
from ens3.common.world import World, load_world, parse_world
from ens3.worker.evaluate import evaluate_episode
from ens3.worker.sim.khepera import CONTACT_TOLERANCE, SimBody
from ens3.worker.sim.sensors import IRModel

from .networks import constant_drive

ROBOT = RobotConfig()
QUIET = RobotConfig(ir_noise_sd=0.0, light_noise=0.0, wheel_noise=(1.0, 1.0))


def _body(world: World | str, pose: tuple[float, float, float], robot: RobotConfig = ROBOT,
          seed: int = 0) -> SimBody:
    w = load_world(world) if isinstance(world, str) else world
    return SimBody(w, robot, np.random.default_rng(seed), start=pose)


def _box_world(**extra: object) -> World:
    return parse_world({"name": "t", "arena": {"width": 800, "height": 800},
                        "starts": [{"pose": [100, 100, 0]}], **extra})


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_full_forward_bumps_when_distance_over_speed_says(seed: int) -> None:
    """Out ≈ 1 on both wheels from 400 mm: contact after (400 − radius)/(8 mm per step) steps.

    Speed 10 units × 8 mm/s × dt 0.1 s = 8 mm a step; the wheel noise averages 1.0.
    """
    result = evaluate_episode(constant_drive(10.0, 10.0), load_world("open_arena"), ROBOT,
                              TaskConfig(), seed, start=(400.0, 400.0, 0.0))
    predicted = (800 - 400 - ROBOT.radius - CONTACT_TOLERANCE) / (ROBOT.speed_mm * ROBOT.dt)
    assert result.bumped
    assert result.steps == pytest.approx(predicted, rel=0.05)


def test_turning_on_the_spot() -> None:
    """Wheels at −1 and +1 turn the robot by 2·v·dt/wheel_base a step and leave it in place."""
    body = _body("open_arena", (400.0, 400.0, 0.0), QUIET)
    for _ in range(5):
        body.set_wheel_speeds(-1.0, 1.0)
        body.advance()
    x, y, theta = body.pose()
    assert theta == pytest.approx(5 * 2 * 80.0 * 0.1 / 52.0)
    assert math.dist((x, y), (400.0, 400.0)) < 1e-6


def test_arc_is_integrated_exactly() -> None:
    """With unequal wheels the robot follows the circle of radius b/2·(vr+vl)/(vr−vl)."""
    body = _body("open_arena", (400.0, 300.0, 0.0), QUIET)
    for _ in range(20):
        body.set_wheel_speeds(0.5, 1.0)
        body.advance()
    radius = 52.0 / 2 * (1.0 + 0.5) / (1.0 - 0.5)  # 78 mm, centre at (400, 378)
    x, y, _ = body.pose()
    assert math.dist((x, y), (400.0, 300.0 + radius)) == pytest.approx(radius, abs=1e-3)


def test_movable_obstacle_moves_when_pushed() -> None:
    """Driving into a movable cylinder pushes it along."""
    world = _box_world(cylinders=[{"center": [400, 500], "radius": 40, "movable": True}])
    body = _body(world, (400.0, 380.0, math.pi / 2))
    for _ in range(30):
        body.set_wheel_speeds(1.0, 1.0)
        body.advance()
    (cx, cy), = body.movable_positions()
    assert cy > 560.0 and abs(cx - 400.0) < 20.0
    assert body.touching()


def test_static_obstacle_stops_the_robot() -> None:
    """A static box does not give way: the robot sinks in by at most one step's travel.

    (The velocity is set from the wheels each step, so pymunk undoes each step's overlap
    on the next one; 0.5 mm allows for its collision slop.)
    """
    world = _box_world(boxes=[{"center": [400, 500], "size": [200, 100]}])
    body = _body(world, (400.0, 380.0, math.pi / 2))
    for _ in range(30):
        body.set_wheel_speeds(1.0, 1.0)
        body.advance()
        _, y, _ = body.pose()
        assert 450.0 - y > ROBOT.radius - 1.05 * ROBOT.speed_mm * ROBOT.dt - 0.5
    assert body.touching() and body.movable_positions() == []


def test_touching_only_at_contact() -> None:
    """touching() is False with a gap of 1 mm and True at 0.05 mm."""
    assert not _body("open_arena", (800 - ROBOT.radius - 1.0, 400.0, 0.0)).touching()
    assert _body("open_arena", (800 - ROBOT.radius - 0.05, 400.0, 0.0)).touching()


def test_front_sensors_read_the_formula_at_a_wall() -> None:
    """Noiseless, a wall 30 mm in front of sensors 2 and 3 reads F(3 cm); the rear reads 0."""
    x = 800.0 - 24.5 - 30.0  # sensors 2 and 3 sit 24.5 mm ahead of the centre
    reading = _body("open_arena", (x, 400.0, 0.0), QUIET).read_proximity()
    want = IRModel(QUIET).response(30.0)
    assert reading[2] == pytest.approx(want) and reading[3] == pytest.approx(want)
    assert reading[6] == reading[7] == 0.0
    assert reading[0] == reading[5] == 0.0  # the side sensors look along the wall


def test_ir_noise_is_clamped_and_seeded() -> None:
    """Far from everything readings are noise, within 0..1023; the same seed repeats them."""
    a = _body("open_arena", (400.0, 400.0, 0.0), seed=5).read_proximity()
    b = _body("open_arena", (400.0, 400.0, 0.0), seed=5).read_proximity()
    c = _body("open_arena", (400.0, 400.0, 0.0), seed=6).read_proximity()
    assert (a >= 0).all() and (a <= 1023).all() and a.max() > 0
    assert a.tolist() == b.tolist() and a.tolist() != c.tolist()


def test_light_sees_a_lamp_ahead_and_not_through_a_wall() -> None:
    """A lamp 100 mm ahead darkens the front sensors; a wall between leaves all at 500."""
    lamp = {"lights": [{"position": [500, 400]}]}
    open_body = _body(_box_world(**lamp), (400.0, 400.0, 0.0), QUIET)
    front = open_body.read_light()
    assert front[2] < 300 and front[3] < 300
    assert front[6] == front[7] == 500.0
    walled = _box_world(walls=[{"from": [460, 300], "to": [460, 500]}], **lamp)
    assert _body(walled, (400.0, 400.0, 0.0), QUIET).read_light().tolist() == [500.0] * 8


def test_light_without_lamps_is_dark_with_noise() -> None:
    """No lamps: every reading is 500 × U[0.95, 1.05]."""
    light = _body("open_arena", (400.0, 400.0, 0.0)).read_light()
    assert ((light >= 475) & (light <= 525)).all() and len(set(light.tolist())) == 8


def test_wheel_positions() -> None:
    """The wheels sit half a wheel base to the left (+y) and right of the centre."""
    left, right = _body("open_arena", (400.0, 400.0, 0.0)).wheel_positions()
    assert left == pytest.approx((400.0, 426.0)) and right == pytest.approx((400.0, 374.0))


def test_light_reading_matches_the_model_at_a_turned_pose() -> None:
    """Facing +y with a lamp 100 mm ahead, sensor 2 (24.5 mm ahead, 5.5 mm left) reads the formula."""
    world = _box_world(lights=[{"position": [400, 500]}])
    light = _body(world, (400.0, 400.0, math.pi / 2), QUIET).read_light()
    # sensor 2 sits at (400 − 5.5, 424.5) looking along +y
    d = math.hypot(5.5, 500 - 424.5)
    angle = math.atan2(5.5, 500 - 424.5)
    e = math.cos(1.5 * angle) * (100 / d) ** 2 * (1 - (d / 300) ** 2)
    want = 500 - 450 * (1 - math.exp(-e))
    assert light[2] == pytest.approx(want)
    assert light[2] == pytest.approx(light[3])  # sensor 3 is its mirror image
