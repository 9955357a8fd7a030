"""The shipped phototaxis experiment and its champion (docs/phototaxis.md): evolution never
sees the held-out light worlds, and the champion it produced approaches a lamp and stays there
in the held-out open world, finds a lamp in the middle of the floor, and follows a moving one."""

from __future__ import annotations

import statistics

from ens3.common.network import load_genome
from ens3.common.robot import RobotConfig
from ens3.common.seeding import cli_episode_seed
from ens3.common.task import TaskConfig
from ens3.common.world import load_world
from ens3.coordinator.runs import prepare
from ens3.worker.behaviour import phototaxis_behaviour
from ens3.worker.evaluate import evaluate_episodes

EXPERIMENT = "experiments/phototaxis.toml"
CHAMPION = "experiments/phototaxis_champion.json"
HELD_OUT = ("experiments/worlds/light_heldout_open.toml",
            "experiments/worlds/light_heldout_obstacles.toml",
            "experiments/worlds/light_heldout_mid.toml",
            "experiments/worlds/light_heldout_behind.toml",
            "experiments/worlds/light_heldout_moving.toml")


FAR = ("experiments/worlds/light_second_screen_far.toml",
       "experiments/worlds/light_third_partial_far.toml")


def test_no_stage_of_the_shipped_experiment_is_a_re_test_world() -> None:
    """The worlds the champion is re-tested in below are unseen by evolution: no stage of
    experiments/phototaxis.toml has the name or the lamps of one of them."""
    stages = prepare(EXPERIMENT).worlds
    assert len(stages) == 77
    for path in HELD_OUT + FAR:
        held = load_world(path)
        lamps = sorted(tuple(lamp.position) for lamp in held.lights)
        for world in stages:
            assert world["name"] != held.name
            assert sorted(tuple(lamp["position"]) for lamp in world["lights"]) != lamps


def test_the_champion_approaches_a_lamp_and_stays_in_the_held_out_open_world() -> None:
    """The acceptance bar on a small sample: in 10 fresh episodes of the held-out open world
    (2000 steps, the paper's episode length; seed 11, never an evolution seed) the champion
    comes within 100 mm of a lamp facing it and stays, without a bump, in at least 7."""
    stayed = [b["approach_and_stay"] for b in _behaviours(HELD_OUT[0], 10, 2000)]
    assert sum(stayed) >= 7, stayed


def test_the_champion_finds_a_lamp_hidden_behind_a_wall_from_its_far_side() -> None:
    """10 episodes of 2000 steps each, seed 11,
    every start on the far side of a wall from the lamp: the lamp 200 mm behind an 800 mm
    screen in the middle of the room (the second held-out set's ``screen_far``), and 200 mm
    behind a wall that juts 800 mm out of an arena wall (the third set's ``partial_far``). In
    each the champion gets round the wall, approaches the lamp and stays in at least 7 (the
    champion shipped before it, which falls into one loop on the near side, fails both)."""
    for world in FAR:
        far = _behaviours(world, 10, 2000)
        assert sum(b["approach_and_stay"] for b in far) >= 7, (world, far)


def _behaviours(world_path: str, n: int, steps: int) -> list[dict]:
    genome, world = load_genome(CHAMPION), load_world(world_path)
    task = TaskConfig(kind="phototaxis", steps=steps)
    results = evaluate_episodes([genome] * n, [world] * n, RobotConfig(), task,
                                [cli_episode_seed(11, k) for k in range(n)], [None] * n,
                                trace=True)
    return [phototaxis_behaviour(r, world, RobotConfig(), steps) for r in results]


def test_the_champion_finds_a_lamp_mid_floor_and_follows_a_moving_one() -> None:
    """A small sample, at the paper's episode length (2000 steps, seed
    11): with the lamp 600 mm from every wall the champion approaches it facing it and stays,
    no bump, in at least 7 of 10 episodes (the earlier wall-follower: 3); with the lamp going round
    a square at 15 mm/s it stays within 150 mm of it for at least 60 % of the time after first
    reaching it in the median episode."""
    mid = _behaviours(HELD_OUT[2], 10, 2000)
    assert sum(b["approach_and_stay"] for b in mid) >= 7, mid
    moving = _behaviours(HELD_OUT[4], 10, 2000)
    follow = [b["follow_fraction"] or 0.0 for b in moving]
    assert statistics.median(follow) >= 0.6, follow
