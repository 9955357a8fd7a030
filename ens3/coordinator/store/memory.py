"""In-memory store: the fake beside the SQLite store, for unit tests of the loop and dispatchers.

It fills the same protocol (``ens3.coordinator.store.records.RunStore``) with the same records in and out,
and tests/coordinator/test_store_contract.py holds both to the same cases. No persistence, no
concurrency, nothing indexed: every query scans.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ens3.common.errors import Ens3Error
from ens3.coordinator.store.records import (
    JOB_STATES,
    RUN_STATUSES,
    ChampionRecord,
    DoneJobInfo,
    EvaluationInfo,
    EvaluationResult,
    FinishedGeneration,
    GenerationInfo,
    IndividualInfo,
    LeasedJobInfo,
    MemberInfo,
    NewIndividual,
    NewJob,
    NewMember,
    ParamChangeInfo,
    RunInfo,
    RunStore,
    Submission,
    SubmitOutcome,
    SuiteUse,
    WorkerInfo,
)


@dataclass
class _Job:
    id: int
    spec: NewJob
    state: str = "pending"
    owner: str | None = None
    deadline: float | None = None
    attempts: int = 0
    error: str | None = None


@dataclass
class _Run:
    info: RunInfo
    individuals: dict[int, NewIndividual] = field(default_factory=dict)
    generations: dict[int, GenerationInfo] = field(default_factory=dict)
    roster: dict[int, list[NewMember]] = field(default_factory=dict)
    fitness: dict[int, dict[int, float]] = field(default_factory=dict)
    changes: list[ParamChangeInfo] = field(default_factory=list)


class MemoryStore:
    """Holds runs, generations, individuals, jobs, evaluations and workers in dictionaries."""

    def __init__(self) -> None:
        self.path = Path(":memory:")
        self._runs: dict[int, _Run] = {}
        self._jobs: dict[int, _Job] = {}
        self._evals: dict[int, tuple[str, EvaluationResult]] = {}
        self._workers: dict[str, WorkerInfo] = {}
        self._champions: dict[int, ChampionRecord] = {}
        self._suite_uses: list[SuiteUse] = []

    # ---- runs -----------------------------------------------------------------------------------

    def create_run(self, name: str, experiment: dict[str, Any], seed: int, code_version: str,
                   params: dict[str, Any]) -> int:
        run_id = len(self._runs) + 1
        info = RunInfo(run_id, name, experiment, int(seed), "running", code_version, time.time(),
                       None, params)
        self._runs[run_id] = _Run(info)
        return run_id

    def _run(self, run_id: int) -> _Run:
        if run_id not in self._runs:
            raise Ens3Error(f"{self.path}: no run {run_id}")
        return self._runs[run_id]

    def run(self, run_id: int) -> RunInfo:
        return self._run(run_id).info

    def runs(self) -> list[RunInfo]:
        return [r.info for _, r in sorted(self._runs.items())]

    def set_run_status(self, run_id: int, status: str) -> None:
        if status not in RUN_STATUSES:
            raise ValueError(f"status {status!r} is not one of {RUN_STATUSES}")
        run = self._run(run_id)
        finished = time.time() if status == "finished" else run.info.finished_at
        run.info = replace(run.info, status=status, finished_at=finished)

    def set_params(self, run_id: int, params: dict[str, Any],
                   changes: Sequence[tuple[str, Any, Any]], generation: int) -> None:
        run = self._run(run_id)
        run.info = replace(run.info, params=params)
        for key, old, new in changes:
            run.changes.append(ParamChangeInfo(len(run.changes) + 1, key, old, new, generation,
                                               time.time()))

    def param_changes(self, run_id: int) -> list[ParamChangeInfo]:
        return list(self._run(run_id).changes)

    # ---- generations and individuals ------------------------------------------------------------

    def start_generation(
        self, run_id: int, index: int, stage: int, world: str,
        new_individuals: Sequence[NewIndividual], members: Sequence[NewMember],
        jobs: Sequence[NewJob], finish: FinishedGeneration | None = None,
    ) -> bool:
        run = self._run(run_id)
        if index in run.generations:
            return False
        if finish is not None:
            self._finish(run_id, finish)
        run.individuals.update({i.number: i for i in new_individuals})
        run.generations[index] = GenerationInfo(index, stage, world, None, time.time(), None)
        run.roster[index] = list(members)
        self.create_jobs(jobs)
        return True

    def finish_generation(self, run_id: int, index: int, stats: dict[str, Any],
                          fitness: dict[int, float], timings: dict[str, Any]) -> None:
        self._finish(run_id, FinishedGeneration(index, stats, fitness, timings))

    def _finish(self, run_id: int, f: FinishedGeneration) -> None:
        run = self._run(run_id)
        if f.index not in run.generations:
            raise ValueError(f"run {run_id} has no generation {f.index} to finish")
        if not set(f.fitness) <= {m.number for m in run.roster[f.index]}:
            raise ValueError(f"run {run_id} generation {f.index}: fitness given for a non-member")
        run.generations[f.index] = replace(run.generations[f.index], stats=f.stats,
                                           completed_at=time.time())
        run.fitness[f.index] = {int(n): float(v) for n, v in f.fitness.items()}

    def generation(self, run_id: int, index: int) -> GenerationInfo | None:
        return self._run(run_id).generations.get(index)

    def last_generation(self, run_id: int) -> GenerationInfo | None:
        gens = self._run(run_id).generations
        return gens[max(gens)] if gens else None

    def members(self, run_id: int, generation: int) -> list[MemberInfo]:
        run = self._run(run_id)
        fit = run.fitness.get(generation, {})
        out = []
        for m in run.roster.get(generation, []):
            i = run.individuals[m.number]
            out.append(MemberInfo(i.number, i.genome, i.parent_number, i.birth_generation,
                                  i.mutations, i.hidden, i.synapses, fit.get(i.number), m.role))
        return sorted(out, key=lambda m: m.number)

    def individual(self, run_id: int, number: int) -> IndividualInfo | None:
        return self._run(run_id).individuals.get(number)

    def next_number(self, run_id: int) -> int:
        return max(self._run(run_id).individuals, default=-1) + 1

    def evaluations(self, run_id: int, generation: int | None,
                    purpose: str = "selection") -> list[EvaluationInfo]:
        rows = []
        for job_id, (worker, r) in sorted(self._evals.items()):
            s = self._jobs[job_id].spec
            if s.run_id == run_id and s.generation == generation and s.purpose == purpose:
                rows.append(EvaluationInfo(s.number, s.episode, r.fitness, r.steps, r.bumped,
                                           worker, r.target))
        return sorted(rows, key=lambda e: (e.number, e.episode))  # stable: then by job id

    # ---- the job queue --------------------------------------------------------------------------

    def create_jobs(self, jobs: Sequence[NewJob]) -> list[int]:
        ids = []
        for spec in jobs:
            ids.append(len(self._jobs) + 1)
            self._jobs[ids[-1]] = _Job(ids[-1], spec)
        return ids

    def lease(self, worker_id: str, capabilities: set[str], max_jobs: int, lease_s: float = 60.0,
              now: float | None = None, run_id: int | None = None) -> list[LeasedJobInfo]:
        deadline = (time.time() if now is None else now) + lease_s
        out: list[LeasedJobInfo] = []
        for job in self._jobs.values():  # ids ascending: oldest first
            if len(out) >= max_jobs:
                break
            mine = run_id is None or job.spec.run_id == run_id
            if mine and job.state == "pending" and job.spec.target in capabilities:
                job.state, job.owner, job.deadline = "leased", worker_id, deadline
                job.attempts += 1
                out.append(LeasedJobInfo.of(job.id, job.spec.run_id, job.spec.payload,
                                            deadline, job.spec.target))
        return out

    def submit_many(self, items: Sequence[Submission],
                    now: float | None = None) -> list[SubmitOutcome]:
        return [self._submit(job_id, worker, result, time.time() if now is None else now)
                for job_id, worker, result in items]

    def _submit(self, job_id: int, worker_id: str, r: EvaluationResult,
                now: float) -> SubmitOutcome:
        job = self._jobs.get(job_id)
        if job is None:
            return SubmitOutcome.UNKNOWN
        if job.state == "done":
            same = self._evals[job_id][0] == worker_id
            return SubmitOutcome.DUPLICATE if same else SubmitOutcome.LATE
        if job.state == "quarantined":
            return SubmitOutcome.LATE
        job.state, job.owner, job.deadline = "done", worker_id, None
        self._evals[job_id] = (worker_id, r)
        seen = self._workers.get(worker_id)
        done = seen.jobs_done + 1 if seen else 1
        self._workers[worker_id] = WorkerInfo(worker_id, seen.kind if seen else r.target,
                                              seen.host if seen else "",
                                              seen.first_seen if seen else now, now, done)
        return SubmitOutcome.ACCEPTED

    def fail(self, job_id: int, worker_id: str, error: str, now: float,
             max_attempts: int) -> str:
        job = self._jobs.get(job_id)
        if job is None:
            return "unknown"
        if job.state != "leased" or job.owner != worker_id:
            return job.state
        self._requeue(job, error, max_attempts)
        return job.state

    def _requeue(self, job: _Job, error: str, max_attempts: int | None) -> None:
        out = max_attempts is not None and job.attempts >= max_attempts
        job.state = "quarantined" if out else "pending"
        job.owner, job.deadline, job.error = None, None, error

    def _requeue_where(self, test: Any, error: str, max_attempts: int | None) -> int:
        hit = [j for j in self._jobs.values() if j.state == "leased" and test(j)]
        for job in hit:
            self._requeue(job, error, max_attempts)
        return len(hit)

    def release_worker(self, worker_id: str, max_attempts: int | None = None) -> int:
        return self._requeue_where(lambda j: j.owner == worker_id,
                                   f"worker {worker_id} left while holding the lease",
                                   max_attempts)

    def release_run(self, run_id: int) -> int:
        hit = [j for j in self._jobs.values() if j.state == "leased" and j.spec.run_id == run_id]
        for job in hit:  # a restart's lease does not use up an attempt (as jobqueue.release_run)
            job.attempts = max(0, job.attempts - 1)
        return self._requeue_where(lambda j: j.spec.run_id == run_id,
                                   "the coordinator restarted", None)

    def reap_expired(self, now: float, max_attempts: int) -> int:
        return self._requeue_where(lambda j: j.deadline is not None and j.deadline < now,
                                   "lease expired", max_attempts)

    def done_jobs(self, run_id: int, generation: int) -> list[DoneJobInfo]:
        out = []
        for job_id, (worker, r) in sorted(self._evals.items()):
            j = self._jobs[job_id]
            if (j.state == "done" and j.spec.run_id == run_id and j.spec.purpose == "selection"
                    and j.spec.generation == generation):
                out.append(DoneJobInfo(job_id, j.spec.number, j.spec.episode, j.spec.payload,
                                       worker, r.fitness, r.steps, r.target))
        return out

    def discard(self, run_id: int, generation: int, worker_id: str, why: str) -> int:
        hit = [j for j in self._jobs.values() if j.state == "done" and j.owner == worker_id
               and j.spec.run_id == run_id and j.spec.generation == generation]
        for job in hit:
            del self._evals[job.id]
            job.state, job.owner, job.error = "pending", None, why
        return len(hit)

    def pending(self, run_id: int) -> int:
        return sum(j.state == "pending" and j.spec.run_id == run_id for j in self._jobs.values())

    def generation_done(self, run_id: int, generation: int) -> bool:
        return not any(
            j.state in ("pending", "leased") for j in self._jobs.values()
            if j.spec.run_id == run_id and j.spec.generation == generation
            and j.spec.purpose == "selection"
        )

    def job_counts(self, run_id: int, generation: int | None = None,
                   purpose: str | None = None) -> dict[str, int]:
        counts = dict.fromkeys(JOB_STATES, 0)
        for j in self._jobs.values():
            s = j.spec
            if s.run_id == run_id and generation in (None, s.generation) \
                    and purpose in (None, s.purpose):
                counts[j.state] += 1
        return counts

    # ---- champions and sealed suites ------------------------------------------------------------

    def set_champion(self, champion: ChampionRecord) -> None:
        if champion.run_id in self._champions:
            raise ValueError(f"run {champion.run_id} has chosen its champion already")
        self._champions[champion.run_id] = champion

    def champion(self, run_id: int) -> ChampionRecord | None:
        return self._champions.get(run_id)

    def record_suite_use(self, use: SuiteUse) -> None:
        self._suite_uses.append(use)

    def suite_uses(self, suite_hash: str | None = None) -> list[SuiteUse]:
        return [u for u in self._suite_uses if suite_hash in (None, u.suite_hash)]

    # ---- workers --------------------------------------------------------------------------------

    def touch_worker(self, worker_id: str, kind: str, host: str, now: float) -> None:
        seen = self._workers.get(worker_id)
        host = host or (seen.host if seen else "")  # "": not known (presence), keep it
        self._workers[worker_id] = WorkerInfo(worker_id, kind, host,
                                              seen.first_seen if seen else now, now,
                                              seen.jobs_done if seen else 0)

    def workers(self) -> list[WorkerInfo]:
        return [w for _, w in sorted(self._workers.items())]

    def batch(self) -> AbstractContextManager[None]:
        """Nothing to group here: every call is already atomic and instant."""
        return nullcontext()


if TYPE_CHECKING:  # mypy checks that both stores fill the one protocol
    from ens3.coordinator.store.sqlite import Store

    _memory: RunStore = MemoryStore()
    _sqlite: RunStore = Store.open(":memory:")
