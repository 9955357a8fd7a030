"""Lockstep batches: an episode's result does not depend on the batch it runs in.

The rule checked throughout: every episode of a batch of K is bit-identical — fitness, steps,
bump, and every number of its trace — to the same episode run alone.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ens3.common.messages import JobSpec
from ens3.common.network import Genome
from ens3.common.robot import RobotConfig
from ens3.common.task import TaskConfig
from ens3.common.world import World, load_world, parse_world
from ens3.worker.episode import EpisodeResult
from ens3.worker.evaluate import evaluate_episode, evaluate_episodes
from ens3.worker.job import run_job, run_jobs
from ens3.worker.sim import geometry
from ens3.worker.sim.physics import SENSE_FILTER, build_space

from .networks import braitenberg, constant_drive, lamp_seeker

ROBOT = RobotConfig()
PUSHY = parse_world({  # a movable box and cylinder next to the start region
    "name": "pushy", "arena": {"width": 600, "height": 600},
    "boxes": [{"center": [300, 420], "size": [80, 60], "angle": 20, "movable": True}],
    "cylinders": [{"center": [420, 250], "radius": 40, "movable": True},
                  {"center": [150, 150], "radius": 30}],
    "walls": [{"from": [100, 500], "to": [250, 500]}],
    "start_region": {"x": [200, 400], "y": [200, 350]},
})
OBSTACLE_WORLDS = [load_world("challenging"), load_world("simple"), PUSHY]
PASSING = parse_world({  # a lamp that passes in front of the start region and back
    "name": "passing", "arena": {"width": 600, "height": 600},
    "walls": [{"from": [100, 500], "to": [250, 500]}],
    "lights": [{"position": [50, 400], "path": {"waypoints": [[550, 400]], "speed": 60}},
               {"position": [500, 100]}],
    "start_region": {"x": [250, 350], "y": [250, 300], "theta": [80, 100]},
})
LIGHT_WORLDS = [load_world("light_obstacles"), load_world("light_open"), PASSING]


@st.composite
def genomes(draw: st.DrawFn, inputs: int) -> Genome:
    """A random network: 2 outputs, 0..3 hidden neurons, random synapses and biases."""
    hidden = draw(st.integers(0, 3))
    ids = list(range(inputs, inputs + 2 + hidden))
    weight = st.floats(-4, 4, allow_nan=False)
    neurons = [{"id": i, "bias": draw(weight)} for i in ids]
    pairs = draw(st.sets(st.tuples(st.sampled_from(list(range(inputs)) + ids),
                                   st.sampled_from(ids)), max_size=12))
    synapses = [{"source": s, "target": t, "weight": draw(weight)} for s, t in sorted(pairs)]
    return Genome.model_validate({"inputs": inputs, "outputs": 2, "neurons": neurons,
                                  "synapses": synapses})


def same(a: EpisodeResult, b: EpisodeResult) -> bool:
    """Bit-identical results, traces included (NaN = NaN)."""
    if (a.fitness, a.steps, a.bumped, a.start) != (b.fitness, b.steps, b.bumped, b.start):
        return False
    if a.trace is None or b.trace is None:
        return a.trace is b.trace
    fields = ("pose", "left_wheel", "right_wheel", "proximity", "light", "inputs", "activity",
              "outputs")
    return a.trace.neuron_ids == b.trace.neuron_ids and all(
        np.array_equal(getattr(a.trace, f), getattr(b.trace, f), equal_nan=True) for f in fields)


def episodes(kind: str) -> st.SearchStrategy[tuple[Genome, World, int, int]]:
    task_inputs, worlds = (8, OBSTACLE_WORLDS) if kind == "obstacle" else (16, LIGHT_WORLDS)
    return st.tuples(genomes(task_inputs), st.sampled_from(worlds), st.integers(0, 2**32),
                     st.integers(1, 120))


@pytest.mark.parametrize("kind", ["obstacle", "phototaxis"])
@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_each_episode_of_a_batch_is_the_episode_alone(kind: str, data: st.DataObject) -> None:
    """Batches of 1..6 episodes — different networks, worlds, seeds and lengths — give each
    episode exactly what it gives alone."""
    batch = data.draw(st.lists(episodes(kind), min_size=1, max_size=6))
    task = TaskConfig(kind=kind)  # type: ignore[arg-type]
    together = evaluate_episodes([g for g, *_ in batch], [w for _, w, *_ in batch], ROBOT, task,
                                 [s for *_, s, _ in batch], steps=[t for *_, t in batch],
                                 trace=True)
    for (g, w, s, t), got in zip(batch, together, strict=True):
        assert same(got, evaluate_episode(g, w, ROBOT, task, s, trace=True, steps=t))


def test_batch_composition_does_not_matter() -> None:
    """The same 12 episodes in one batch, in batches of 5, and reversed: the same results."""
    nets = [braitenberg(), constant_drive(1.0, 0.9), constant_drive(-0.2, 0.6)] * 4
    worlds = [load_world("challenging")] * 6 + [PUSHY] * 6
    seeds = list(range(100, 112))
    task = TaskConfig(steps=300)
    whole = evaluate_episodes(nets, worlds, ROBOT, task, seeds)
    parts = [r for i in range(0, 12, 5)
             for r in evaluate_episodes(nets[i:i + 5], worlds[i:i + 5], ROBOT, task, seeds[i:i + 5])]
    backwards = evaluate_episodes(nets[::-1], worlds[::-1], ROBOT, task, seeds[::-1])[::-1]
    assert all(same(a, b) and same(a, c) for a, b, c in zip(whole, parts, backwards, strict=True))
    assert any(r.bumped for r in whole) and any(not r.bumped for r in whole)  # both kinds ran


def test_a_phototaxis_batch_sees_the_lamps() -> None:
    """The lamp seeker in a batch scores as alone and actually sees light (readings < 500)."""
    world = load_world("light_open")
    task = TaskConfig(kind="phototaxis", steps=200)
    got = evaluate_episodes([lamp_seeker()] * 4, [world] * 4, ROBOT, task, [1, 2, 3, 4], trace=True)
    assert all(same(r, evaluate_episode(lamp_seeker(), world, ROBOT, task, s, trace=True))
               for r, s in zip(got, [1, 2, 3, 4], strict=True))
    assert min(float(np.nanmin(r.trace.light)) for r in got if r.trace is not None) < 400


def spec(genome: Genome, **changes: object) -> JobSpec:
    return JobSpec.model_validate({
        "genome": genome.model_dump(), "world": load_world("simple").model_dump(),
        "robot": ROBOT.model_dump(mode="json"), "task": TaskConfig().model_dump(),
        "seed": 3, "steps": 80, **changes})


def test_a_bad_spec_fails_alone() -> None:
    """In one batch of jobs, the job whose network does not fit the task fails; the others are
    what they are alone."""
    good = spec(braitenberg())
    jobs = [(1, good), (2, spec(constant_drive(0.5, 0.5, inputs=16))), (3, spec(braitenberg(), seed=4)),
            (4, spec(braitenberg(), start=(5.0, 5.0, 0.0)))]
    results = run_jobs(jobs)
    assert [r.job_id for r in results] == [1, 2, 3, 4]
    assert results[1].error is not None and "16 inputs" in results[1].error
    assert results[3].error is not None and "start" in results[3].error
    for r, (job_id, s) in zip(results, jobs, strict=True):
        if r.error is None:
            alone = run_job(job_id, s)
            assert (r.fitness, r.steps, r.bumped) == (alone.fitness, alone.steps, alone.bumped)


def _pymunk_ray(space: pymunk.Space, a: tuple[float, float], b: tuple[float, float]) -> float:
    hit = space.segment_query_first(a, b, 0.0, SENSE_FILTER)
    return math.inf if hit is None else hit.alpha


@pytest.mark.parametrize("name", ["challenging", "light_obstacles", "pushy"])
def test_compiled_rays_and_distances_match_pymunk(name: str) -> None:
    """Random rays and points: the compiled capsule queries give pymunk's first hits and
    nearest distances, to rounding (chipmunk's branches, round wall ends included)."""
    world = PUSHY if name == "pushy" else load_world(name)
    space, _ = build_space(world)
    seg = geometry.world_primitives(world)
    rng = np.random.default_rng(7)
    a = rng.uniform(-20, world.arena.width + 20, (3000, 2))
    b = a + rng.normal(0, 80, (3000, 2))
    ours = np.array([min(geometry.ray_capsule(p[0], p[1], q[0], q[1], seg, j) for j in range(len(seg)))
                     for p, q in zip(a, b, strict=True)])
    theirs = np.array([_pymunk_ray(space, tuple(p), tuple(q)) for p, q in zip(a, b, strict=True)])
    outside = np.array([space.point_query_nearest(tuple(p), 0.0, SENSE_FILTER) is None for p in a])
    assert np.array_equal(np.isinf(ours[outside]), np.isinf(theirs[outside]))
    finite = outside & np.isfinite(theirs)
    assert finite.sum() > 300 and np.allclose(ours[finite], theirs[finite], rtol=0, atol=1e-9)
    for p in a[outside][:300]:
        mine = min(geometry.capsule_distance(p[0], p[1], seg, j) for j in range(len(seg)))
        hit = space.point_query_nearest(tuple(p), 200.0, SENSE_FILTER)
        assert (hit is None and mine >= 200.0) or abs(hit.distance - mine) < 1e-9


def test_a_moving_lamp_is_seen_passing_in_any_batch() -> None:
    """A robot standing still at (300, 300) facing north while PASSING's lamp crosses
    y = 400 from x = 50 to 550 (at 60 mm/s, 8.3 s a way) and back: its front light sensors are
    dark at first, bright as the lamp passes in front (about 4 s in), dark again after, and
    bright again on the way back; in a batch with other light worlds it is bit-identical to
    the episode alone."""
    task = TaskConfig(kind="phototaxis", steps=200)
    still = constant_drive(0.0, 0.0, inputs=16)
    alone = evaluate_episode(still, PASSING, ROBOT, task, 5, start=(300, 300, 90), trace=True)
    assert alone.trace is not None
    front = alone.trace.light[:, 2:4].min(axis=1)  # raw: 500 dark, lower is brighter
    assert front[0] > 450 and front[40] < 250 and front[90] > 450 and front[125] < 250
    batch = evaluate_episodes([still, lamp_seeker(), still], [LIGHT_WORLDS[1], PASSING, PASSING],
                              ROBOT, task, [9, 3, 5], [None, None, (300, 300, 90)], trace=True)
    assert same(batch[2], alone)
    assert same(batch[1], evaluate_episode(lamp_seeker(), PASSING, ROBOT, task, 3, trace=True))
