"""Inline dispatcher: evaluates a generation's jobs in this process, a lockstep batch per lease.

The seam the zenoh dispatcher also fills (``wait``, ``serve``, ``close``, ``workers``,
``counters``); with it the ``Coordinator`` runs ``ens3 run --inline`` through the very same
path as a zenoh run — status, lease hand-back on resume, interruption — without any transport.
It serves sim jobs only: robot transfer jobs stay queued for a later zenoh coordinator. The
evaluator is handed in (``ens3.coordinator.local``): dispatch never imports the worker.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable

from ens3.common.errors import Ens3Error
from ens3.common.messages import JobSpec
from ens3.coordinator.dispatch.protocol import Evaluator
from ens3.coordinator.store.records import EvaluationResult, RunStore

WORKER_ID = "inline"


class InlineDispatcher:
    def __init__(self, store: RunStore, run_id: int, evaluate: Evaluator,
                 on_job: Callable[[], None] | None = None):
        self.store, self.run_id, self.evaluate, self.on_job = store, run_id, evaluate, on_job
        self.workers: dict[str, str] = {WORKER_ID: "sim"}
        self.counters: Counter[str] = Counter()

    def wait(self, run_id: int, generation: int) -> None:
        """Evaluate every pending sim job of the run, the generation's among them (the loop
        asks once per generation; what else is pending is sim work of this run too)."""
        self._drain()

    def serve(self, seconds: float) -> None:
        """Nothing arrives inline: evaluate what is pending, then let the time pass."""
        self._drain()
        time.sleep(max(0.0, seconds))

    def close(self) -> None:
        """Nothing to undeclare."""

    def _drain(self) -> None:
        # Jobs this process leased before it was interrupted come back first.
        self.store.release_worker(WORKER_ID)
        while jobs := self.store.lease(WORKER_ID, {"sim"}, 64, 3600.0, time.time(),
                                       self.run_id):
            self.counters["leased"] += len(jobs)
            done = []
            results = self.evaluate([(job.id, JobSpec.model_validate(job.payload)) for job in jobs])
            for job, r in zip(jobs, results, strict=True):  # one lockstep batch per lease
                if r.error:
                    raise Ens3Error(f"job {job.id}: {r.error}")
                done.append((job.id, WORKER_ID,
                             EvaluationResult(r.fitness, r.steps, r.bumped, r.duration_s)))
                if self.on_job:
                    self.on_job()
            for outcome in self.store.submit_many(done, time.time()):
                self.counters[outcome.value] += 1
