"""The job queue inside the store: leases, results, retries, quarantine (docs/design.md §5, §6).

At-least-once delivery over an unreliable transport: a job is *leased* to a worker until a
deadline; an expired or released lease goes back to *pending*; after ``max_attempts`` leases a job
is *quarantined* with its last error. Results are idempotent: the first valid result for a job
wins (even from a worker whose lease has expired, if nobody finished the job yet) and every later
one is counted as DUPLICATE (same worker) or LATE (another worker) and dropped.

``attempts`` counts leases: it grows when a job is leased and never shrinks — a job released
because its worker vanished has used up an attempt, so a genome that crashes every worker that
touches it is quarantined instead of killing workers for ever.

Each function here runs inside the caller's transaction (one ``Session``): ``Store`` opens one
BEGIN IMMEDIATE transaction per call, or one for a whole burst of calls (``Store.batch``). The
statements of a lease and a submit are plain SQL on the session's DB-API connection, with
executemany for their rows (docs/scale.md, *The fast path*).
"""

from __future__ import annotations

import sqlite3
from collections import Counter
from collections.abc import Iterable, Iterator, Sequence, Sized
from typing import Any, NamedTuple, cast

from sqlalchemy import (
    ColumnElement,
    CursorResult,
    Table,
    case,
    delete,
    func,
    insert,
    select,
    update,
)
from sqlalchemy.dialects.sqlite import insert as sqlite_insert
from sqlalchemy.orm import Session

from ens3.coordinator.store.models import EvaluationRow, JobRow, TraceRow, WorkerRow
from ens3.coordinator.store.records import (
    JOB_STATES,
    TOUCH_EVERY_S,
    DoneJobInfo,
    EvaluationInfo,
    LeasedJobInfo,
    NewJob,
    Submission,
    SubmitOutcome,
    WorkerInfo,
)

# Core statements on the hot paths: no ORM bookkeeping per row.
JOBS = cast(Table, JobRow.__table__)
WORKERS = cast(Table, WorkerRow.__table__)
EVALUATIONS = cast(Table, EvaluationRow.__table__)

_IN_CHUNK = 500  # ids per IN (...) list, well under SQLite's bound-variable limit


def job_row(job: NewJob, now: float) -> dict[str, Any]:
    """The insert row of a new, pending job (ints coerced: numpy ints do not bind)."""
    return {
        "run_id": int(job.run_id), "number": int(job.number), "episode": int(job.episode),
        "generation": None if job.generation is None else int(job.generation),
        "seed": int(job.seed), "target": job.target, "purpose": job.purpose,
        "payload": job.payload, "state": "pending", "attempts": 0, "created_at": now,
    }


def create_jobs(s: Session, jobs: Sequence[NewJob], now: float) -> list[int]:
    """Insert pending jobs; their ids in the order given."""
    if not jobs:
        return []
    stmt = insert(JOBS).returning(JOBS.c.id, sort_by_parameter_order=True)
    return list(s.scalars(stmt, [job_row(j, now) for j in jobs]))


def insert_jobs(s: Session, jobs: Sequence[NewJob], now: float) -> None:
    """Insert pending jobs without reading their ids back (a plain executemany: faster)."""
    if jobs:
        s.execute(insert(JOBS), [job_row(j, now) for j in jobs])


def lease(
    s: Session, worker_id: str, capabilities: Iterable[str], max_jobs: int, deadline: float,
    run_id: int | None, exclude: Sequence[int] = (),
) -> list[LeasedJobInfo]:
    """Lease up to ``max_jobs`` of the oldest pending jobs this worker can run, none of
    ``exclude`` (jobs it gave back: ``LeaseBook.given_back``)."""
    db = driver(s)
    skip = set(exclude)
    ids = _oldest_pending(db, capabilities, max_jobs + len(skip), run_id)
    ids = [i for i in ids if i not in skip][:max_jobs]
    jobs = []
    for chunk in _chunks(ids):
        rows = db.execute(_LEASE.format(marks=_marks(chunk)), (worker_id, deadline, *chunk))
        jobs += [LeasedJobInfo(i, run, payload, deadline, target, int(steps or 0), bool(trace),
                               task or "{}") for i, run, payload, target, steps, trace, task in rows]
    return sorted(jobs, key=lambda j: j.id)  # RETURNING order is unspecified


# The hot statements of a lease and a submit run as plain SQL on the DB-API connection of the
# session's transaction: SQLAlchemy's per-statement work (compiling, binding, building rows)
# cost several times SQLite's own. The payload comes back as its stored text (a lease reply
# splices it in), and what the lease book needs of it is read by SQLite's JSON functions.
_LEASE = """UPDATE jobs SET state = 'leased', lease_owner = ?, lease_deadline = ?,
    attempts = attempts + 1 WHERE id IN ({marks})
    RETURNING id, run_id, payload, target, json_extract(payload, '$.steps'),
    json_extract(payload, '$.trace'), json(json_extract(payload, '$.task'))"""
# A run's oldest pending jobs: with a run, the (run_id, state) index (``+target`` keeps the planner
# off (state, target), which would walk the pending jobs of every other run of a campaign first).
_PENDING = "SELECT id FROM jobs WHERE state = 'pending' AND {target} = ? {run} ORDER BY id LIMIT ?"


def driver(s: Session) -> sqlite3.Connection:
    """The sqlite3 connection under the session's transaction (and its savepoints)."""
    return cast(sqlite3.Connection, s.connection().connection.driver_connection)


def _chunks(ids: Sequence[int]) -> Iterator[Sequence[int]]:
    for i in range(0, len(ids), _IN_CHUNK):
        yield ids[i : i + _IN_CHUNK]


def _marks(chunk: Sized) -> str:
    return ", ".join("?" * len(chunk))


def _oldest_pending(
    db: sqlite3.Connection, capabilities: Iterable[str], max_jobs: int, run_id: int | None
) -> list[int]:
    """Ids of the oldest pending jobs for these targets: one index range per target (an IN
    over targets would make SQLite sort every pending job to find the first few)."""
    ids: list[int] = []
    sql = (_PENDING.format(target="target", run="") if run_id is None else
           _PENDING.format(target="+target", run="AND run_id = ?"))
    for target in sorted(set(capabilities)):
        args = (target, max_jobs) if run_id is None else (target, run_id, max_jobs)
        ids += [i for (i,) in db.execute(sql, args)]
    return sorted(ids)[:max_jobs]


def traces(s: Session, job_id: int | None = None, run_id: int | None = None,
           number: int | None = None) -> dict[int, dict[str, Any]]:
    """Stored traces of one job, or of one individual of a run: job id → trace, by job."""
    c = TraceRow.__table__.c
    stmt = select(c.job_id, c.data).order_by(c.job_id)
    if job_id is not None:
        stmt = stmt.where(c.job_id == job_id)
    else:
        stmt = stmt.where(c.run_id == run_id, c.number == number)
    return {int(j): data for j, data in s.execute(stmt)}


def _job_states(s: Session, ids: Sequence[int]) -> dict[int, _JobState]:
    """id → (state, lease_owner, run_id, generation, number, episode) of the given jobs."""
    db = driver(s)
    found: dict[int, _JobState] = {}
    for chunk in _chunks(sorted(set(ids))):
        rows = db.execute("SELECT id, state, lease_owner, run_id, generation, number, episode "
                          f"FROM jobs WHERE id IN ({_marks(chunk)})", chunk)
        found.update((r[0], _JobState(*r)) for r in rows)
    return found


class _JobState(NamedTuple):
    id: int
    state: str
    lease_owner: str | None
    run_id: int
    generation: int | None
    number: int
    episode: int


def _judge(
    items: Sequence[Submission], jobs: dict[int, Any]
) -> tuple[list[SubmitOutcome], list[Submission]]:
    """Outcome of every item, in order; a job repeated in the batch counts once."""
    winner: dict[int, str] = {}  # job id → worker whose result is accepted in this batch
    outcomes, accepted = [], []
    for item in items:
        job_id, worker_id, _ = item
        job = jobs.get(job_id)
        if job is None:
            outcomes.append(SubmitOutcome.UNKNOWN)
        elif job_id in winner or job.state == "done":
            owner = winner.get(job_id, job.lease_owner)
            same = owner == worker_id
            outcomes.append(SubmitOutcome.DUPLICATE if same else SubmitOutcome.LATE)
        elif job.state == "quarantined":
            outcomes.append(SubmitOutcome.LATE)
        else:
            winner[job_id] = worker_id
            outcomes.append(SubmitOutcome.ACCEPTED)
            accepted.append(item)
    return outcomes, accepted


def submit_many(
    s: Session, items: Sequence[Submission], now: float
) -> tuple[list[SubmitOutcome], Counter[int]]:
    """Record a batch of results: first valid result per job wins; one outcome per item, and
    per run how many of the jobs were pending (a late result for a job put back)."""
    jobs = _job_states(s, [item[0] for item in items])
    outcomes, accepted = _judge(items, jobs)
    if accepted:
        _record(s, accepted, jobs, now)
        _insert_traces(s, accepted, jobs)
    return outcomes, Counter(jobs[j].run_id for j, _, _ in accepted
                             if jobs[j].state == "pending")


def _insert_traces(s: Session, accepted: list[Submission], jobs: dict[int, Any]) -> None:
    """Store the traces of accepted results, filed under their job's run and individual."""
    rows = [{"job_id": j, "run_id": jobs[j].run_id, "number": jobs[j].number, "data": r.trace,
             "format": str(r.trace.get("format", ""))}
            for j, _, r in accepted if r.trace is not None]
    if rows:
        s.execute(insert(TraceRow), rows)


_MARK_DONE = ("UPDATE jobs SET state = 'done', done_at = ?, lease_owner = ?, "
              "lease_deadline = NULL WHERE id = ?")
_INSERT_EVALUATION = ("INSERT INTO evaluations (job_id, run_id, generation, number, episode, "
                      "fitness, steps, bumped, worker_id, target, duration_s, created_at) "
                      "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)")
_COUNT_DONE = ("INSERT INTO workers (id, kind, host, first_seen, last_seen, jobs_done) "
               "VALUES (?, ?, '', ?, ?, ?) ON CONFLICT (id) DO UPDATE SET "
               "jobs_done = jobs_done + excluded.jobs_done, last_seen = excluded.last_seen")


def _record(s: Session, accepted: list[Submission], jobs: dict[int, _JobState],
            now: float) -> None:
    """Mark the jobs done, write their evaluation rows, count them for their workers."""
    db = driver(s)
    # For a done job, lease_owner names the worker whose result was accepted.
    db.executemany(_MARK_DONE, [(now, w, j) for j, w, _ in accepted])
    db.executemany(_INSERT_EVALUATION, [
        (j, jobs[j].run_id, jobs[j].generation, jobs[j].number, jobs[j].episode,
         float(r.fitness), int(r.steps), bool(r.bumped), w, r.target, float(r.duration_s), now)
        for j, w, r in accepted])
    per_worker = Counter(w for _, w, _ in accepted)
    kinds = {w: r.target for _, w, r in accepted}
    db.executemany(_COUNT_DONE, [(w, kinds[w], now, now, n) for w, n in per_worker.items()])


def fail(
    s: Session, job_id: int, worker_id: str, error: str, max_attempts: int
) -> str:
    """A worker could not evaluate its leased job: pending again, or quarantined; new state.

    Only the worker holding the lease can fail a job; otherwise nothing changes and the
    job's current state is returned ('unknown' for no such job).
    """
    job = s.execute(select(JobRow.state, JobRow.lease_owner, JobRow.attempts).where(JobRow.id == job_id))
    row = job.first()
    if row is None:
        return "unknown"
    if row.state != "leased" or row.lease_owner != worker_id:
        return str(row.state)
    state = "quarantined" if row.attempts >= max_attempts else "pending"
    s.execute(
        update(JobRow).where(JobRow.id == job_id)
        .values(state=state, last_error=error, lease_owner=None, lease_deadline=None)
    )
    return state


def _requeue(
    s: Session, where: ColumnElement[bool], error: ColumnElement[Any] | str,
    max_attempts: int | None, refund: bool = False,
) -> int:
    """Leased jobs matching ``where`` → pending, or quarantined once out of attempts;
    ``refund``: the lease did not count (it ended through no fault of the job)."""
    state: Any = "pending"
    if max_attempts is not None:
        state = case((JobRow.attempts >= max_attempts, "quarantined"), else_="pending")
    values: dict[str, Any] = {"state": state, "last_error": error, "lease_owner": None,
                              "lease_deadline": None}
    if refund:
        values["attempts"] = case((JobRow.attempts > 0, JobRow.attempts - 1), else_=0)
    stmt = update(JobRow).where(JobRow.state == "leased", where).values(values)
    result = s.execute(stmt, execution_options={"synchronize_session": False})
    return int(cast(CursorResult[Any], result).rowcount)


def release_worker(s: Session, worker_id: str, max_attempts: int | None) -> int:
    """A worker left (liveliness DELETE): its leases go back at once; how many."""
    error = f"worker {worker_id} left while holding the lease"
    return _requeue(s, JobRow.lease_owner == worker_id, error, max_attempts)


def release_jobs(s: Session, worker_id: str, job_ids: Sequence[int]) -> int:
    """The worker gave these leases back (it never got the reply that leased them): pending
    again, the attempt refunded; how many."""
    n = 0
    for chunk in _chunks(sorted(set(job_ids))):
        n += _requeue(s, (JobRow.lease_owner == worker_id) & JobRow.id.in_(chunk),
                      f"worker {worker_id} gave the lease back", None, refund=True)
    return n


def release_run(s: Session, run_id: int) -> int:
    """A restarted coordinator gives back every lease of its run; how many. Those leases do
    not use up an attempt: a coordinator killed ten times must not quarantine the jobs that
    happened to be out each time (issue 9's chaos benchmark)."""
    return _requeue(s, JobRow.run_id == run_id, "the coordinator restarted", None, refund=True)


_EXPIRED = "SELECT 1 FROM jobs WHERE state = 'leased' AND lease_deadline < ? LIMIT 1"


def any_expired(s: Session, now: float) -> bool:
    """Whether a lease is past its deadline (one probe of ``ix_jobs_state_deadline``)."""
    return driver(s).execute(_EXPIRED, (now,)).fetchone() is not None


def reap_expired(s: Session, now: float, max_attempts: int) -> int:
    """Leases past their deadline go back (or to quarantine); how many."""
    error = "lease expired (held by " + JobRow.lease_owner + ")"
    return _requeue(s, JobRow.lease_deadline < now, error, max_attempts)


def job_counts(
    s: Session, run_id: int, generation: int | None, purpose: str | None
) -> dict[str, int]:
    """Jobs of a run (optionally one generation and one purpose) by state; all states present.

    One count per state rather than a GROUP BY: each is a range of the (run_id, state) or
    (run_id, generation, state) index, so the small states cost nothing however many done
    jobs a long run has piled up.
    """
    counts = {}
    for state in JOB_STATES:
        stmt = select(func.count()).select_from(JOBS).where(
            JOBS.c.run_id == run_id, JOBS.c.state == state)
        if generation is not None:
            stmt = stmt.where(JOBS.c.generation == generation)
        if purpose is not None:
            stmt = stmt.where(JOBS.c.purpose == purpose)
        counts[state] = int(s.execute(stmt).scalar_one())
    return counts


def pending(s: Session, run_id: int) -> int:
    """Pending jobs of the run, any generation or purpose (one range of an index)."""
    stmt = select(func.count()).select_from(JOBS).where(JOBS.c.run_id == run_id,
                                                        JOBS.c.state == "pending")
    return int(s.execute(stmt).scalar_one())


def evaluations(
    s: Session, run_id: int, generation: int | None, purpose: str
) -> list[EvaluationInfo]:
    """Accepted evaluations of a generation (None: of jobs outside any) for jobs of
    ``purpose``, by individual and episode."""
    e = EvaluationRow
    gen = e.generation.is_(None) if generation is None else e.generation == generation
    stmt = (
        select(e.number, e.episode, e.fitness, e.steps, e.bumped, e.worker_id, e.target)
        .join(JobRow, JobRow.id == e.job_id)
        .where(e.run_id == run_id, gen, JobRow.purpose == purpose)
        .order_by(e.number, e.episode, e.id)
    )
    return [EvaluationInfo(**r) for r in s.execute(stmt).mappings()]


# One range of (run_id, generation, state) per open state. Plain SQL: the dispatcher asks after
# every burst that held a result, and SQLAlchemy's ORM select (its expanding IN) cost ~1 ms
# a call against SQLite's 30 µs.
_OPEN_JOB = ("SELECT 1 FROM jobs WHERE run_id = ? AND generation = ? AND state IN "
             "('pending', 'leased') AND purpose = 'selection' LIMIT 1")


def generation_done(s: Session, run_id: int, generation: int) -> bool:
    """True once no selection job of the generation is pending or leased."""
    return driver(s).execute(_OPEN_JOB, (run_id, generation)).fetchone() is None


def recently_seen(s: Session, worker_id: str, kind: str, host: str, now: float) -> bool:
    """True if the worker's row already says this, refreshed less than TOUCH_EVERY_S ago
    (an empty ``host`` says nothing of the host)."""
    row = s.execute(select(WORKERS.c.kind, WORKERS.c.host, WORKERS.c.last_seen)
                    .where(WORKERS.c.id == worker_id)).first()
    if row is None or row.kind != kind or host not in ("", row.host):
        return False
    return 0 <= now - row.last_seen < TOUCH_EVERY_S


def touch_worker(s: Session, worker_id: str, kind: str, host: str, now: float) -> None:
    """Insert or refresh a worker's row (presence, announce, lease request); an empty
    ``host`` (presence: a liveliness token names none) keeps the one the row has."""
    stmt = sqlite_insert(WORKERS).values(
        id=worker_id, kind=kind, host=host, first_seen=now, last_seen=now, jobs_done=0
    )
    stmt = stmt.on_conflict_do_update(
        index_elements=["id"],
        set_={"kind": kind, "host": host or WORKERS.c.host, "last_seen": now},
    )
    s.execute(stmt)


def workers(s: Session) -> list[WorkerInfo]:
    """Every worker ever seen, by id."""
    rows = s.execute(select(WORKERS).order_by(WORKERS.c.id)).mappings()
    return [WorkerInfo(**r) for r in rows]


def done_jobs(s: Session, run_id: int, generation: int) -> list[DoneJobInfo]:
    """The generation's done selection jobs with their accepted results, by job id."""
    e, j = EVALUATIONS.c, JOBS.c
    stmt = (select(j.id, j.number, j.episode, j.payload, e.worker_id, e.fitness, e.steps,
                   e.target, e.bumped)
            .join(EVALUATIONS, e.job_id == j.id)
            .where(j.run_id == run_id, j.generation == generation, j.purpose == "selection",
                   j.state == "done")
            .order_by(j.id))
    return [DoneJobInfo(**r) for r in s.execute(stmt).mappings()]


def discard(s: Session, run_id: int, generation: int, worker_id: str, why: str) -> int:
    """Drop ``worker_id``'s accepted results of the generation (their evaluations and traces):
    the jobs are pending again, to be run by others; how many."""
    c = JOBS.c
    ids = list(s.scalars(select(c.id).where(
        c.run_id == run_id, c.generation == generation, c.state == "done",
        c.lease_owner == worker_id)))
    for chunk in _chunks(ids):
        s.execute(delete(TraceRow).where(TraceRow.job_id.in_(chunk)))
        s.execute(EVALUATIONS.delete().where(EVALUATIONS.c.job_id.in_(chunk)))
        s.execute(update(JOBS).where(c.id.in_(chunk)).values(
            state="pending", lease_owner=None, lease_deadline=None, done_at=None,
            last_error=why))
    return len(ids)
