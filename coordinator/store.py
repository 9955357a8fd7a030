"""The SQLite store: runs, generations, lineage and the job queue behind one small API (DESIGN §6).

One writer (the coordinator) and any number of readers (``ens3 runs``, ``ens3 best``, sqlite3).
Every public method is one short transaction — BEGIN IMMEDIATE for writes, a deferred BEGIN for
reads — and returns plain frozen dataclasses (``coordinator.records``, ``RunInfo`` and
``ParamChange`` below, ``IndividualInfo`` and ``WorkerInfo`` re-exported), never ORM objects. A generation is created in one transaction together with the closing of the one before
it, so a crash anywhere loses nothing and a restart resumes where the file says.
The schema is documented for sqlite3 users in docs/schema.md.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, cast

from sqlalchemy import CursorResult, Engine, Table, func, insert, select, update
from sqlalchemy.orm import Session, sessionmaker
from sqlalchemy.orm.exc import StaleDataError

from ens3.common.errors import Ens3Error
from ens3.coordinator import jobqueue, lineage
from ens3.coordinator.database import make_engine, open_readonly, upgrade_db, writer
from ens3.coordinator.jobqueue import WorkerInfo
from ens3.coordinator.lineage import IndividualInfo
from ens3.coordinator.models import RUN_STATUSES, Evaluation, Generation, Individual, Job, Run
from ens3.coordinator.models import Member as MemberRow
from ens3.coordinator.models import ParamChange as ParamChangeRow
from ens3.coordinator.models import Trace as TraceRow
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

__all__ = ["IndividualInfo", "ParamChange", "RunInfo", "Store", "WorkerInfo", "upgrade_db"]


@dataclass(frozen=True)
class RunInfo:
    """A row of ``runs``; ``experiment`` and ``params`` decoded."""

    id: int
    name: str
    experiment: dict[str, Any]
    seed: int
    status: str
    code_version: str
    created_at: float
    finished_at: float | None
    params: dict[str, Any]


@dataclass(frozen=True)
class ParamChange:
    """A row of ``param_changes``: ``key`` went from ``old`` to ``new`` as of ``generation``."""

    id: int
    key: str
    old: Any
    new: Any
    generation: int
    changed_at: float


_IND = lineage.INDIVIDUAL_COLUMNS
GENERATIONS = cast(Table, Generation.__table__)
_GEN = (Generation.generation.label("index"), Generation.stage, Generation.world,
        Generation.stats, Generation.created_at, Generation.completed_at)


_DEFERRED = {signal.SIGINT, signal.SIGTERM}


@contextmanager
def _signals_deferred() -> Iterator[None]:
    """Hold Ctrl-C and SIGTERM until the transaction is over: an interrupt then lands between
    transactions, never inside one (where it would leave this process holding the write lock)."""
    if threading.current_thread() is not threading.main_thread():
        yield  # signals are handled in the main thread only
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _DEFERRED)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


class Store:
    """The coordinator's SQLite file. Use ``Store.open``; close it (or use ``with``)."""

    def __init__(self, engine: Engine, path: Path, readonly: bool):
        self.engine, self.path, self.readonly = engine, path, readonly
        self._reader = sessionmaker(engine, expire_on_commit=False)
        self._writer = sessionmaker(writer(engine), expire_on_commit=False)

    @classmethod
    def open(cls, path: Path | str, readonly: bool = False) -> Store:
        """Open (creating and upgrading to head) the file; ``readonly``: existing, no writes."""
        path = Path(path)
        if readonly:
            return cls(open_readonly(path), path, True)
        upgrade_db(path)  # checks the file (never corrupts a foreign one) and migrates it
        return cls(make_engine(path), path, False)

    def close(self) -> None:
        """Close every pooled connection (the WAL is checkpointed by the last one)."""
        self.engine.dispose()

    def __enter__(self) -> Store:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    @contextmanager
    def _read(self) -> Iterator[Session]:
        with self._reader() as s, s.begin():
            yield s

    @contextmanager
    def _write(self) -> Iterator[Session]:
        self._check_writable()
        with _signals_deferred(), self._writer() as s, s.begin():
            yield s

    def _check_writable(self) -> None:
        if self.readonly:
            raise Ens3Error(f"{self.path}: opened read-only")

    # ---- runs -----------------------------------------------------------------------------------

    def create_run(
        self, name: str, experiment: dict[str, Any], seed: int, code_version: str,
        params: dict[str, Any],
    ) -> int:
        """A new run in status 'running'; its id."""
        row = {"name": name, "experiment": experiment, "seed": int(seed), "status": "running",
               "code_version": code_version, "created_at": time.time(), "params": params}
        with self._write() as s:
            return int(s.execute(insert(Run).values(row).returning(Run.id)).scalar_one())

    def run(self, run_id: int) -> RunInfo:
        """The run ``run_id``; Ens3Error if there is none."""
        with self._read() as s:
            row = s.execute(select(Run.__table__).where(Run.id == run_id)).mappings().first()
        if row is None:
            raise Ens3Error(f"{self.path}: no run {run_id}")
        return RunInfo(**row)

    def runs(self) -> list[RunInfo]:
        """All runs, oldest first."""
        with self._read() as s:
            rows = s.execute(select(Run.__table__).order_by(Run.id)).mappings()
            return [RunInfo(**r) for r in rows]

    def latest_run(self, status: str | None = None) -> RunInfo | None:
        """The newest run (with that status, if given)."""
        stmt = select(Run.__table__).order_by(Run.id.desc()).limit(1)
        if status is not None:
            stmt = stmt.where(Run.status == status)
        with self._read() as s:
            row = s.execute(stmt).mappings().first()
        return None if row is None else RunInfo(**row)

    def set_run_status(self, run_id: int, status: str) -> None:
        """Set the status; 'finished' also stamps ``finished_at``."""
        if status not in RUN_STATUSES:
            raise ValueError(f"status {status!r} is not one of {RUN_STATUSES}")
        values: dict[str, Any] = {"status": status}
        if status == "finished":
            values["finished_at"] = time.time()
        with self._write() as s:
            s.execute(update(Run).where(Run.id == run_id).values(values))

    def set_params(
        self, run_id: int, params: dict[str, Any], changes: Sequence[tuple[str, Any, Any]],
        generation: int,
    ) -> None:
        """Replace the live parameters and record each change, in one transaction."""
        now = time.time()
        rows = [{"run_id": run_id, "key": k, "old": old, "new": new, "generation": generation,
                 "changed_at": now} for k, old, new in changes]
        with self._write() as s:
            s.execute(update(Run).where(Run.id == run_id).values(params=params))
            if rows:
                s.execute(insert(ParamChangeRow), rows)

    def param_changes(self, run_id: int) -> list[ParamChange]:
        """Every recorded parameter change of the run, in order."""
        cols = [c for c in ParamChangeRow.__table__.c if c.name != "run_id"]
        stmt = select(*cols).where(ParamChangeRow.run_id == run_id).order_by(ParamChangeRow.id)
        with self._read() as s:
            return [ParamChange(**r) for r in s.execute(stmt).mappings()]

    # ---- generations ----------------------------------------------------------------------------

    def start_generation(
        self, run_id: int, index: int, stage: int, world: str,
        new_individuals: Sequence[NewIndividual], members: Sequence[NewMember],
        jobs: Sequence[NewJob], finish: FinishedGeneration | None = None,
    ) -> bool:
        """Create generation ``index`` (its new individuals, roster and jobs) and, if ``finish``
        is given, close generation ``finish.index`` — all in one transaction. False (and no
        change) if generation ``index`` already exists: a resumed coordinator may repeat it."""
        now = time.time()
        with self._write() as s:
            if s.scalar(select(Generation.id).where(
                    Generation.run_id == run_id, Generation.generation == index)) is not None:
                return False
            if finish is not None:
                _finish(s, run_id, finish, now)
            s.execute(insert(Generation).values(
                run_id=run_id, generation=index, stage=stage, world=world, created_at=now))
            if new_individuals:
                s.execute(insert(Individual), [_individual_row(run_id, i) for i in new_individuals])
            if members:
                s.execute(insert(MemberRow), [{"run_id": run_id, "generation": index,
                                               "number": int(m.number), "role": m.role}
                                              for m in members])
            jobqueue.insert_jobs(s, jobs, now)
        return True

    def finish_generation(
        self, run_id: int, index: int, stats: dict[str, Any], fitness: dict[int, float],
        timings: dict[str, Any],
    ) -> None:
        """Close the last generation of a run: stats, timings, members' fitness."""
        with self._write() as s:
            _finish(s, run_id, FinishedGeneration(index, stats, fitness, timings), time.time())

    def generation(self, run_id: int, index: int) -> GenerationInfo | None:
        """Generation ``index`` of the run, or None."""
        stmt = select(*_GEN).where(Generation.run_id == run_id, Generation.generation == index)
        with self._read() as s:
            row = s.execute(stmt).mappings().first()
        return None if row is None else GenerationInfo(**row)

    def last_generation(self, run_id: int) -> GenerationInfo | None:
        """The newest generation of the run (complete or not), or None."""
        stmt = (select(*_GEN).where(Generation.run_id == run_id)
                .order_by(Generation.generation.desc()).limit(1))
        with self._read() as s:
            row = s.execute(stmt).mappings().first()
        return None if row is None else GenerationInfo(**row)

    def members(self, run_id: int, generation: int) -> list[Member]:
        """The population of one generation, by number, with fitness (None until finished)."""
        stmt = (
            select(*_IND, MemberRow.fitness, MemberRow.role)
            .join(Individual, (Individual.run_id == MemberRow.run_id)
                  & (Individual.number == MemberRow.number))
            .where(MemberRow.run_id == run_id, MemberRow.generation == generation)
            .order_by(MemberRow.number)
        )
        with self._read() as s:
            return [Member(**r) for r in s.execute(stmt).mappings()]

    def individual(self, run_id: int, number: int) -> IndividualInfo | None:
        """Individual ``number`` of the run, or None."""
        with self._read() as s:
            return lineage.individuals(s, run_id, [number]).get(number)

    def next_number(self, run_id: int) -> int:
        """The next free individual number of the run (0 for a new run)."""
        stmt = select(func.max(Individual.number)).where(Individual.run_id == run_id)
        with self._read() as s:
            top = s.scalar(stmt)
        return 0 if top is None else int(top) + 1

    def ancestry(self, run_id: int, number: int) -> list[IndividualInfo]:
        """The individual, its parent, … back to its ancestor in the initial population."""
        with self._read() as s:
            return lineage.ancestry(s, run_id, number)

    def descendants(self, run_id: int, number: int) -> list[IndividualInfo]:
        """Every individual descended from ``number`` (children, grandchildren, …), by number."""
        with self._read() as s:
            return lineage.descendants(s, run_id, number)

    def best(self, run_id: int) -> tuple[int, Member] | None:
        """(generation, member) with the highest total fitness recorded in the run."""
        stmt = (select(MemberRow.generation).where(MemberRow.run_id == run_id,
                                                   MemberRow.fitness.is_not(None))
                .order_by(MemberRow.fitness.desc(), MemberRow.generation).limit(1)
                .add_columns(MemberRow.number))
        with self._read() as s:
            top = s.execute(stmt).first()
        if top is None:
            return None
        member = next(m for m in self.members(run_id, top[0]) if m.number == top[1])
        return int(top[0]), member

    # ---- jobs -----------------------------------------------------------------------------------

    def lease(
        self, worker_id: str, capabilities: set[str], max_jobs: int, lease_s: float = 60.0,
        now: float | None = None, run_id: int | None = None,
    ) -> list[LeasedJob]:
        """Lease up to ``max_jobs`` oldest pending jobs whose target is in ``capabilities``."""
        deadline = (time.time() if now is None else now) + lease_s
        if max_jobs < 1 or not capabilities:
            return []
        with self._write() as s:
            return jobqueue.lease(s, worker_id, capabilities, max_jobs, deadline, run_id)

    def submit(
        self, job_id: int, worker_id: str, result: EvaluationResult, now: float | None = None
    ) -> SubmitOutcome:
        """Record one result (see ``submit_many``)."""
        return self.submit_many([(job_id, worker_id, result)], now)[0]

    def submit_many(
        self, items: Sequence[tuple[int, str, EvaluationResult]], now: float | None = None
    ) -> list[SubmitOutcome]:
        """Record (job id, worker id, result) items in one transaction; an outcome per item.
        An accepted result's ``trace`` goes into ``traces`` in the same transaction."""
        if not items:
            return []
        with self._write() as s:
            outcomes = jobqueue.submit_many(s, items, time.time() if now is None else now)
            _insert_traces(s, items, outcomes)
            return outcomes

    def trace(self, job_id: int) -> dict[str, Any] | None:
        """The trace stored with job ``job_id``'s accepted result, or None."""
        with self._read() as s:
            return s.scalar(select(TraceRow.data).where(TraceRow.job_id == job_id))

    def traces(self, run_id: int, number: int) -> dict[int, dict[str, Any]]:
        """Every trace stored for individual ``number``: job id → trace, oldest job first."""
        stmt = (select(TraceRow.job_id, TraceRow.data)
                .where(TraceRow.run_id == run_id, TraceRow.number == number)
                .order_by(TraceRow.job_id))
        with self._read() as s:
            return {int(job_id): data for job_id, data in s.execute(stmt)}

    def fail(
        self, job_id: int, worker_id: str, error: str, now: float, max_attempts: int
    ) -> str:
        """The leasing worker gave up on a job: 'pending' again, or 'quarantined' (error kept)."""
        del now  # the state change carries no timestamp; kept for a uniform dispatcher API
        with self._write() as s:
            return jobqueue.fail(s, job_id, worker_id, error, max_attempts)

    def release_worker(self, worker_id: str, max_attempts: int | None = None) -> int:
        """Return a departed worker's leases to pending at once (attempts stay counted; with
        ``max_attempts``, jobs out of attempts are quarantined instead); how many."""
        with self._write() as s:
            return jobqueue.release_worker(s, worker_id, max_attempts)

    def release_run(self, run_id: int) -> int:
        """Every leased job of the run → pending (a coordinator restarting cannot tell which
        leases are still being worked on; first valid result wins, so a duplicate costs time
        only)."""
        with self._write() as s:
            return jobqueue.release_run(s, run_id)

    def reap_expired(self, now: float, max_attempts: int) -> int:
        """Expired leases → pending, or quarantined once ``attempts ≥ max_attempts``; how many."""
        with self._write() as s:
            return jobqueue.reap_expired(s, now, max_attempts)

    def job_counts(
        self, run_id: int, generation: int | None = None, purpose: str | None = None
    ) -> dict[str, int]:
        """Jobs by state (pending, leased, done, quarantined — all four keys present)."""
        with self._read() as s:
            return jobqueue.job_counts(s, run_id, generation, purpose)

    def pending(self, run_id: int) -> int:
        """Pending jobs of the run, any generation or purpose (one range of an index)."""
        stmt = select(func.count()).select_from(Job).where(Job.run_id == run_id,
                                                           Job.state == "pending")
        with self._read() as s:
            return int(s.execute(stmt).scalar_one())

    def generation_done(self, run_id: int, generation: int) -> bool:
        """True once no selection job of the generation is pending or leased."""
        with self._read() as s:
            return jobqueue.generation_done(s, run_id, generation)

    def evaluations(
        self, run_id: int, generation: int | None, purpose: str = "selection"
    ) -> list[EvaluationRow]:
        """Accepted evaluations of a generation (None: of jobs outside any, i.e. transfer tests)
        for jobs of ``purpose``, by individual and episode."""
        e = Evaluation
        gen = e.generation.is_(None) if generation is None else e.generation == generation
        stmt = (
            select(e.number, e.episode, e.fitness, e.steps, e.bumped, e.worker_id, e.target)
            .join(Job, Job.id == e.job_id)
            .where(e.run_id == run_id, gen, Job.purpose == purpose)
            .order_by(e.number, e.episode, e.id)
        )
        with self._read() as s:
            return [EvaluationRow(**r) for r in s.execute(stmt).mappings()]

    def create_jobs(self, jobs: Sequence[NewJob]) -> list[int]:
        """Jobs outside a generation (transfer tests); their ids."""
        with self._write() as s:
            return jobqueue.create_jobs(s, jobs, time.time())

    # ---- workers --------------------------------------------------------------------------------

    def touch_worker(self, worker_id: str, kind: str, host: str, now: float) -> None:
        """Record that a worker is alive (first_seen on its first call). ``last_seen`` is
        refreshed at most every ``jobqueue.TOUCH_EVERY_S``: the dispatcher touches a worker on
        every lease request, and a commit (an fsync) for each would halve the lease rate."""
        with self._read() as s:
            if jobqueue.recently_seen(s, worker_id, kind, host, now):
                return
        with self._write() as s:
            jobqueue.touch_worker(s, worker_id, kind, host, now)

    def workers(self) -> list[WorkerInfo]:
        """Every worker ever seen, by id."""
        with self._read() as s:
            return jobqueue.workers(s)


def _individual_row(run_id: int, i: NewIndividual) -> dict[str, Any]:
    parent = None if i.parent_number is None else int(i.parent_number)
    return {"run_id": run_id, "number": int(i.number), "genome": i.genome,
            "parent_number": parent, "birth_generation": int(i.birth_generation),
            "mutations": list(i.mutations), "hidden": int(i.hidden),
            "synapses": int(i.synapses)}


def _insert_traces(
    s: Session, items: Sequence[tuple[int, str, EvaluationResult]], outcomes: list[SubmitOutcome]
) -> None:
    """Store the traces of accepted results, filed under their job's run and individual."""
    traced = {job_id: r.trace for (job_id, _, r), o in zip(items, outcomes, strict=True)
              if o is SubmitOutcome.ACCEPTED and r.trace is not None}
    if not traced:
        return
    jobs = s.execute(select(Job.id, Job.run_id, Job.number).where(Job.id.in_(traced)))
    s.execute(insert(TraceRow), [
        {"job_id": j.id, "run_id": j.run_id, "number": j.number, "data": traced[j.id],
         "format": str(traced[j.id].get("format", ""))} for j in jobs])


def _finish(s: Session, run_id: int, f: FinishedGeneration, now: float) -> None:
    """Mark generation ``f.index`` complete and write its members' total fitness."""
    done = s.execute(
        update(GENERATIONS)
        .where(GENERATIONS.c.run_id == run_id, GENERATIONS.c.generation == f.index)
        .values(stats=f.stats, timings=f.timings, completed_at=now)
    )
    if cast(CursorResult[Any], done).rowcount != 1:
        raise ValueError(f"run {run_id} has no generation {f.index} to finish")
    rows = [{"run_id": run_id, "generation": f.index, "number": int(n), "fitness": float(v)}
            for n, v in f.fitness.items()]
    try:
        if rows:
            s.execute(update(MemberRow), rows)  # executemany by primary key
    except StaleDataError:
        msg = f"run {run_id} generation {f.index}: fitness given for a non-member"
        raise ValueError(msg) from None
