"""The robot thinking, in-process: the episode of `ens3 replay --trace`, its fitness so far."""

from __future__ import annotations

import numpy as np
import pytest

from ens3.common.errors import Ens3Error
from ens3.common.network import Genome
from ens3.common.robot import RobotConfig
from ens3.common.seeding import cli_episode_seed
from ens3.common.task import TaskConfig
from ens3.common.world import load_world
from ens3.workbench.access import resolve_world
from ens3.workbench.episodes import (
    LESION_COST,
    EpisodeRequest,
    check_lesion,
    lesion_runs,
    think,
)
from ens3.worker.evaluate import evaluate_episode


def _random_genome(inputs: int, seed: int) -> dict[str, object]:
    """A dense random network over ``inputs`` inputs, two motors and one hidden neuron."""
    rng = np.random.default_rng(seed)
    ids = [inputs, inputs + 1, inputs + 2]
    synapses = [{"source": s, "target": t, "weight": float(rng.normal(0, 0.8))}
                for s in range(inputs + 3) for t in ids if rng.random() < 0.5]
    return {"format": "ens3.network/1", "inputs": inputs, "outputs": 2,
            "neurons": [{"id": i, "bias": float(rng.normal(0, 0.2))} for i in ids],
            "synapses": synapses}


@pytest.mark.parametrize(("inputs", "world", "kind"), [(8, "simple", "obstacle"),
                                                       (16, "light_open", "phototaxis")])
def test_the_fitness_so_far_ends_at_the_fitness_of_ens3_evaluate(inputs: int, world: str,
                                                                 kind: str) -> None:
    """For both tasks: the episode is evaluate_episode's with cli_episode_seed(seed, episode)
    and the default task of the network's inputs; the running sum of the step terms ends
    exactly at its fitness and never skips a step."""
    genome = _random_genome(inputs, 7)
    data = think(EpisodeRequest(genome=genome, world=world, seed=9, episode=2, steps=400),
                 load_world(world))
    expected = evaluate_episode(Genome.model_validate(genome), load_world(world), RobotConfig(),
                                TaskConfig(kind=kind, steps=400), cli_episode_seed(9, 2),
                                trace=True)
    assert data["task"] == kind
    assert (data["fitness"], data["steps"], data["bumped"]) \
        == (expected.fitness, expected.steps, expected.bumped)
    assert len(data["fitness_so_far"]) == data["steps"] == data["trace"]["steps"]
    assert data["fitness_so_far"][-1] == expected.fitness
    assert expected.fitness != 0.0


def test_worlds_are_built_ins_or_stored_never_paths() -> None:
    """A page may name a built-in world (or ``stage:K`` of its run, tests/workbench/
    test_access.py); a path is an unknown world."""
    assert resolve_world("simple", None, None).name == "simple"
    with pytest.raises(Ens3Error, match=r"unknown world 'experiments/x\.toml'"):
        resolve_world("experiments/x.toml", None, None)
    with pytest.raises(Ens3Error, match=r"needs the run"):
        resolve_world("stage:0", None, None)


def test_the_page_is_shown_the_lamp_its_episode_drew() -> None:
    """In a world that draws its lamp per episode (a stage world of a run may), the world the
    page draws is the one the episode ran in: its lamp where that episode's seed put it."""
    world = load_world("experiments/worlds/light_random_open.toml")
    data = think(EpisodeRequest(genome=_random_genome(16, 3), world="stage:0", seed=9, episode=1,
                                steps=20), world)
    drawn = world.for_episode(cli_episode_seed(9, 1))
    assert data["world"]["lights"][0]["position"] == list(drawn.lights[0].position)
    assert data["world"]["lights"][0]["position"] != list(world.lights[0].position)
    assert "region" not in data["world"]["lights"][0] or data["world"]["lights"][0]["region"] is None


def six_self_loops() -> dict[str, object]:
    """Issue 35's lesion network: two motors and four hidden neurons, each with a self-loop."""
    ids = list(range(8, 14))
    return {"format": "ens3.network/1", "inputs": 8, "outputs": 2,
            "neurons": [{"id": i, "bias": 0.0} for i in ids],
            "synapses": [{"source": i, "target": i, "weight": 0.5} for i in ids]}


def test_the_bound_counts_robot_steps_and_refuses_the_six_self_loop_lesion() -> None:
    """6 self-loops × 20 episodes × 20,000 steps is 19 variants × 20 = 380 episodes, 7.6·10⁶
    robot-steps but only 9.1·10⁷ synapse-steps: counted by synapse-steps alone it is within
    the budget (it was admitted, and took 36 s); counted with its robot-steps it is refused,
    in one line giving the estimate and the budget. A small study passes."""
    req = EpisodeRequest(genome=six_self_loops(), world="simple", episodes=20, steps=20_000)
    genome = Genome.model_validate(req.genome)
    runs = lesion_runs(genome, 20)
    assert runs == 380
    assert LESION_COST.seconds(0, runs * 20_000 * 12) <= LESION_COST.budget_s
    with pytest.raises(Ens3Error) as caught:
        check_lesion(req)
    line = str(caught.value)
    assert line.startswith("too much work for one request: 380 episode(s) × 20,000 steps × "
                           "(12 synapses and neurons + ") and "\n" not in line, line
    assert f"s of CPU > the {LESION_COST.budget_s:g} s a request may take" in line
    check_lesion(req.model_copy(update={"episodes": 2, "steps": 500}))

