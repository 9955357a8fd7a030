"""The stateless worker's whole job: genomes, worlds, seeds in; episode results out.

Everything random in an episode — the start pose (when none is given), wheel noise, sensor
noise — comes from one generator seeded with the episode seed, in a fixed order: same seed,
same numbers, on any machine and any worker, alone or in a lockstep batch of any size.

:func:`evaluate_episode` (one episode, optionally with its trace) is the function replays and
pictures use; :func:`evaluate_episodes` runs many at once through the same loop.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np

from ens3.common.errors import Ens3Error
from ens3.common.network import Genome, Network
from ens3.common.robot import RobotConfig
from ens3.common.task import TaskConfig
from ens3.common.world import World
from ens3.worker.episode import EpisodeResult, run_episodes
from ens3.worker.sim.khepera import SimBodies

StartDegrees = tuple[float, float, float]  # x mm, y mm, theta degrees
MAX_BATCH = 256  # episodes stepped together at most (memory: about 60 kB each)


def check_fits(genome: Genome, task: TaskConfig) -> None:
    """A network must take the task's inputs (8, or 16 for phototaxis) and drive two wheels."""
    if genome.inputs != task.inputs:
        raise Ens3Error(
            f"network has {genome.inputs} inputs but the {task.kind} task gives {task.inputs} "
            f"(8 proximity{' + 8 light' if task.inputs == 16 else ''})"
        )
    if genome.outputs < 2:
        raise Ens3Error(f"network has {genome.outputs} output(s); two are needed (left, right wheel)")


def start_pose(world: World, start: StartDegrees | None,
               rng: np.random.Generator) -> tuple[float, float, float]:
    """The episode's start in radians: the given one (checked against the world) or one drawn
    from the world with the episode's generator (its first draw)."""
    if start is None:
        return world.sample_start(rng)
    try:
        world.check_start(start[0], start[1])
    except ValueError as exc:
        raise Ens3Error(f"world {world.name}: {exc}") from None
    return float(start[0]), float(start[1]), math.radians(start[2])


def evaluate_episode(
    genome: Genome,
    world: World,
    robot: RobotConfig,
    task: TaskConfig,
    seed: int,
    start: StartDegrees | None = None,
    trace: bool = False,
    steps: int | None = None,
) -> EpisodeResult:
    """One simulated episode. ``start`` is ``(x mm, y mm, theta degrees)``; default: the world's."""
    return evaluate_episodes([genome], [world], robot, task, [seed], [start], [steps], trace)[0]


def evaluate_episodes(
    genomes: Sequence[Genome],
    worlds: Sequence[World],
    robot: RobotConfig,
    task: TaskConfig,
    seeds: Sequence[int],
    starts: Sequence[StartDegrees | None] | None = None,
    steps: Sequence[int | None] | None = None,
    trace: bool = False,
) -> list[EpisodeResult]:
    """Episode k runs ``genomes[k]`` in ``worlds[k]`` with ``seeds[k]``; in lockstep batches of
    up to ``MAX_BATCH`` (the results do not depend on how the episodes are cut)."""
    k = len(genomes)
    if not (len(worlds) == len(seeds) == k):
        raise ValueError("one world and one seed per genome")
    for genome in genomes:
        check_fits(genome, task)
    out: list[EpisodeResult] = []
    for i in range(0, k, MAX_BATCH):
        cut = slice(i, i + MAX_BATCH)
        out += _batch(genomes[cut], worlds[cut], robot, task, seeds[cut],
                      (starts or [None] * k)[cut], (steps or [None] * k)[cut], trace)
    return out


def _batch(genomes: Sequence[Genome], worlds: Sequence[World], robot: RobotConfig,
           task: TaskConfig, seeds: Sequence[int], starts: Sequence[StartDegrees | None],
           steps: Sequence[int | None], trace: bool) -> list[EpisodeResult]:
    k = len(genomes)
    worlds = [w.for_episode(seed) for w, seed in zip(worlds, seeds, strict=True)]
    rngs = [np.random.default_rng(seed) for seed in seeds]
    poses = [start_pose(w, s, g)
             for w, s, g in zip(worlds, starts or [None] * k, rngs, strict=True)]
    bodies = SimBodies(worlds, robot, rngs, poses)
    try:
        return run_episodes([Network(g) for g in genomes], bodies, task, steps, trace)
    finally:  # an interrupt too
        bodies.close()


def evaluate(
    genome: Genome, world: World, robot: RobotConfig, task: TaskConfig, seeds: list[int]
) -> list[EpisodeResult]:
    """One episode per seed, all in one batch."""
    n = len(seeds)
    return evaluate_episodes([genome] * n, [world] * n, robot, task, seeds)


@functools.cache  # once per process
def warm_up() -> None:
    """Compile (first process on a machine) or load (later ones) every simulator kernel, with
    one short episode of each task — an obstacle episode among movable obstacles and a
    phototaxis one among lamps. A process that is about to start many episodes, or to start
    many processes that will, pays this once up front instead of inside its first batch."""
    from ens3.common.world import load_world  # here: only a warm-up needs the built-ins

    robot = RobotConfig()
    for kind, world, inputs in (("obstacle", "simple", 8), ("phototaxis", "light_obstacles", 16)):
        genome = Genome.model_validate({"inputs": inputs, "outputs": 2, "neurons": [
            {"id": inputs}, {"id": inputs + 1}]})
        evaluate_episodes([genome], [load_world(world)], robot,
                          TaskConfig.model_validate({"kind": kind, "steps": 2}), [0])
