"""The stateless worker's core: job specs in, results out, in lockstep batches. No I/O, no zenoh.

A batch is cut by what must be shared (the robot model and the task); each spec is checked on
its own first, so a bad spec fails alone. Should the simulator itself fail on a batch, its jobs
are run again one by one, so the failure lands on the job that caused it.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydantic import TypeAdapter, ValidationError

from ens3.common.errors import Ens3Error, describe
from ens3.common.messages import JobSpec, Result
from ens3.common.network import Genome
from ens3.common.robot import RobotConfig
from ens3.common.suite import Criterion
from ens3.common.task import TaskConfig
from ens3.common.world import World
from ens3.worker.criteria import judge
from ens3.worker.episode import EpisodeResult
from ens3.worker.evaluate import check_fits, evaluate_episodes, start_pose

_CRITERION: TypeAdapter[Criterion] = TypeAdapter(Criterion)


@dataclass
class _Job:
    job_id: int
    genome: Genome
    world: World
    robot: RobotConfig
    task: TaskConfig
    spec: JobSpec
    criterion: Criterion | None = None  # a champion job: fitness is 1.0 if it met this


# One simulation at a time per process. Pymunk's objects are not synchronised, and a process
# that simulates in several threads (a campaign's inline runs, each in its own thread) crashed
# once with a bus error inside pymunk. Under the GIL the threads gained little from overlapping.
_SIMULATING = threading.Lock()


def run_job(job_id: int, spec: JobSpec) -> Result:
    """Evaluate one episode in the simulator. A bad spec becomes a Result with ``error`` set."""
    return run_jobs([(job_id, spec)])[0]


def run_jobs(jobs: Sequence[tuple[int, JobSpec]]) -> list[Result]:
    """Evaluate every job, in lockstep batches; one result per job, in order."""
    results: dict[int, Result] = {}
    groups: dict[tuple[str, str, str], list[_Job]] = {}
    for job_id, spec in jobs:
        parsed = _parse(job_id, spec)
        if isinstance(parsed, Result):
            results[job_id] = parsed
        else:
            key = (parsed.robot.model_dump_json(), parsed.task.model_dump_json(),
                   json.dumps(spec.criterion, sort_keys=True))
            groups.setdefault(key, []).append(parsed)
    with _SIMULATING:
        for group in groups.values():
            results.update(_run_group(group))
    return [results[job_id] for job_id, _ in jobs]


def _parse(job_id: int, spec: JobSpec) -> _Job | Result:
    try:
        job = _Job(job_id, Genome.model_validate(spec.genome), World.model_validate(spec.world),
                   RobotConfig.model_validate(spec.robot), TaskConfig.model_validate(spec.task),
                   spec, None if spec.criterion is None else _CRITERION.validate_python(spec.criterion))
    except ValidationError as exc:
        return Result(job_id=job_id, error=f"bad job: {describe(exc)}")
    try:
        check_fits(job.genome, job.task)
        if spec.start is not None:
            start_pose(job.world, spec.start, np.random.default_rng(0))
    except Ens3Error as exc:
        return Result(job_id=job_id, error=f"cannot evaluate: {exc}")
    return job


def _run_group(group: list[_Job]) -> dict[int, Result]:
    started = time.perf_counter()
    try:
        episodes = evaluate_episodes(
            [j.genome for j in group], [j.world for j in group], group[0].robot, group[0].task,
            [j.spec.seed for j in group], [j.spec.start for j in group],
            [j.spec.steps for j in group], trace=group[0].criterion is not None)
    except (Ens3Error, ValueError) as exc:
        if len(group) == 1:
            return {group[0].job_id: Result(job_id=group[0].job_id, error=f"cannot evaluate: {exc}")}
        out: dict[int, Result] = {}
        for j in group:  # find the one that failed; the others still count
            out.update(_run_group([j]))
        return out
    elapsed = time.perf_counter() - started
    total = sum(e.steps for e in episodes) or 1
    return {j.job_id: Result(job_id=j.job_id, fitness=_fitness(j, e), steps=e.steps,
                             bumped=e.bumped, duration_s=elapsed * e.steps / total)
            for j, e in zip(group, episodes, strict=True)}


def _fitness(job: _Job, ep: EpisodeResult) -> float:
    """The episode's fitness, or for a champion job whether it met the criterion (1.0 / 0.0),
    judged against the lamps of its seed."""
    if job.criterion is None:
        return ep.fitness
    ok = judge(job.criterion, ep, job.world.for_episode(job.spec.seed), job.robot, job.spec.steps)
    return 1.0 if ok else 0.0
