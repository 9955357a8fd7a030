"""The stateless worker's core: one job spec in, one result out. No I/O, no zenoh."""

from __future__ import annotations

import time

from pydantic import ValidationError

from ens3.common.errors import Ens3Error, describe
from ens3.common.messages import JobSpec, Result
from ens3.common.network import Genome
from ens3.common.robot import RobotConfig
from ens3.common.task import TaskConfig
from ens3.common.world import World
from ens3.worker.evaluate import evaluate_episode


def run_job(job_id: int, spec: JobSpec) -> Result:
    """Evaluate one episode in the simulator. A bad spec becomes a Result with ``error`` set."""
    started = time.perf_counter()
    try:
        genome = Genome.model_validate(spec.genome)
        world = World.model_validate(spec.world)
        robot = RobotConfig.model_validate(spec.robot)
        task = TaskConfig.model_validate(spec.task)
        episode = evaluate_episode(genome, world, robot, task, spec.seed, start=spec.start,
                                   steps=spec.steps)
    except ValidationError as exc:
        return Result(job_id=job_id, error=f"bad job: {describe(exc)}")
    except (Ens3Error, ValueError) as exc:
        return Result(job_id=job_id, error=f"cannot evaluate: {exc}")
    return Result(job_id=job_id, fitness=episode.fitness, steps=episode.steps,
                  bumped=episode.bumped, duration_s=time.perf_counter() - started)
