"""In-memory population store: the fake beside the SQLite store (for unit tests and ``--inline``).

Same records in and out as ``coordinator/store.py``; no persistence, no concurrency.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any

from ens3.coordinator.records import (
    EvaluationResult,
    EvaluationRow,
    FinishedGeneration,
    GenerationInfo,
    LeasedJob,
    Member,
    NewIndividual,
    NewJob,
    NewMember,
    SubmitOutcome,
)


@dataclass
class _Job:
    id: int
    spec: NewJob
    state: str = "pending"
    owner: str | None = None


@dataclass
class _Run:
    params: dict[str, Any]
    status: str = "running"
    individuals: dict[int, NewIndividual] = field(default_factory=dict)
    generations: dict[int, GenerationInfo] = field(default_factory=dict)
    roster: dict[int, list[NewMember]] = field(default_factory=dict)
    fitness: dict[int, dict[int, float]] = field(default_factory=dict)


class MemoryStore:
    """Holds runs, generations, individuals, jobs and evaluations in dictionaries."""

    def __init__(self) -> None:
        self._runs: dict[int, _Run] = {}
        self._jobs: dict[int, _Job] = {}
        self._evals: dict[int, tuple[str, EvaluationResult]] = {}

    def create_run(self, params: dict[str, Any]) -> int:
        run_id = len(self._runs) + 1
        self._runs[run_id] = _Run(params=params)
        return run_id

    def params(self, run_id: int) -> dict[str, Any]:
        return self._runs[run_id].params

    def set_run_status(self, run_id: int, status: str) -> None:
        self._runs[run_id].status = status

    def status(self, run_id: int) -> str:
        return self._runs[run_id].status

    def start_generation(
        self, run_id: int, index: int, stage: int, world: str,
        new_individuals: list[NewIndividual], members: list[NewMember], jobs: list[NewJob],
        finish: FinishedGeneration | None = None,
    ) -> bool:
        run = self._runs[run_id]
        if index in run.generations:
            return False
        if finish is not None:
            self._finish(run, finish)
        run.individuals.update({i.number: i for i in new_individuals})
        run.generations[index] = GenerationInfo(index, stage, world, None, time.time(), None)
        run.roster[index] = list(members)
        self.create_jobs(jobs)
        return True

    def create_jobs(self, jobs: list[NewJob]) -> list[int]:
        ids = []
        for spec in jobs:
            ids.append(len(self._jobs) + 1)
            self._jobs[ids[-1]] = _Job(ids[-1], spec)
        return ids

    def finish_generation(
        self, run_id: int, index: int, stats: dict[str, Any], fitness: dict[int, float],
        timings: dict[str, Any],
    ) -> None:
        self._finish(self._runs[run_id], FinishedGeneration(index, stats, fitness, timings))

    def _finish(self, run: _Run, f: FinishedGeneration) -> None:
        run.generations[f.index] = replace(run.generations[f.index], stats=f.stats,
                                           completed_at=time.time())
        run.fitness[f.index] = dict(f.fitness)

    def last_generation(self, run_id: int) -> GenerationInfo | None:
        gens = self._runs[run_id].generations
        return gens[max(gens)] if gens else None

    def generation(self, run_id: int, index: int) -> GenerationInfo | None:
        return self._runs[run_id].generations.get(index)

    def members(self, run_id: int, generation: int) -> list[Member]:
        run = self._runs[run_id]
        fit = run.fitness.get(generation, {})
        out = []
        for m in run.roster[generation]:
            i = run.individuals[m.number]
            out.append(Member(i.number, i.genome, i.parent_number, i.birth_generation,
                              i.mutations, i.hidden, i.synapses, fit.get(i.number), m.role))
        return sorted(out, key=lambda m: m.number)

    def next_number(self, run_id: int) -> int:
        return max(self._runs[run_id].individuals, default=-1) + 1

    def lease(
        self, worker_id: str, capabilities: set[str], max_jobs: int, lease_s: float,
        now: float, run_id: int | None = None,
    ) -> list[LeasedJob]:
        out: list[LeasedJob] = []
        for job in self._jobs.values():
            if len(out) == max_jobs:
                break
            mine = run_id is None or job.spec.run_id == run_id
            if mine and job.state == "pending" and job.spec.target in capabilities:
                job.state, job.owner = "leased", worker_id
                out.append(LeasedJob(job.id, job.spec.run_id, job.spec.payload, now + lease_s,
                                     job.spec.target))
        return out

    def release_worker(self, worker_id: str) -> int:
        mine = [j for j in self._jobs.values() if j.state == "leased" and j.owner == worker_id]
        for job in mine:
            job.state, job.owner = "pending", None
        return len(mine)

    def submit_many(
        self, items: list[tuple[int, str, EvaluationResult]], now: float
    ) -> list[SubmitOutcome]:
        return [self.submit(job_id, worker, result) for job_id, worker, result in items]

    def submit(self, job_id: int, worker_id: str, result: EvaluationResult) -> SubmitOutcome:
        job = self._jobs.get(job_id)
        if job is None:
            return SubmitOutcome.UNKNOWN
        if job.state == "done":
            same = self._evals[job_id][0] == worker_id
            return SubmitOutcome.DUPLICATE if same else SubmitOutcome.LATE
        job.state = "done"
        self._evals[job_id] = (worker_id, result)
        return SubmitOutcome.ACCEPTED

    def pending(self, run_id: int) -> int:
        return sum(j.state == "pending" and j.spec.run_id == run_id for j in self._jobs.values())

    def generation_done(self, run_id: int, generation: int) -> bool:
        return not any(
            j.state in ("pending", "leased") for j in self._jobs.values()
            if j.spec.run_id == run_id and j.spec.generation == generation
            and j.spec.purpose == "selection"
        )

    def evaluations(
        self, run_id: int, generation: int, purpose: str = "selection"
    ) -> list[EvaluationRow]:
        rows = []
        for job_id, (worker, r) in self._evals.items():
            s = self._jobs[job_id].spec
            if s.run_id == run_id and s.generation == generation and s.purpose == purpose:
                rows.append(EvaluationRow(s.number, s.episode, r.fitness, r.steps, r.bumped,
                                          worker, r.target))
        return sorted(rows, key=lambda e: (e.number, e.episode))
