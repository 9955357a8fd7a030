"""Inline dispatcher: evaluates a generation's jobs in this process, a lockstep batch per lease.

The seam the zenoh dispatcher also fills; this one lets ``ens3 run --inline`` validate the
algorithm without any transport.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol

from ens3.common.errors import Ens3Error
from ens3.common.messages import JobSpec
from ens3.coordinator.records import EvaluationResult, LeasedJob, SubmitOutcome
from ens3.worker.job import run_jobs

WORKER_ID = "inline"


class JobSource(Protocol):
    def lease(self, worker_id: str, capabilities: set[str], max_jobs: int, lease_s: float,
              now: float, run_id: int | None = None) -> list[LeasedJob]: ...
    def submit_many(self, items: list[tuple[int, str, EvaluationResult]],
                    now: float) -> list[SubmitOutcome]: ...
    def release_worker(self, worker_id: str) -> int: ...


class InlineDispatcher:
    def __init__(self, store: JobSource, on_job: Callable[[], None] | None = None):
        self.store, self.on_job = store, on_job

    def wait(self, run_id: int, generation: int) -> None:
        # Jobs this process leased before it was interrupted come back first.
        self.store.release_worker(WORKER_ID)
        while jobs := self.store.lease(WORKER_ID, {"sim"}, 64, 3600.0, time.time(), run_id):
            done = []
            results = run_jobs([(job.id, JobSpec.model_validate(job.payload)) for job in jobs])
            for job, r in zip(jobs, results, strict=True):  # one lockstep batch per lease
                if r.error:
                    raise Ens3Error(f"job {job.id}: {r.error}")
                done.append((job.id, WORKER_ID,
                             EvaluationResult(r.fitness, r.steps, r.bumped, r.duration_s)))
                if self.on_job:
                    self.on_job()
            self.store.submit_many(done, time.time())
