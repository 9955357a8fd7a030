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


def checked_evaluate(evaluate: Callable[[list[LeasedJob]], list[Result]],
                     jobs: list[LeasedJob]) -> list[Result]:
    """``evaluate`` on the jobs within bounds (one batch), an error result for each of the
    others; every result carries its lease's token, so the coordinator can tell it from a
    forgery. ``evaluate`` may return fewer results than jobs (it stopped early)."""
    problems = {job.job_id: job_problem(job.spec) for job in jobs}
    results = {r.job_id: r for r in evaluate([j for j in jobs if problems[j.job_id] is None])}
    out = []
    for job in jobs:
        problem = problems[job.job_id]
        result = Result(job_id=job.job_id, error=problem) if problem else results.get(job.job_id)
        if result is not None:
            out.append(result.model_copy(update={"token": job.token}))
    return out
