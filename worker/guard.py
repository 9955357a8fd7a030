"""What a worker checks before it runs a job: that the job is within ``common.limits``.

A peer posing as a coordinator could hand out an episode of 10**9 steps or a network of
1.5 M neurons; the worker refuses it (an error result, at once) instead of staying busy for
days or allocating terabytes. The check parses the spec's parts with their bounded models.
"""

from __future__ import annotations

from collections.abc import Callable

from pydantic import ValidationError

from ens3.common.errors import describe
from ens3.common.messages import JobSpec, LeasedJob, Result
from ens3.common.network import Genome
from ens3.common.robot import RobotConfig
from ens3.common.task import TaskConfig
from ens3.common.world import World


def job_problem(spec: JobSpec) -> str | None:
    """Why this job must not run here, or None."""
    parts = (("genome", Genome, spec.genome), ("world", World, spec.world),
             ("robot", RobotConfig, spec.robot), ("task", TaskConfig, spec.task))
    for name, model, data in parts:
        try:
            model.model_validate(data)
        except ValidationError as exc:
            return f"job refused: {name}: {describe(exc)}"
    return None


def checked_evaluate(evaluate: Callable[[LeasedJob], Result], job: LeasedJob) -> Result:
    """``evaluate(job)`` if the job is within bounds, else an error result; either way the
    result carries the lease's token, so the coordinator can tell it from a forgery."""
    problem = job_problem(job.spec)
    result = Result(job_id=job.job_id, error=problem) if problem else evaluate(job)
    return result.model_copy(update={"token": job.token})
