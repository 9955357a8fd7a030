"""The stateless worker's whole job: a genome, a world, a seed in; an episode result out.

Everything random in an episode — the start pose (when none is given), wheel noise, sensor
noise — comes from one generator seeded with the episode seed, in a fixed order: same seed,
same numbers, on any machine and any worker.
"""

from __future__ import annotations

import math

import numpy as np

from ens3.common.errors import Ens3Error
from ens3.common.network import Genome, Network
from ens3.common.robot import RobotConfig
from ens3.common.task import TaskConfig
from ens3.common.world import World
from ens3.worker.episode import EpisodeResult, run_episode
from ens3.worker.sim.khepera import SimBody


def check_fits(genome: Genome, task: TaskConfig) -> None:
    """A network must take the task's inputs (8, or 16 for phototaxis) and drive two wheels."""
    if genome.inputs != task.inputs:
        raise Ens3Error(
            f"network has {genome.inputs} inputs but the {task.kind} task gives {task.inputs} "
            f"(8 proximity{' + 8 light' if task.inputs == 16 else ''})"
        )
    if genome.outputs < 2:
        raise Ens3Error(f"network has {genome.outputs} output(s); two are needed (left, right wheel)")


def evaluate_episode(
    genome: Genome,
    world: World,
    robot: RobotConfig,
    task: TaskConfig,
    seed: int,
    start: tuple[float, float, float] | None = None,
    trace: bool = False,
    steps: int | None = None,
) -> EpisodeResult:
    """One simulated episode. ``start`` is ``(x mm, y mm, theta degrees)``; default: the world's."""
    check_fits(genome, task)
    rng = np.random.default_rng(seed)
    if start is None:
        pose = world.sample_start(rng)
    else:
        try:
            world.check_start(start[0], start[1])
        except ValueError as exc:
            raise Ens3Error(f"world {world.name}: {exc}") from None
        pose = (float(start[0]), float(start[1]), math.radians(start[2]))
    body = SimBody(world, robot, rng, start=pose)
    return run_episode(Network(genome), body, task, steps=steps, trace=trace)


def evaluate(
    genome: Genome, world: World, robot: RobotConfig, task: TaskConfig, seeds: list[int]
) -> list[EpisodeResult]:
    """One episode per seed."""
    return [evaluate_episode(genome, world, robot, task, seed) for seed in seeds]
