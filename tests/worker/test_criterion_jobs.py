"""Champion jobs (a ``criterion`` in the job spec): the worker judges the episode and returns
1.0 for a success, 0.0 for a failure, in the same lockstep batch as other jobs; a bad
criterion is the job's error, not the worker's."""

from __future__ import annotations

import tomllib
from typing import Any

from ens3.common.messages import JobSpec
from ens3.common.network import Genome, load_genome
from ens3.common.robot import RobotConfig
from ens3.common.task import TaskConfig
from ens3.common.world import World, parse_world
from ens3.worker.job import run_jobs
from tests.analysis.test_retest import CHAMPION, LATE


def _spec(genome: Genome, world: World, criterion: dict[str, Any] | None) -> JobSpec:
    return JobSpec.model_validate({
        "genome": genome.model_dump(exclude_none=True), "world": world.model_dump(mode="json"),
        "robot": RobotConfig().model_dump(mode="json"),
        "task": TaskConfig(kind="phototaxis", steps=400).model_dump(), "seed": 5, "steps": 400,
        "criterion": criterion})


def test_a_criterion_job_returns_success_or_failure() -> None:
    """The shipped champion reaches the far lamp at ~20 s: 1.0 with a 30 s deadline, 0.0 with
    10 s; the same job without a criterion returns its fitness; a criterion of unknown kind
    is that job's error and the others still run."""
    genome, world = load_genome(CHAMPION), parse_world(tomllib.loads(LATE))
    stay = {"kind": "reach_and_stay", "deadline_s": 30}
    results = run_jobs([(1, _spec(genome, world, stay)),
                        (2, _spec(genome, world, {**stay, "deadline_s": 10})),
                        (3, _spec(genome, world, None)),
                        (4, _spec(genome, world, {"kind": "dance"}))])
    assert [r.fitness for r in results[:2]] == [1.0, 0.0]
    assert results[2].fitness > 1.0 and results[2].error is None
    assert results[3].error is not None and results[3].error.startswith("bad job: ")
