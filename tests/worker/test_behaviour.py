"""The phototaxis behaviour metric: reach a lamp facing it, stay, distance at the end."""

from __future__ import annotations

import numpy as np

from ens3.common.robot import RobotConfig
from ens3.common.world import World
from ens3.worker.behaviour import episode_behaviours, phototaxis_behaviour
from ens3.worker.episode import EpisodeResult
from ens3.worker.trace import Trace

WORLD = World.model_validate({"name": "w", "arena": {"width": 1000, "height": 1000},
                              "lights": [{"position": [500, 500]}],
                              "starts": [{"pose": [100, 500, 0]}]})


def episode(xs: list[float], theta: float = 0.0, bumped: bool = False) -> EpisodeResult:
    t = len(xs)
    pose = np.column_stack([xs, np.full(t, 500.0), np.full(t, theta)])
    z = np.zeros((t, 8))
    trace = Trace(pose, pose[:, :2], pose[:, :2], z, z, z, np.zeros((t, 2)), [8, 9],
                  np.zeros((t, 2)))
    return EpisodeResult(0.0, t, bumped, None, trace)


def test_approach_facing_the_lamp_then_stay() -> None:
    """Driving east towards a lamp 400 mm ahead and stopping 50 mm short: reached when 100 mm
    away (step 31 of 0.1 s), at the lamp from then on, final distance 50 mm."""
    xs = [100.0 + 10 * k for k in range(36)] + [450.0] * 64
    b = phototaxis_behaviour(episode(xs), WORLD, RobotConfig(), 100)
    assert b["reached_at_s"] == 3.1 and b["approach_and_stay"]
    assert b["final_distance_mm"] == 50.0 and abs(b["fraction_near"] - 0.70) < 1e-9


def test_backing_away_facing_away_or_bumping_is_not_approach_and_stay() -> None:
    """Leaving the 100 mm disc, arriving with the lamp behind, or a bump: no approach-and-stay."""
    away = [450.0] * 50 + [300.0] * 50
    assert not phototaxis_behaviour(episode(away), WORLD, RobotConfig(), 100)["approach_and_stay"]
    backwards = phototaxis_behaviour(episode([450.0] * 100, theta=np.pi), WORLD, RobotConfig())
    assert backwards["reached_at_s"] is None and backwards["fraction_near"] == 0.0
    bump = phototaxis_behaviour(episode([450.0] * 100, bumped=True), WORLD, RobotConfig())
    assert not bump["approach_and_stay"]


MOVING = World.model_validate({
    "name": "m", "arena": {"width": 1000, "height": 1000},
    "lights": [{"position": [500, 500], "path": {"waypoints": [[900, 500]], "speed": 10}}],
    "starts": [{"pose": [100, 500, 0]}]})


def test_follow_fraction_of_a_moving_lamp_worked_by_hand() -> None:
    """The lamp leaves x = 500 eastwards at 10 mm/s (1 mm a step; trace row n sees it at
    500 + (n + 1) mm). A robot parked at x = 450 facing east reaches it at row 0 (51 mm away),
    is within 100 mm while 51 + n ≤ 100 (rows 0..49: fraction_near 50/200), so it does not
    stay, and within 150 mm while 51 + n ≤ 150 (rows 0..99): follow_fraction = 100/200."""
    b = phototaxis_behaviour(episode([450.0] * 200), MOVING, RobotConfig(), 200)
    assert b["reached_at_s"] == 0.1 and b["follow_fraction"] == 0.5
    assert not b["approach_and_stay"] and abs(b["fraction_near"] - 50 / 200) < 1e-9
    chase = [451.0 + k for k in range(200)]  # keeps 50 mm behind it all along
    b = phototaxis_behaviour(episode(chase), MOVING, RobotConfig(), 200)
    assert b["follow_fraction"] == 1.0 and b["approach_and_stay"]
    static = phototaxis_behaviour(episode([450.0] * 200), WORLD, RobotConfig(), 200)
    assert static["follow_fraction"] == 1.0  # a lamp that stands still: 50 mm all along
    never = phototaxis_behaviour(episode([100.0] * 200), MOVING, RobotConfig(), 200)
    assert never["follow_fraction"] is None and never["reached_at_s"] is None


def test_each_episode_is_measured_against_the_lamp_its_seed_drew() -> None:
    """``episode_behaviours``: with a lamp drawn per episode, the same trace is measured against
    the lamp of its own seed — the robot parked 50 mm before the drawn lamp, facing it, stayed
    there; measured against the file's lamp (or another seed's) it did not."""
    world = World.model_validate({
        "name": "drawn", "arena": {"width": 1000, "height": 1000},
        "lights": [{"position": [500, 500], "region": {"x": [300, 700], "y": [500, 500]}}],
        "starts": [{"pose": [100, 500, 0]}]})
    seed = next(s for s in range(100) if abs(world.for_episode(s).lights[0].position[0] - 500) > 150)
    lamp_x = world.for_episode(seed).lights[0].position[0]
    parked = episode([lamp_x - 50.0] * 100)
    (mine,) = episode_behaviours([parked], [world], [seed], RobotConfig(), 100)
    assert mine["approach_and_stay"] and mine["final_distance_mm"] == 50.0
    assert not phototaxis_behaviour(parked, world, RobotConfig(), 100)["approach_and_stay"]
