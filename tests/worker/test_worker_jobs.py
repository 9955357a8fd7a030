"""A sim worker turns every job into a result: bad specs and crashes become the job's error."""

from __future__ import annotations

import threading
import time

import pytest

from ens3.common.messages import JobSpec, LeasedJob
from ens3.common.network import Genome
from ens3.common.robot import RobotConfig
from ens3.common.task import TaskConfig
from ens3.common.world import load_world
from ens3.worker import job as job_module
from ens3.worker.sim_worker import evaluate_in_sim


def leased(**changes: object) -> LeasedJob:
    spec = {"genome": Genome.empty(8, 2).model_dump(), "world": load_world("open_arena").model_dump(),
            "robot": RobotConfig().model_dump(mode="json"), "task": TaskConfig().model_dump(),
            "seed": 3, "steps": 20, **changes}
    return LeasedJob(job_id=7, deadline=0.0, spec=JobSpec.model_validate(spec))


def test_a_good_job_is_evaluated() -> None:
    """A valid spec gives a result with the episode's steps and no error."""
    r = evaluate_in_sim([leased()])[0]
    assert r.error is None and r.job_id == 7 and r.steps == 20


def test_a_bad_spec_is_the_jobs_error() -> None:
    """A genome that does not fit the task (8 inputs for phototaxis) is reported, not raised."""
    r = evaluate_in_sim([leased(task=TaskConfig(kind="phototaxis").model_dump())])[0]
    assert r.error is not None and "16" in r.error


def test_a_crash_is_the_jobs_error(monkeypatch: pytest.MonkeyPatch) -> None:
    """An unexpected exception in the simulator ends the job, not the worker."""
    def boom(jobs: object) -> None:
        raise RuntimeError("chipmunk exploded")

    monkeypatch.setattr(job_module, "run_jobs", boom)
    r = evaluate_in_sim([leased()])[0]
    assert r.error == "worker failed: RuntimeError: chipmunk exploded"


def test_one_simulation_at_a_time_per_process(monkeypatch: pytest.MonkeyPatch) -> None:
    """Threads of one process (a campaign's inline runs) that evaluate jobs at once take turns
    in the simulator: no two lockstep batches overlap."""
    inside, most = [0], [0]
    real = job_module._run_group

    def counted(group: list) -> dict:
        inside[0] += 1
        most[0] = max(most[0], inside[0])
        time.sleep(0.05)  # long enough that an unguarded second thread would enter meanwhile
        try:
            return real(group)
        finally:
            inside[0] -= 1

    monkeypatch.setattr(job_module, "_run_group", counted)
    job = leased()
    threads = [threading.Thread(target=job_module.run_jobs, args=([(job.job_id, job.spec)],))
               for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert most[0] == 1
