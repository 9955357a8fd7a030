"""The shipped phototaxis experiment and its champion (docs/phototaxis.md): evolution never
sees the held-out light worlds, and the champion it produced approaches a lamp and stays there
in the held-out open world, finds a lamp in the middle of the floor, and follows a moving one."""

from __future__ import annotations

import statistics
from pathlib import Path

import pytest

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


SECOND = tuple(sorted(str(p) for p in Path("experiments/worlds").glob("light_second_*.toml")))
THIRD = tuple(sorted(str(p) for p in Path("experiments/worlds").glob("light_third_*.toml")))


PILOTS = tuple(sorted(str(p) for p in Path("experiments").glob("phototaxis_i19*/*.toml")))


@pytest.mark.parametrize("experiment", (EXPERIMENT, *PILOTS))
def test_no_stage_of_the_shipped_experiment_or_a_pilot_is_a_held_out_world(experiment: str) -> None:
    """The worlds the champion is re-tested in are unseen by evolution: no stage of
    experiments/phototaxis.toml, nor of any pilot of issue 19 (experiments/phototaxis_i19*/),
    has the name or the lamps of a held-out light world, of the first set, the second or the
    third (``--set second`` and ``--set third`` of the re-test script: eight worlds each)."""
    stages = prepare(experiment).worlds
    assert len(SECOND) == len(THIRD) == 8
    for path in HELD_OUT + SECOND + THIRD:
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
    """The sixth round's gain (docs/phototaxis.md), 10 episodes of 2000 steps each, seed 11,
    every start on the far side of a wall from the lamp: the lamp 200 mm behind an 800 mm
    screen in the middle of the room (the second held-out set's ``screen_far``), and 200 mm
    behind a wall that juts 800 mm out of an arena wall (the third set's ``partial_far``). In
    each the champion gets round the wall, approaches the lamp and stays in at least 7 (the
    champion shipped before it, which falls into one loop on the near side, fails both)."""
    for world in ("experiments/worlds/light_second_screen_far.toml",
                  "experiments/worlds/light_third_partial_far.toml"):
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
    """The bar of issue 19 on a small sample, at the paper's episode length (2000 steps, seed
    11): with the lamp 600 mm from every wall the champion approaches it facing it and stays,
    no bump, in at least 7 of 10 episodes (the earlier wall-follower: 3); with the lamp going round
    a square at 15 mm/s it stays within 150 mm of it for at least 60 % of the time after first
    reaching it in the median episode."""
    mid = _behaviours(HELD_OUT[2], 10, 2000)
    assert sum(b["approach_and_stay"] for b in mid) >= 7, mid
    moving = _behaviours(HELD_OUT[4], 10, 2000)
    follow = [b["follow_fraction"] or 0.0 for b in moving]
    assert statistics.median(follow) >= 0.6, follow
