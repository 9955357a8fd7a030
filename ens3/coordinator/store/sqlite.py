"""The SQLite store: runs, generations, lineage and the job queue behind one small API (docs/design.md §6).

One writer (the coordinator) and any number of readers (``ens3 runs``, ``ens3 best``, sqlite3,
a web view). Every public method is one short transaction — BEGIN IMMEDIATE for writes, a
deferred BEGIN for reads; inside ``batch`` one transaction holds many calls — and returns plain frozen records (``ens3.coordinator.store.records``,
``ens3.coordinator.store.queries``, ``ens3.coordinator.store.lineage``), never ORM objects; nothing outside this
module opens a session on its engine. A generation is created in one transaction together with
the closing of the one before it, so a crash anywhere loses nothing and a restart resumes where
the file says. The schema is documented for sqlite3 users in docs/schema.md.

``Store`` fills the one store protocol, ``ens3.coordinator.store.records.RunStore`` (the write side and the
reads the loop needs). Its **public read API** — safe on a file opened with
``Store.open(path, readonly=True)`` while a coordinator writes it — is:

* runs: ``runs()``, ``run(id)``, ``latest_run(status=None)``, ``run_summaries()``,
  ``param_changes(run_id)``;
* generations: ``generation(run_id, g)``, ``last_generation(run_id)``,
  ``last_completed(run_id)``, ``history(run_id)`` (completed generations with their stats);
* individuals: ``members(run_id, g)``, ``ranked(run_id, g, top)``, ``best(run_id)``,
  ``individual(run_id, n)``, ``ancestry``/``descendants(run_id, n)`` (full records),
  ``lineage(run_id, n, forward)`` (steps with fitness, for ``ens3 lineage``);
* evaluations and jobs: ``evaluations(run_id, g, purpose)``, ``job_counts``, ``pending``,
  ``trace(job_id)``, ``traces(run_id, n)``, ``transfer_counts(run_id)``;
* workers: ``workers()``;
* campaigns: ``registration(name)`` (a campaign's pre-registration); ``has_table(name)``;
* champions and sealed suites: ``champion(run_id)``, ``suite_uses(suite_hash=None)``.
"""

from __future__ import annotations

import signal
import sqlite3
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from types import TracebackType
from typing import Any, Concatenate, ParamSpec, TypeVar

from sqlalchemy import Engine, func, insert, select, update
from sqlalchemy.orm import Session, sessionmaker

from ens3.common.errors import Ens3Error
from ens3.coordinator.store import (
    champions,
    generations,
    jobqueue,
    lineage,
    queries,
    registrations,
    trust,
)
from ens3.coordinator.store.database import (
    StorageFault,
    fault_of,
    make_engine,
    open_readonly,
    upgrade_db,
    writer,
)
from ens3.coordinator.store.lineage import LineageStep
from ens3.coordinator.store.models import IndividualRow, ParamChangeRow, RunRow
from ens3.coordinator.store.pendingcount import PendingCounts
from ens3.coordinator.store.queries import GenerationPoint, Ranked, RunSummary, TransferCount
from ens3.coordinator.store.records import (
    RUN_STATUSES,
    TOUCH_EVERY_S,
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
    Registration,
    RunInfo,
    Submission,
    SubmitOutcome,
    SuiteUse,
    TrustInfo,
    WorkerInfo,
)

__all__ = ["Store", "upgrade_db"]

P = ParamSpec("P")
T = TypeVar("T")
_DEFERRED = {signal.SIGINT, signal.SIGTERM}


@contextmanager
def _signals_deferred() -> Iterator[None]:
    """Hold Ctrl-C and SIGTERM until the transaction is over: an interrupt then lands between
    transactions, never inside one (where it would leave this process holding the write lock).

    The handlers are swapped for a recorder, not the signals blocked: ``pthread_sigmask``
    blocks them for this thread only, and the kernel then hands a process signal to another
    thread (zenoh's), whose C handler still has Python raise KeyboardInterrupt here, in the
    middle of the transaction — seen as "database is locked" when the run then marked itself
    interrupted. Python runs signal handlers in the main thread only, so the recorder sees
    every one; after the transaction the old handlers are back and get what came."""
    if threading.current_thread() is not threading.main_thread():
        yield  # signals are handled in the main thread only
        return
    pending: list[int] = []
    # A handler not set from Python (getsignal → None) could not be put back: leave it.
    held = [sig for sig in _DEFERRED if signal.getsignal(sig) is not None]
    old = {sig: signal.signal(sig, lambda signum, _frame: pending.append(signum))
           for sig in held}
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        for signum in pending:
            signal.raise_signal(signum)


class Store:
    """The coordinator's SQLite file. Use ``Store.open``; close it (or use ``with``)."""

    def __init__(self, engine: Engine, path: Path, readonly: bool):
        self.engine, self.path, self.readonly = engine, path, readonly
        self._reader = sessionmaker(engine, expire_on_commit=False)
        self._writer = sessionmaker(writer(engine), expire_on_commit=False)
        # The open transaction of ``batch``, per thread: a campaign's runs share the store,
        # each served by its own thread.
        self._local = threading.local()
        # One write transaction of this process at a time, queued here rather than in SQLite:
        # its busy handler polls with sleeps of up to 100 ms and no order, and 40 runs'
        # threads contending for the write lock starved one past the busy timeout ("database is
        # locked" with no other process; bench/campaign_scale.py). The busy timeout is left to
        # other processes.
        self._write_lock = threading.RLock()
        self._touched: dict[str, tuple[str, str, float]] = {}  # worker → kind, host, when
        self._pending = PendingCounts()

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
        batch: Session | None = getattr(self._local, "batch", None)
        if batch is not None:
            yield batch  # inside a batch, reads see the batch's own writes
            return
        with self._reader() as s, s.begin():
            yield s

    def read(self, query: Callable[Concatenate[Session, P], T], *args: P.args,
             **kwargs: P.kwargs) -> T:
        """``query(session, *args)`` in one read transaction: any function of the read model
        (``ens3.coordinator.store.queries``) through the store's own session."""
        with self._read() as s:
            return query(s, *args, **kwargs)

    @contextmanager
    def _write(self) -> Iterator[Session]:
        if self.readonly:
            raise Ens3Error(f"{self.path}: opened read-only")
        batch: Session | None = getattr(self._local, "batch", None)
        if batch is not None:
            with self._savepoint(batch):
                yield batch
            return
        try:
            with _signals_deferred(), self._write_lock, self._writer() as s, s.begin():
                yield s
        except BaseException as exc:
            self._pending.forget()  # counted inside a transaction now rolled back
            if isinstance(exc, sqlite3.Error):  # from the plain-SQL hot paths (jobqueue)
                raise fault_of(exc, self.path) or exc from None
            raise
        finally:
            if getattr(self._local, "forget_at_end", False):
                self._local.forget_at_end = False
                self._pending.forget()

    def _jobs_put_back(self) -> None:
        """Pending counts are unknown now and once this transaction ends: jobs of any run may
        be pending again, and another thread's COUNT may have run before our commit."""
        self._pending.forget()
        self._local.forget_at_end = True

    def _put_back(self, jobs: int) -> int:
        """``_jobs_put_back`` if ``jobs`` jobs were (reaping finds none nearly every second,
        and forgetting then cost a COUNT at the next lease); ``jobs``."""
        if jobs:
            self._jobs_put_back()
        return jobs

    @contextmanager
    def _savepoint(self, batch: Session) -> Iterator[None]:
        """One call's writes inside a batch stand or fall together, as outside one. Plain SQL
        on the batch's connection, not SQLAlchemy's nested transaction: after a storage fault
        (a full disk, an I/O error) SQLite has rolled the whole transaction back, the
        savepoint is gone, and the batch must fail whole with the fault, not with "no such
        savepoint"."""
        db = jobqueue.driver(batch)
        db.execute("SAVEPOINT ens3_call")
        try:
            yield
        except BaseException as exc:
            fault = exc if isinstance(exc, StorageFault) else (
                fault_of(exc, self.path) if isinstance(exc, sqlite3.Error) else None)
            self._pending.forget()
            if fault is not None:
                raise fault from None
            db.execute("ROLLBACK TO ens3_call")
            db.execute("RELEASE ens3_call")
            raise
        db.execute("RELEASE ens3_call")

    @contextmanager
    def batch(self) -> Iterator[None]:
        """Every call inside is part of one write transaction, committed (one fsync) when the
        block ends, rolled back whole if it raises: the dispatcher answers a burst of requests
        in one batch and replies after it, so an acknowledged result is on disk. Each call
        inside still stands or falls alone (a savepoint). Nested batches join the outer."""
        if getattr(self._local, "batch", None) is not None:
            yield
            return
        with self._write() as s:
            self._local.batch = s
            try:
                yield
            finally:
                self._local.batch = None

    # ---- runs -----------------------------------------------------------------------------------

    def create_run(
        self, name: str, experiment: dict[str, Any], seed: int, code_version: str,
        params: dict[str, Any],
    ) -> int:
        """A new run in status 'running'; its id."""
        row = {"name": name, "experiment": experiment, "seed": int(seed), "status": "running",
               "code_version": code_version, "created_at": time.time(), "params": params}
        with self._write() as s:
            return int(s.execute(insert(RunRow).values(row).returning(RunRow.id)).scalar_one())

    def run(self, run_id: int) -> RunInfo:
        """The run ``run_id``; Ens3Error if there is none."""
        with self._read() as s:
            row = s.execute(select(RunRow.__table__).where(RunRow.id == run_id)).mappings().first()
        if row is None:
            raise Ens3Error(f"{self.path}: no run {run_id}")
        return RunInfo(**row)

    def runs(self) -> list[RunInfo]:
        """All runs, oldest first."""
        with self._read() as s:
            return [RunInfo(**r) for r in s.execute(
                select(RunRow.__table__).order_by(RunRow.id)).mappings()]

    def latest_run(self, status: str | None = None) -> RunInfo | None:
        """The newest run (with that status, if given)."""
        stmt = select(RunRow.__table__).order_by(RunRow.id.desc()).limit(1)
        if status is not None:
            stmt = stmt.where(RunRow.status == status)
        with self._read() as s:
            row = s.execute(stmt).mappings().first()
        return None if row is None else RunInfo(**row)

    def run_summaries(self) -> list[RunSummary]:
        """Every run, oldest first, with its generations created/completed and best fitness."""
        with self._read() as s:
            return queries.run_summaries(s)

    def register_campaign(self, name: str, file_sha256: str, file_text: str,
                          seeds: list[int], arms: list[str]) -> Registration:
        """Pre-register campaign ``name`` (before its first run; once)."""
        with self._write() as s:
            return registrations.register(s, name, file_sha256, file_text, seeds, arms)

    def has_table(self, name: str) -> bool:
        """Whether the file has table ``name`` (one opened read-only is never upgraded: a file
        of an older ens3 lacks the newer tables)."""
        with self._read() as s:
            return registrations.has_table(s, name)

    def registration(self, name: str) -> Registration | None:
        """Campaign ``name``'s pre-registration, None if it has none."""
        with self._read() as s:
            return registrations.registration(s, name)

    def set_run_status(self, run_id: int, status: str) -> None:
        """Set the status; 'finished' also stamps ``finished_at``."""
        if status not in RUN_STATUSES:
            raise ValueError(f"status {status!r} is not one of {RUN_STATUSES}")
        values: dict[str, Any] = {"status": status}
        if status == "finished":
            values["finished_at"] = time.time()
        with self._write() as s:
            s.execute(update(RunRow).where(RunRow.id == run_id).values(values))

    def set_params(
        self, run_id: int, params: dict[str, Any], changes: Sequence[tuple[str, Any, Any]],
        generation: int,
    ) -> None:
        """Replace the live parameters and record each change, in one transaction."""
        now = time.time()
        rows = [{"run_id": run_id, "key": k, "old": old, "new": new, "generation": generation,
                 "changed_at": now} for k, old, new in changes]
        with self._write() as s:
            s.execute(update(RunRow).where(RunRow.id == run_id).values(params=params))
            if rows:
                s.execute(insert(ParamChangeRow), rows)

    def param_changes(self, run_id: int) -> list[ParamChangeInfo]:
        """Every recorded parameter change of the run, in order."""
        cols = [c for c in ParamChangeRow.__table__.c if c.name != "run_id"]
        stmt = (select(*cols).where(ParamChangeRow.run_id == run_id)
                .order_by(ParamChangeRow.id))
        with self._read() as s:
            return [ParamChangeInfo(**r) for r in s.execute(stmt).mappings()]

    # ---- generations ----------------------------------------------------------------------------

    def start_generation(
        self, run_id: int, index: int, stage: int, world: str,
        new_individuals: Sequence[NewIndividual], members: Sequence[NewMember],
        jobs: Sequence[NewJob], finish: FinishedGeneration | None = None,
    ) -> bool:
        """Create generation ``index`` (its new individuals, roster and jobs) and, if ``finish``
        is given, close generation ``finish.index`` — all in one transaction. False (and no
        change) if generation ``index`` already exists: a resumed coordinator may repeat it."""
        with self._write() as s:
            started = generations.start(s, run_id, index, stage, world, new_individuals,
                                        members, jobs, finish, time.time())
            self._pending.forget(run_id)
            return started

    def finish_generation(
        self, run_id: int, index: int, stats: dict[str, Any], fitness: dict[int, float],
        timings: dict[str, Any],
    ) -> None:
        """Close the last generation of a run: stats, timings, members' fitness."""
        with self._write() as s:
            generations.close(s, run_id, FinishedGeneration(index, stats, fitness, timings),
                              time.time())

    def generation(self, run_id: int, index: int) -> GenerationInfo | None:
        """Generation ``index`` of the run, or None."""
        with self._read() as s:
            return generations.generation(s, run_id, index)

    def last_generation(self, run_id: int) -> GenerationInfo | None:
        """The newest generation of the run (complete or not), or None."""
        with self._read() as s:
            return generations.generation(s, run_id, None)

    def last_completed(self, run_id: int) -> int | None:
        """The newest generation of the run whose fitness is all in, or None."""
        with self._read() as s:
            return queries.last_completed(s, run_id)

    def history(self, run_id: int) -> list[GenerationPoint]:
        """Every completed generation of the run, in order, with its statistics."""
        with self._read() as s:
            return queries.history(s, run_id)

    # ---- individuals ----------------------------------------------------------------------------

    def members(self, run_id: int, generation: int) -> list[MemberInfo]:
        """The population of one generation, by number, with fitness (None until finished)."""
        with self._read() as s:
            return generations.members(s, run_id, generation)

    def ranked(self, run_id: int, generation: int, top: int = 1) -> list[Ranked]:
        """The ``top`` fittest members of a generation, best first (ties: lower number first)."""
        with self._read() as s:
            return queries.ranked(s, run_id, generation, top)

    def best(self, run_id: int) -> tuple[int, MemberInfo] | None:
        """(generation, member) with the highest total fitness recorded in the run."""
        with self._read() as s:
            top = queries.best_member(s, run_id)
            return None if top is None else (top[0], next(
                m for m in generations.members(s, run_id, top[0]) if m.number == top[1]))

    def individual(self, run_id: int, number: int) -> IndividualInfo | None:
        """Individual ``number`` of the run, or None."""
        with self._read() as s:
            return lineage.individuals(s, run_id, [number]).get(number)

    def next_number(self, run_id: int) -> int:
        """The next free individual number of the run (0 for a new run)."""
        stmt = select(func.max(IndividualRow.number)).where(IndividualRow.run_id == run_id)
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

    def lineage(self, run_id: int, number: int, forward: bool = False) -> list[LineageStep]:
        """Ancestry of ``number`` (itself first) or, ``forward``, it and all its descendants by
        number, each step with its fitness record; Ens3Error if there is no such individual."""
        with self._read() as s:
            steps = lineage.lineage(s, run_id, number, forward)
        if not steps:
            raise Ens3Error(f"{self.path}: run {run_id} has no individual {number}")
        return steps

    # ---- jobs -----------------------------------------------------------------------------------

    def lease(
        self, worker_id: str, capabilities: set[str], max_jobs: int, lease_s: float = 60.0,
        now: float | None = None, run_id: int | None = None, exclude: Sequence[int] = (),
    ) -> list[LeasedJobInfo]:
        """Lease up to ``max_jobs`` oldest pending jobs whose target is in ``capabilities``,
        none of ``exclude``."""
        deadline = (time.time() if now is None else now) + lease_s
        if max_jobs < 1 or not capabilities:
            return []
        with self._write() as s:
            jobs = jobqueue.lease(s, worker_id, capabilities, max_jobs, deadline, run_id,
                                  exclude)
            for job in jobs:
                self._pending.take(job.run_id, 1)
            return jobs

    def submit(
        self, job_id: int, worker_id: str, result: EvaluationResult, now: float | None = None
    ) -> SubmitOutcome:
        """Record one result (see ``submit_many``)."""
        return self.submit_many([(job_id, worker_id, result)], now)[0]

    def submit_many(
        self, items: Sequence[Submission], now: float | None = None
    ) -> list[SubmitOutcome]:
        """Record (job id, worker id, result) items in one transaction; an outcome per item.
        An accepted result's ``trace`` goes into ``traces`` in the same transaction."""
        if not items:
            return []
        with self._write() as s:
            outcomes, were_pending = jobqueue.submit_many(s, items,
                                                          time.time() if now is None else now)
            for run_id, n in were_pending.items():
                self._pending.take(run_id, n)
            return outcomes

    def trace(self, job_id: int) -> dict[str, Any] | None:
        """The trace stored with job ``job_id``'s accepted result, or None."""
        with self._read() as s:
            return jobqueue.traces(s, job_id=job_id).get(job_id)

    def traces(self, run_id: int, number: int) -> dict[int, dict[str, Any]]:
        """Every trace stored for individual ``number``: job id → trace, oldest job first."""
        with self._read() as s:
            return jobqueue.traces(s, run_id=run_id, number=number)

    def fail(
        self, job_id: int, worker_id: str, error: str, now: float, max_attempts: int
    ) -> str:
        """The leasing worker gave up on a job: 'pending' again, or 'quarantined' (error kept)."""
        del now  # the state change carries no timestamp; kept for a uniform dispatcher API
        with self._write() as s:
            state = jobqueue.fail(s, job_id, worker_id, error, max_attempts)
            if state == "pending":
                self._jobs_put_back()
            return state

    def release_worker(self, worker_id: str, max_attempts: int | None = None) -> int:
        """Return a departed worker's leases to pending at once (attempts stay counted; with
        ``max_attempts``, jobs out of attempts are quarantined instead); how many."""
        with self._write() as s:
            return self._put_back(jobqueue.release_worker(s, worker_id, max_attempts))

    def release_jobs(self, worker_id: str, job_ids: Sequence[int]) -> int:
        """The worker's leases of these jobs go back to pending (it gave them back)."""
        with self._write() as s:
            return self._put_back(jobqueue.release_jobs(s, worker_id, job_ids))

    def trust(self) -> dict[str, TrustInfo]:
        """What verification learnt of each identity (``ens3.coordinator.store.trust``)."""
        with self._read() as s:
            return trust.trust(s)

    def record_trust(self, identity: str, held: int | None = None,
                     quarantined: str | None = None) -> None:
        with self._write() as s:
            trust.record(s, identity, time.time(), held, quarantined)

    def clear_trust(self, identity: str) -> bool:
        with self._write() as s:
            return trust.clear(s, identity)

    def release_run(self, run_id: int) -> int:
        """Every leased job of the run → pending (a coordinator restarting cannot tell which
        leases are still being worked on; first valid result wins, so a duplicate costs time
        only)."""
        with self._write() as s:
            return self._put_back(jobqueue.release_run(s, run_id))

    def reap_expired(self, now: float, max_attempts: int) -> int:
        """Expired leases → pending, or quarantined once ``attempts ≥ max_attempts``; how many.
        Nearly every reap finds none: that is asked by a read, and only a find takes the write
        lock (every run of a campaign reaps once a second)."""
        if getattr(self._local, "batch", None) is None:
            with self._read() as s:
                if not jobqueue.any_expired(s, now):
                    return 0
        with self._write() as s:
            return self._put_back(jobqueue.reap_expired(s, now, max_attempts))

    def job_counts(
        self, run_id: int, generation: int | None = None, purpose: str | None = None
    ) -> dict[str, int]:
        """Jobs by state (pending, leased, done, quarantined — all four keys present)."""
        with self._read() as s:
            return jobqueue.job_counts(s, run_id, generation, purpose)

    def done_jobs(self, run_id: int, generation: int) -> list[DoneJobInfo]:
        """The generation's done selection jobs and their accepted results (verification)."""
        with self._read() as s:
            return jobqueue.done_jobs(s, run_id, generation)

    def discard(self, run_id: int, generation: int, worker_id: str, why: str) -> int:
        """A liar's accepted results of the generation are dropped, their jobs pending again."""
        with self._write() as s:
            return self._put_back(jobqueue.discard(s, run_id, generation, worker_id, why))

    def pending(self, run_id: int) -> int:
        """Pending jobs of the run, any generation or purpose: kept by this store's own writes
        (``pendingcount``), counted (one range of an index) when unknown or read-only."""
        if self.readonly:  # another process writes the file
            return self.read(jobqueue.pending, run_id)
        return self._pending.get(run_id, lambda: self.read(jobqueue.pending, run_id))

    def generation_done(self, run_id: int, generation: int) -> bool:
        """True once no selection job of the generation is pending or leased."""
        with self._read() as s:
            return jobqueue.generation_done(s, run_id, generation)

    def evaluations(
        self, run_id: int, generation: int | None, purpose: str = "selection"
    ) -> list[EvaluationInfo]:
        """Accepted evaluations of a generation (None: of jobs outside any, i.e. transfer tests)
        for jobs of ``purpose``, by individual and episode."""
        with self._read() as s:
            return jobqueue.evaluations(s, run_id, generation, purpose)

    def transfer_counts(self, run_id: int) -> list[TransferCount]:
        """Per individual ever tested on the robot: its sim and robot episodes, aggregated."""
        with self._read() as s:
            return queries.transfer_counts(s, run_id)

    def create_jobs(self, jobs: Sequence[NewJob]) -> list[int]:
        """Jobs outside a generation (transfer tests); their ids."""
        with self._write() as s:
            self._jobs_put_back()
            return jobqueue.create_jobs(s, jobs, time.time())

    # ---- champions and sealed suites (docs/suites.md) ------------------------------------------

    def set_champion(self, champion: ChampionRecord) -> None:
        """Store the champion a run chose (once per run)."""
        with self._write() as s:
            champions.set_champion(s, champion)

    def champion(self, run_id: int) -> ChampionRecord | None:
        """The champion the run chose on its validation worlds; None if it chose none (yet)."""
        with self._read() as s:
            return champions.champion(s, run_id)

    def record_suite_use(self, use: SuiteUse) -> None:
        """Record one consultation of a sealed suite."""
        with self._write() as s:
            champions.record_suite_use(s, use)

    def suite_uses(self, suite_hash: str | None = None) -> list[SuiteUse]:
        """Every recorded consultation of a sealed suite (of one, by its hash), oldest first."""
        with self._read() as s:
            return champions.suite_uses(s, suite_hash)

    # ---- workers --------------------------------------------------------------------------------

    def touch_worker(self, worker_id: str, kind: str, host: str, now: float) -> None:
        """Record that a worker is alive (first_seen on its first call). ``last_seen`` is
        refreshed at most every ``TOUCH_EVERY_S``: the dispatcher touches a worker on
        every lease request, and a commit (an fsync) for each would halve the lease rate.
        What this process last wrote or read of each worker is kept in memory, for every run
        it serves: a query per touch, by each of a campaign's 40 dispatchers for each of 64
        workers, took a quarter of the interpreter."""
        seen = self._touched.get(worker_id)
        host = host or (seen[1] if seen else "")  # "": not known here (presence), keep it
        said = (kind, host)
        if seen is not None and seen[:2] == said and 0 <= now - seen[2] < TOUCH_EVERY_S:
            return
        with self._read() as s:
            fresh = jobqueue.recently_seen(s, worker_id, kind, host, now)
        if not fresh:
            with self._write() as s:
                jobqueue.touch_worker(s, worker_id, kind, host, now)
        if len(self._touched) >= 100_000:  # a Sybil of made-up identities: start over
            self._touched.clear()
        self._touched[worker_id] = (*said, now)

    def workers(self) -> list[WorkerInfo]:
        """Every worker ever seen, by id."""
        with self._read() as s:
            return jobqueue.workers(s)
