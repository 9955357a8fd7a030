"""The SQLite store: generations written atomically, the job queue's rules, SQLite settings.

Every test opens its own copy of one migrated template (``fresh_db``, tests/conftest.py).
"""

from __future__ import annotations

import shutil
import sqlite3
import threading
from collections.abc import Callable, Iterator
from contextlib import closing
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sqlalchemy import event, text
from sqlalchemy.exc import IntegrityError, StatementError

from ens3.common.errors import Ens3Error
from ens3.coordinator.store import jobqueue
from ens3.coordinator.store.records import (
    EvaluationResult,
    FinishedGeneration,
    NewIndividual,
    NewJob,
    NewMember,
    SubmitOutcome,
)
from ens3.coordinator.store.sqlite import Store

OK = EvaluationResult(fitness=1.5, steps=2000, bumped=False, duration_s=0.2, target="sim")


@pytest.fixture
def store(fresh_db: Path) -> Iterator[Store]:
    with Store.open(fresh_db) as s:
        yield s


@pytest.fixture
def run(store: Store) -> int:
    return store.create_run("test", {"name": "test"}, 42, "v0", {"selection": {"size": 3}})


def in_threads(work: Callable[[int], None], runs: list[int]) -> list[BaseException]:
    """``work(run)`` in a thread per run, all at once; what any of them raised."""
    errors: list[BaseException] = []

    def guarded(run: int) -> None:
        try:
            work(run)
        except BaseException as exc:
            errors.append(exc)

    threads = [threading.Thread(target=guarded, args=(r,)) for r in runs]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    return errors


def individual(number: int, parent: int | None = None, born: int = 0) -> NewIndividual:
    genome = {"format": "ens3.network/1", "inputs": 2, "outputs": 2, "id": number}
    return NewIndividual(number, genome, parent, born, [] if parent is None else ["w"], 0, 1)


def jobs_for(run: int, generation: int | None, numbers: list[int], episodes: int = 2,
             target: str = "sim", purpose: str = "selection") -> list[NewJob]:
    return [NewJob(run, generation, n, e, 1000 * n + e, target, purpose, {"n": n, "e": e})
            for n in numbers for e in range(episodes)]


def start_initial(store: Store, run: int, size: int = 3, episodes: int = 2) -> None:
    numbers = list(range(size))
    assert store.start_generation(
        run, 0, 0, "open", [individual(n) for n in numbers],
        [NewMember(n, "initial") for n in numbers], jobs_for(run, 0, numbers, episodes))


def count(store: Store, table: str) -> int:
    with store.engine.connect() as conn:
        return int(conn.execute(text(f"SELECT count(*) FROM {table}")).scalar_one())


# ---- runs and parameters ------------------------------------------------------------------------


def test_run_round_trip(store: Store, run: int) -> None:
    """A created run reads back as written, status running, not finished."""
    info = store.run(run)
    assert (info.name, info.seed, info.status, info.code_version) == ("test", 42, "running", "v0")
    assert info.experiment == {"name": "test"} and info.params == {"selection": {"size": 3}}
    assert info.finished_at is None
    assert [r.id for r in store.runs()] == [run]


def test_finished_sets_finished_at_and_latest_run_filters(store: Store, run: int) -> None:
    """Status 'finished' stamps finished_at; latest_run picks the newest with a status."""
    second = store.create_run("b", {}, 1, "v0", {})
    store.set_run_status(run, "finished")
    assert store.run(run).finished_at is not None
    assert store.run(second).finished_at is None
    latest, finished = store.latest_run(), store.latest_run("finished")
    assert latest is not None and latest.id == second
    assert finished is not None and finished.id == run
    assert store.latest_run("failed") is None


def test_unknown_run_and_bad_status(store: Store, run: int) -> None:
    """An unknown run id is an Ens3Error naming it; an unknown status is refused."""
    with pytest.raises(Ens3Error, match="no run 99"):
        store.run(99)
    with pytest.raises(ValueError, match="done"):
        store.set_run_status(run, "done")


def test_set_params_records_each_change(store: Store, run: int) -> None:
    """set_params replaces the live params and logs every change with its generation."""
    store.set_params(run, {"selection": {"size": 5}}, [("selection.size", 3, 5)], 7)
    store.set_params(run, {"selection": {"size": 5}, "stage": 1}, [("stage", None, 1)], 9)
    assert store.run(run).params == {"selection": {"size": 5}, "stage": 1}
    changes = [(c.key, c.old, c.new, c.generation) for c in store.param_changes(run)]
    assert changes == [("selection.size", 3, 5, 7), ("stage", None, 1, 9)]


# ---- generations --------------------------------------------------------------------------------


def test_start_generation_writes_individuals_members_and_jobs(store: Store, run: int) -> None:
    """Generation 0 holds its individuals, roster and jobs; numbers continue after them."""
    start_initial(store, run, size=3, episodes=2)
    members = store.members(run, 0)
    assert [m.number for m in members] == [0, 1, 2]
    assert all(m.role == "initial" and m.fitness is None for m in members)
    assert members[1].genome["id"] == 1
    assert store.job_counts(run, 0) == {"pending": 6, "leased": 0, "done": 0, "quarantined": 0}
    gen = store.generation(run, 0)
    assert gen is not None and (gen.index, gen.stage, gen.world) == (0, 0, "open")
    assert gen.completed_at is None and gen.stats is None
    assert store.next_number(run) == 3


def test_start_generation_is_idempotent(store: Store, run: int) -> None:
    """Starting an existing generation again returns False and writes nothing."""
    start_initial(store, run)
    again = store.start_generation(run, 0, 0, "open", [individual(9)], [NewMember(9, "initial")],
                                   jobs_for(run, 0, [9]))
    assert again is False
    assert (count(store, "individuals"), count(store, "members"), count(store, "jobs")) == (3, 3, 6)


def test_next_generation_closes_the_previous_one_in_the_same_call(store: Store, run: int) -> None:
    """start_generation(g+1, finish=…) completes g with stats and members' fitness."""
    start_initial(store, run)
    finish = FinishedGeneration(0, {"best": 3.0}, {0: 3.0, 1: 2.0, 2: 1.0}, {"evaluate_s": 1.0})
    children = [individual(3, parent=0, born=1)]
    roster = [NewMember(0, "elite"), NewMember(3, "child")]
    assert store.start_generation(run, 1, 0, "open", children, roster,
                                  jobs_for(run, 1, [0, 3]), finish)
    done = store.generation(run, 0)
    assert done is not None and done.completed_at is not None and done.stats == {"best": 3.0}
    assert [m.fitness for m in store.members(run, 0)] == [3.0, 2.0, 1.0]
    assert [(m.number, m.role, m.fitness) for m in store.members(run, 1)] == [
        (0, "elite", None), (3, "child", None)]
    last = store.last_generation(run)
    assert last is not None and last.index == 1 and last.completed_at is None


def test_failed_generation_write_leaves_nothing(store: Store, run: int) -> None:
    """A failure inside start_generation rolls back all of it: no individuals, members, jobs,
    and the previous generation stays open."""
    start_initial(store, run)
    bad = jobs_for(run, 1, [3])
    bad.append(NewJob(run, 1, 3, 9, 1, "sim", "selection", {"x": object()}))  # not JSON
    finish = FinishedGeneration(0, {"best": 1.0}, {0: 1.0, 1: 1.0, 2: 1.0})
    with pytest.raises((StatementError, TypeError), match="not JSON serializable"):
        store.start_generation(run, 1, 0, "open", [individual(3, 0, 1)],
                               [NewMember(3, "child")], bad, finish)
    assert store.generation(run, 1) is None
    gen0 = store.generation(run, 0)
    assert gen0 is not None and gen0.completed_at is None
    assert all(m.fitness is None for m in store.members(run, 0))
    assert (count(store, "individuals"), count(store, "members"), count(store, "jobs")) == (3, 3, 6)


def test_finish_generation_of_the_last_generation(store: Store, run: int) -> None:
    """finish_generation closes a generation; fitness for a non-member is refused whole."""
    start_initial(store, run)
    with pytest.raises(ValueError, match="non-member"):
        store.finish_generation(run, 0, {"best": 1.0}, {0: 1.0, 7: 2.0}, {})
    gen = store.generation(run, 0)
    assert gen is not None and gen.completed_at is None
    store.finish_generation(run, 0, {"best": 2.0}, {0: 1.0, 1: 2.0, 2: 0.0}, {"t": 1})
    gen = store.generation(run, 0)
    assert gen is not None and gen.completed_at is not None and gen.stats == {"best": 2.0}
    best = store.best(run)
    assert best is not None and best[0] == 0 and best[1].number == 1


def test_lineage_ancestry_and_descendants(store: Store, run: int) -> None:
    """Ancestry walks parents back to the initial population; descendants walk down."""
    start_initial(store, run)
    store.start_generation(run, 1, 0, "open", [individual(3, 0, 1), individual(4, 1, 1)],
                           [NewMember(3, "child"), NewMember(4, "child")], [])
    store.start_generation(run, 2, 0, "open", [individual(5, 3, 2), individual(6, 3, 2)],
                           [NewMember(5, "child"), NewMember(6, "child")], [])
    assert [i.number for i in store.ancestry(run, 5)] == [5, 3, 0]
    assert [i.number for i in store.descendants(run, 0)] == [3, 5, 6]
    assert store.descendants(run, 2) == []
    found = store.individual(run, 6)
    assert found is not None and found.parent_number == 3 and found.birth_generation == 2
    assert store.individual(run, 77) is None


# ---- the job queue ------------------------------------------------------------------------------


def test_lease_respects_capabilities_batch_size_and_order(store: Store, run: int) -> None:
    """A sim worker gets only sim jobs, at most max_jobs, oldest first, with a deadline."""
    start_initial(store, run, size=3, episodes=2)
    store.create_jobs(jobs_for(run, None, [0], episodes=2, target="robot", purpose="transfer"))
    first = store.lease("w1", {"sim"}, 4, 30.0, now=100.0)
    assert [j.id for j in first] == [1, 2, 3, 4]
    assert all(j.deadline == 130.0 and j.target == "sim" for j in first)
    assert first[0].payload == {"n": 0, "e": 0}
    rest = store.lease("w2", {"sim"}, 10, 30.0, now=100.0)
    assert [j.id for j in rest] == [5, 6]
    robot = store.lease("r1", {"robot", "sim"}, 10, 30.0, now=100.0)
    assert [(j.id, j.target) for j in robot] == [(7, "robot"), (8, "robot")]
    assert store.lease("w3", {"sim", "robot"}, 10, 30.0, now=100.0) == []


def test_lease_can_be_limited_to_one_run(store: Store, run: int) -> None:
    """With run_id, only that run's jobs are leased."""
    other = store.create_run("other", {}, 1, "v0", {})
    start_initial(store, other, size=1, episodes=1)
    start_initial(store, run, size=1, episodes=1)
    leased = store.lease("w", {"sim"}, 10, 30.0, now=0.0, run_id=run)
    assert [j.run_id for j in leased] == [run]


def test_submit_outcomes(store: Store, run: int) -> None:
    """Accepted once; the same worker again is DUPLICATE, another LATE, a stranger UNKNOWN."""
    start_initial(store, run, size=1, episodes=2)
    a, b = store.lease("w1", {"sim"}, 2, 30.0, now=0.0)
    assert store.submit(a.id, "w1", OK, now=1.0) is SubmitOutcome.ACCEPTED
    assert store.submit(a.id, "w1", OK, now=2.0) is SubmitOutcome.DUPLICATE
    assert store.submit(a.id, "w2", OK, now=2.0) is SubmitOutcome.LATE
    assert store.submit(999, "w1", OK, now=2.0) is SubmitOutcome.UNKNOWN
    assert store.job_counts(run, 0) == {"pending": 0, "leased": 1, "done": 1, "quarantined": 0}
    assert not store.generation_done(run, 0)
    assert store.submit(b.id, "w1", OK, now=3.0) is SubmitOutcome.ACCEPTED
    assert store.generation_done(run, 0)
    rows = store.evaluations(run, 0)
    assert [(r.number, r.episode, r.fitness, r.worker_id) for r in rows] == [
        (0, 0, 1.5, "w1"), (0, 1, 1.5, "w1")]
    assert [(w.id, w.jobs_done) for w in store.workers()] == [("w1", 2)]


def test_submit_many_judges_repeats_inside_one_batch(store: Store, run: int) -> None:
    """In one batch a job repeated counts once: its first item wins, the rest are judged."""
    start_initial(store, run, size=1, episodes=2)
    a, b = store.lease("w1", {"sim"}, 2, 30.0, now=0.0)
    outcomes = store.submit_many(
        [(a.id, "w1", OK), (a.id, "w1", OK), (a.id, "w2", OK), (b.id, "w2", OK), (77, "w1", OK)],
        now=1.0)
    assert outcomes == [SubmitOutcome.ACCEPTED, SubmitOutcome.DUPLICATE, SubmitOutcome.LATE,
                        SubmitOutcome.ACCEPTED, SubmitOutcome.UNKNOWN]
    assert count(store, "evaluations") == 2
    assert sorted((w.id, w.jobs_done) for w in store.workers()) == [("w1", 1), ("w2", 1)]


def test_first_valid_result_wins_even_after_the_lease_expired(store: Store, run: int) -> None:
    """w1's lease expires and w2 re-leases the job; w1's late result still wins if first."""
    start_initial(store, run, size=1, episodes=1)
    (job,) = store.lease("w1", {"sim"}, 1, 10.0, now=0.0)
    assert store.reap_expired(now=11.0, max_attempts=3) == 1
    (again,) = store.lease("w2", {"sim"}, 1, 10.0, now=11.0)
    assert again.id == job.id
    assert store.submit(job.id, "w1", OK, now=12.0) is SubmitOutcome.ACCEPTED
    assert store.submit(job.id, "w2", OK, now=13.0) is SubmitOutcome.LATE
    assert [r.worker_id for r in store.evaluations(run, 0)] == ["w1"]


def test_release_worker_returns_only_its_leases(store: Store, run: int) -> None:
    """A departed worker's leases go back to pending (attempts kept); others' stay leased."""
    start_initial(store, run, size=2, episodes=1)
    store.lease("w1", {"sim"}, 1, 30.0, now=0.0)
    store.lease("w2", {"sim"}, 1, 30.0, now=0.0)
    assert store.release_worker("w1") == 1
    assert store.job_counts(run) == {"pending": 1, "leased": 1, "done": 0, "quarantined": 0}
    (again,) = store.lease("w3", {"sim"}, 5, 30.0, now=1.0)
    assert again.id == 1
    assert store.release_worker("nobody") == 0


def test_release_worker_quarantines_a_job_out_of_attempts(store: Store, run: int) -> None:
    """With max_attempts, a job whose every holder vanished ends quarantined with a reason."""
    start_initial(store, run, size=1, episodes=1)
    for worker in ("w1", "w2"):
        store.lease(worker, {"sim"}, 1, 30.0, now=0.0)
        store.release_worker(worker, max_attempts=2)
    assert store.job_counts(run)["quarantined"] == 1
    assert "w2 left" in _last_error(store, 1)


def test_reap_expired_requeues_then_quarantines(store: Store, run: int) -> None:
    """Expired leases go back to pending until attempts reach max, then quarantine."""
    start_initial(store, run, size=2, episodes=1)
    store.lease("w1", {"sim"}, 1, 10.0, now=0.0)
    store.lease("w2", {"sim"}, 1, 50.0, now=0.0)
    assert store.reap_expired(now=20.0, max_attempts=2) == 1  # only w1's lease has expired
    assert store.job_counts(run) == {"pending": 1, "leased": 1, "done": 0, "quarantined": 0}
    store.lease("w3", {"sim"}, 1, 10.0, now=20.0)  # job 1, second attempt
    assert store.reap_expired(now=40.0, max_attempts=2) == 1
    assert store.job_counts(run)["quarantined"] == 1
    assert _last_error(store, 1) == "lease expired (held by w3)"
    assert store.submit(1, "w3", OK, now=41.0) is SubmitOutcome.LATE
    assert store.generation_done(run, 0) is False  # job 2 is still leased


def test_fail_requeues_then_quarantines_with_the_last_error(store: Store, run: int) -> None:
    """A job failed by its holder goes back to pending; at max attempts it is quarantined."""
    start_initial(store, run, size=1, episodes=1)
    store.lease("w1", {"sim"}, 1, 10.0, now=0.0)
    assert store.fail(1, "w2", "not mine", now=1.0, max_attempts=2) == "leased"  # not the holder
    assert store.fail(1, "w1", "boom 1", now=1.0, max_attempts=2) == "pending"
    store.lease("w1", {"sim"}, 1, 10.0, now=2.0)
    assert store.fail(1, "w1", "boom 2", now=3.0, max_attempts=2) == "quarantined"
    assert _last_error(store, 1) == "boom 2"
    assert store.fail(1, "w1", "again", now=4.0, max_attempts=2) == "quarantined"
    assert store.fail(42, "w1", "?", now=4.0, max_attempts=2) == "unknown"
    assert store.generation_done(run, 0)  # quarantined jobs do not hold a generation open


def test_transfer_jobs_and_their_evaluations(store: Store, run: int) -> None:
    """Transfer jobs live outside generations; evaluations() finds them by purpose."""
    start_initial(store, run, size=1, episodes=1)
    ids = store.create_jobs(jobs_for(run, None, [0], episodes=2, target="robot",
                                     purpose="transfer"))
    assert ids == [2, 3]
    robot = EvaluationResult(0.5, 100, True, 9.0, "robot")
    store.lease("r1", {"robot"}, 5, 60.0, now=0.0)
    assert store.submit_many([(i, "r1", robot) for i in ids], now=1.0) == [
        SubmitOutcome.ACCEPTED] * 2
    rows = store.evaluations(run, None, purpose="transfer")
    assert [(r.episode, r.target, r.bumped) for r in rows] == [(0, "robot", True), (1, "robot",
                                                                                     True)]
    assert store.evaluations(run, 0, purpose="transfer") == []
    assert store.job_counts(run, purpose="transfer")["done"] == 2
    assert store.generation_done(run, 0) is False  # the selection job is still pending


def test_touch_worker_keeps_first_seen(store: Store) -> None:
    """touch_worker inserts a worker once and then only refreshes it."""
    store.touch_worker("w1", "sim", "hostA", now=10.0)
    store.touch_worker("w1", "sim", "hostB", now=20.0)
    (w,) = store.workers()
    assert (w.host, w.first_seen, w.last_seen, w.jobs_done) == ("hostB", 10.0, 20.0, 0)


def _last_error(store: Store, job_id: int) -> str:
    with store.engine.connect() as conn:
        stmt = text("SELECT last_error FROM jobs WHERE id = :id")
        return str(conn.execute(stmt, {"id": job_id}).scalar_one())


# ---- SQLite settings and concurrency ------------------------------------------------------------


def test_pragmas_in_effect(store: Store) -> None:
    """Every connection runs WAL, synchronous=FULL, a busy timeout and foreign keys."""
    with store.engine.connect() as conn:
        pragma = {p: conn.exec_driver_sql(f"PRAGMA {p}").scalar()
                  for p in ("journal_mode", "synchronous", "busy_timeout", "foreign_keys")}
    assert pragma == {"journal_mode": "wal", "synchronous": 2, "busy_timeout": 10000,
                      "foreign_keys": 1}


def test_writes_begin_immediate_and_reads_deferred(store: Store, run: int) -> None:
    """Write transactions start with BEGIN IMMEDIATE, read ones with a deferred BEGIN."""
    seen: list[str] = []
    event.listen(store.engine, "before_cursor_execute",
                 lambda _c, _cur, sql, *_a: seen.append(sql))
    store.set_run_status(run, "interrupted")
    store.runs()
    begins = [s for s in seen if s.startswith("BEGIN")]
    assert begins == ["BEGIN IMMEDIATE", "BEGIN DEFERRED"]


def test_foreign_keys_are_enforced(store: Store, run: int) -> None:
    """A member naming an individual that does not exist is refused (and nothing is written)."""
    with pytest.raises(IntegrityError, match="FOREIGN KEY"):
        store.start_generation(run, 0, 0, "open", [], [NewMember(5, "initial")], [])
    assert store.generation(run, 0) is None


def test_readonly_store_reads_and_refuses_writes(fresh_db: Path) -> None:
    """A read-only store sees committed data and refuses every write with Ens3Error."""
    db = fresh_db
    with Store.open(db) as w:
        run = w.create_run("r", {}, 1, "v", {})
        start_initial(w, run)
    with Store.open(db, readonly=True) as ro:
        assert [m.number for m in ro.members(run, 0)] == [0, 1, 2]
        with pytest.raises(Ens3Error, match="read-only"):
            ro.lease("w", {"sim"}, 1, 1.0, now=0.0)


def test_reader_sees_only_committed_data_and_is_not_blocked(fresh_db: Path) -> None:
    """While a writer holds an open BEGIN IMMEDIATE transaction, a reader (second connection)
    is not blocked and sees the last committed state, not the half-written one."""
    db = fresh_db
    with Store.open(db) as w:
        run = w.create_run("r", {}, 1, "v", {})
        start_initial(w, run)
    with closing(sqlite3.connect(db, isolation_level=None)) as raw, \
            Store.open(db, readonly=True) as reader:
        raw.execute("BEGIN IMMEDIATE")
        raw.execute("UPDATE jobs SET state = 'done'")
        raw.execute("DELETE FROM members WHERE number = 2")
        assert reader.job_counts(run)["pending"] == 6
        assert len(reader.members(run, 0)) == 3
        raw.execute("COMMIT")
        assert reader.job_counts(run)["done"] == 6
        assert len(reader.members(run, 0)) == 2


def test_concurrent_reader_sees_whole_generations(fresh_db: Path) -> None:
    """A reader polling while the writer adds generations never sees a generation without all
    of its members and jobs (each generation is one transaction)."""
    db = fresh_db
    generations, size, episodes = 30, 4, 2
    with Store.open(db) as w, Store.open(db, readonly=True) as reader:
        run = w.create_run("r", {}, 1, "v", {})
        start_initial(w, run, size, episodes)

        def write() -> None:
            for g in range(1, generations):
                kids = [individual(g * size + k, parent=k, born=g) for k in range(size)]
                w.start_generation(run, g, 0, "open", kids,
                                   [NewMember(i.number, "child") for i in kids],
                                   jobs_for(run, g, [i.number for i in kids], episodes))

        writer = threading.Thread(target=write)
        writer.start()
        checked = 0
        while writer.is_alive() or checked == 0:
            last = reader.last_generation(run)
            assert last is not None
            assert len(reader.members(run, last.index)) == size
            assert sum(reader.job_counts(run, last.index).values()) == size * episodes
            checked += 1
        writer.join()
        last = reader.last_generation(run)
        assert last is not None and last.index == generations - 1


@pytest.fixture(scope="module")
def shared_store(tmp_path_factory: pytest.TempPathFactory,
                 migrated_template: Path) -> Iterator[Store]:
    path = tmp_path_factory.mktemp("prop") / "ens3.db"
    shutil.copy(migrated_template, path)
    with Store.open(path) as s:
        yield s


@settings(max_examples=25, deadline=None)
@given(
    submissions=st.lists(st.tuples(st.integers(0, 5), st.sampled_from(["a", "b", "c"])),
                         min_size=1, max_size=30),
    batch=st.integers(1, 8),
)
def test_exactly_one_result_per_job_wins(
    shared_store: Store, submissions: list[tuple[int, str]], batch: int
) -> None:
    """Whatever the order and batching of submissions, each job accepts its first result only;
    later ones are DUPLICATE from the winner and LATE from anyone else."""
    store = shared_store
    run = store.create_run("prop", {}, 1, "v", {})
    start_initial(store, run, size=6, episodes=1)
    ids = [j.id for j in store.lease("a", {"sim"}, 6, 30.0, now=0.0, run_id=run)]
    items = [(ids[k], w, OK) for k, w in submissions]
    outcomes = [o for i in range(0, len(items), batch)
                for o in store.submit_many(items[i : i + batch], now=1.0)]
    winner: dict[int, str] = {}
    for (job, worker, _), outcome in zip(items, outcomes, strict=True):
        if job not in winner:
            winner[job] = worker
            assert outcome is SubmitOutcome.ACCEPTED
        else:
            same = winner[job] == worker
            assert outcome is (SubmitOutcome.DUPLICATE if same else SubmitOutcome.LATE)
    evaluations = store.evaluations(run, 0)
    assert sorted((e.number, e.worker_id) for e in evaluations) == sorted(
        (ids.index(j), w) for j, w in winner.items())  # one job per individual here


def test_a_touch_within_a_few_seconds_asks_nothing_of_the_file(store: Store) -> None:
    """What the store last wrote of a worker is kept in memory: a second touch with the same
    kind and host within TOUCH_EVERY_S runs no SQL statement at all (a campaign's dispatchers
    each touch every worker on its leases)."""
    store.touch_worker("w1", "sim", "a", now=100.0)
    seen: list[str] = []
    event.listen(store.engine, "before_cursor_execute",
                 lambda _c, _cur, sql, *_a: seen.append(sql))
    store.touch_worker("w1", "sim", "a", now=102.0)
    assert seen == []
    store.touch_worker("w1", "sim", "b", now=103.0)  # a new host is written at once
    assert any(sql.startswith("INSERT") for sql in seen)


def test_touch_worker_refreshes_at_most_every_few_seconds(store: Store) -> None:
    """Repeated touches within TOUCH_EVERY_S write nothing; a changed host or a later touch do."""
    store.touch_worker("w1", "sim", "a", now=100.0)
    store.touch_worker("w1", "sim", "a", now=101.0)
    assert store.workers()[0].last_seen == 100.0
    store.touch_worker("w1", "sim", "b", now=102.0)
    assert (store.workers()[0].host, store.workers()[0].last_seen) == ("b", 102.0)
    store.touch_worker("w1", "sim", "b", now=110.0)
    assert store.workers()[0].last_seen == 110.0


def test_writers_of_one_process_queue_in_the_store_not_on_sqlite_lock(
    fresh_db: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Threads of one process sharing a store (a campaign's runs) take turns at writing inside
    the store: with SQLite's busy timeout at zero, 8 threads writing batches at once never
    see "database is locked" (they would, were they left to SQLite's lock)."""
    from ens3.coordinator.store import database

    monkeypatch.setattr(database, "BUSY_TIMEOUT_S", 0.0)
    with Store.open(fresh_db) as store:
        runs = [store.create_run(f"r{k}", {}, k, "v", {}) for k in range(8)]
        go = threading.Barrier(len(runs))

        def write(run: int) -> None:
            go.wait()
            for k in range(10):
                with store.batch():
                    store.set_params(run, {"k": k}, [("k", k - 1, k)], k)
                    store.touch_worker(f"w{run}", "sim", "h", float(k))

        errors = in_threads(write, runs)
        assert not errors, errors[0]
        assert all(store.run(r).params == {"k": 9} for r in runs)


def test_a_reap_that_finds_nothing_takes_no_write_lock(
    fresh_db: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Reaping, once a second per run, asks by a read whether any lease expired and writes only
    then: while another process holds the write lock (SQLite's busy timeout at zero) a reap
    with nothing expired returns 0, and one with an expired lease is a storage fault."""
    from ens3.coordinator.store import database
    from ens3.coordinator.store.database import StorageFault

    monkeypatch.setattr(database, "BUSY_TIMEOUT_S", 0.0)
    with Store.open(fresh_db) as store:
        run = store.create_run("r", {}, 1, "v", {})
        start_initial(store, run, size=2, episodes=1)
        store.lease("w", {"sim"}, 1, 10.0, now=0.0, run_id=run)  # deadline 10
        with closing(sqlite3.connect(fresh_db, isolation_level=None)) as other:
            other.execute("BEGIN IMMEDIATE")
            assert store.reap_expired(now=5.0, max_attempts=3) == 0
            with pytest.raises(StorageFault, match="locked"):
                store.reap_expired(now=11.0, max_attempts=3)
            other.execute("ROLLBACK")
        assert store.reap_expired(now=11.0, max_attempts=3) == 1


def test_a_signal_during_a_write_waits_for_its_commit(fresh_db: Path) -> None:
    """SIGINT sent to the process (by another thread, as the kernel may hand it to any
    thread) while a write transaction is open is raised only after the commit: the write is
    in the file and no write lock is left behind (a second write goes through at once)."""
    import os
    import signal
    import time

    from sqlalchemy import update

    from ens3.coordinator.store.models import RunRow

    with Store.open(fresh_db) as store:
        run = store.create_run("r", {}, 1, "test", {})
        landed = []
        with pytest.raises(KeyboardInterrupt), store._write() as s:
            s.execute(update(RunRow).where(RunRow.id == run).values(status="interrupted"))
            sender = threading.Thread(target=os.kill, args=(os.getpid(), signal.SIGINT))
            sender.start()
            sender.join()
            time.sleep(0.05)  # the handler runs at the next bytecodes of this thread
            landed.append("still inside")
        assert landed == ["still inside"]
        assert store.run(run).status == "interrupted"
        store.set_run_status(run, "running")  # no lock left: this is immediate
        assert store.run(run).status == "running"


def test_the_poison_scan_of_every_writable_open_reads_only_open_generations(
        fresh_db: Path) -> None:
    """Opening a file to write scans it for poisoned runs (ens3/coordinator/store/repair.py);
    on a big file that must not read every evaluation: the scan goes from the unfinished runs
    to their open generation's evaluations through indexes, never a scan of evaluations."""
    from ens3.coordinator.store.repair import _OPEN_EVALUATIONS

    with closing(sqlite3.connect(fresh_db)) as con:
        plan = [row[3] for row in con.execute("EXPLAIN QUERY PLAN " + _OPEN_EVALUATIONS)]
    assert plan[0] == "SCAN r", plan
    assert all(step.startswith("SEARCH") for step in plan[1:]), plan
    assert any("ix_evaluations_run_generation_number" in step for step in plan), plan


def test_the_hot_statements_find_their_rows_through_indexes(fresh_db: Path) -> None:
    """A lease finds a run's oldest pending jobs by the (run_id, state) index, already in id
    order (no sort, no walk over other runs' pending jobs), and updates and judges jobs by
    primary key: no statement of a lease or a submit scans ``jobs``; whether a generation is
    done is one range of the (run_id, generation, state) index, and whether any lease has
    expired one probe of the (state, lease_deadline) index."""
    from ens3.coordinator.store.jobqueue import _EXPIRED, _LEASE, _OPEN_JOB, _PENDING

    statements = [
        (_PENDING.format(target="+target", run="AND run_id = ?"), ("sim", 1, 64)),
        (_LEASE.format(marks="?, ?"), ("w", 1.0, 1, 2)),
        ("SELECT id, state FROM jobs WHERE id IN (?, ?)", (1, 2)),
        ("UPDATE jobs SET state = 'done' WHERE id = ?", (1,)),
        (_OPEN_JOB, (1, 0)),
        (_EXPIRED, (1.0,)),
    ]
    with closing(sqlite3.connect(fresh_db)) as con:
        for sql, args in statements:
            plan = [row[3] for row in con.execute("EXPLAIN QUERY PLAN " + sql, args)]
            assert all(step.startswith("SEARCH") for step in plan), (sql, plan)
            assert not any("TEMP B-TREE" in step for step in plan), (sql, plan)
        first = [row[3] for row in con.execute("EXPLAIN QUERY PLAN " + statements[0][0],
                                                statements[0][1])]
        done = [row[3] for row in con.execute("EXPLAIN QUERY PLAN " + _OPEN_JOB, (1, 0))]
        expired = [row[3] for row in con.execute("EXPLAIN QUERY PLAN " + _EXPIRED, (1.0,))]
    assert "ix_jobs_state_deadline" in expired[0], expired
    assert "ix_jobs_run_state" in first[0], first
    assert "ix_jobs_run_generation_state (run_id=? AND generation=? AND state=?)" in done[0], done


# ---- one transaction per burst (Store.batch) ----------------------------------------------------


def test_a_batch_commits_once_at_its_end_and_sees_its_own_writes(fresh_db: Path) -> None:
    """Inside ``batch`` every call is part of one transaction: the batch's reads see its own
    leases at once, another connection sees none of them until the batch ends, then all."""
    with Store.open(fresh_db) as store:
        run = store.create_run("test", {}, 1, "v0", {})
        start_initial(store, run, size=3, episodes=2)  # 6 pending jobs
        with Store.open(fresh_db, readonly=True) as reader:
            with store.batch():
                assert len(store.lease("w1", {"sim"}, 2, 60.0, 0.0, run)) == 2
                assert len(store.lease("w2", {"sim"}, 2, 60.0, 0.0, run)) == 2
                assert store.pending(run) == 2  # the batch's own writes
                assert reader.pending(run) == 6  # nothing committed yet
            assert reader.pending(run) == 2


def test_a_batch_that_raises_leaves_nothing(store: Store, run: int) -> None:
    """An exception out of a batch rolls back every call made in it."""
    start_initial(store, run, size=3, episodes=2)
    with pytest.raises(RuntimeError), store.batch():
        jobs = store.lease("w", {"sim"}, 6, 60.0, 0.0, run)
        store.submit_many([(j.id, "w", OK) for j in jobs], 1.0)
        raise RuntimeError("the burst failed")
    assert store.pending(run) == 6 and count(store, "evaluations") == 0


def test_a_failing_call_inside_a_batch_undoes_only_itself(store: Store, run: int) -> None:
    """Each call inside a batch stands or falls alone (a savepoint): a call that raises half-way
    leaves no row, and the batch's other calls are committed."""
    start_initial(store, run, size=3, episodes=2)
    with store.engine.begin() as conn:  # the evaluations of jobs 1 and 2 cannot be written
        conn.execute(text("CREATE TRIGGER boom BEFORE INSERT ON evaluations "
                          "WHEN NEW.job_id <= 2 BEGIN SELECT RAISE(ABORT, 'injected'); END"))
    with store.batch():
        leased = store.lease("w", {"sim"}, 4, 60.0, 0.0, run)
        assert [j.id for j in leased] == [1, 2, 3, 4]
        with pytest.raises(sqlite3.IntegrityError, match="injected"):
            store.submit_many([(j.id, "w", OK) for j in leased[:2]], 1.0)  # marked done first
        assert store.submit_many([(j.id, "w", OK) for j in leased[2:]], 1.0) == [
            SubmitOutcome.ACCEPTED] * 2
    counts = store.job_counts(run)
    assert counts == {"pending": 2, "leased": 2, "done": 2, "quarantined": 0}, counts
    assert count(store, "evaluations") == 2


def test_batches_of_two_threads_are_two_transactions(fresh_db: Path) -> None:
    """A campaign serves its runs from threads sharing one store: each thread's batch is its
    own transaction, and a call in one thread never lands in another thread's batch."""
    with Store.open(fresh_db) as store:
        runs = [store.create_run(f"r{i}", {}, i, "v0", {}) for i in range(2)]
        for r in runs:
            start_initial(store, r, size=3, episodes=2)

        def drive(r: int) -> None:
            for _ in range(6):
                with store.batch():
                    jobs = store.lease(f"w{r}", {"sim"}, 1, 60.0, 0.0, r)
                    store.submit_many([(j.id, f"w{r}", OK) for j in jobs], 1.0)

        errors = in_threads(drive, runs)
        assert not errors, errors
        assert [store.job_counts(r)["done"] for r in runs] == [6, 6]


def test_a_full_disk_in_the_plain_sql_hot_path_is_a_storage_fault(store: Store, run: int) -> None:
    """Leases and submits run as plain SQL under SQLAlchemy: a full disk there is still a
    StorageFault (one line, exit 2 at the CLI) and rolls the whole batch back."""
    from ens3.coordinator.store.database import StorageFault

    start_initial(store, run, size=50, episodes=20)  # 1000 jobs
    leased = store.lease("w", {"sim"}, 1000, 60.0, 0.0, run)
    with store.engine.connect() as conn:  # the pool's one connection: no page more may be added
        pages = conn.exec_driver_sql("PRAGMA page_count").scalar_one()
        conn.exec_driver_sql(f"PRAGMA max_page_count = {pages}")
    with pytest.raises(StorageFault, match="disk is full"), store.batch():
        store.submit_many([(j.id, "w", OK) for j in leased], 1.0)
    with store.engine.connect() as conn:
        conn.exec_driver_sql("PRAGMA max_page_count = 1073741823")
    assert count(store, "evaluations") == 0 and store.job_counts(run)["leased"] == 1000


_OPS = st.lists(st.tuples(
    st.sampled_from(["lease", "submit", "fail", "reap", "release", "discard", "new", "raise"]),
    st.integers(0, 1), st.integers(1, 5), st.booleans()), max_size=25)


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])  # a fresh copy per input
@given(ops=_OPS)
def test_pending_counts_kept_by_the_store_are_always_what_a_count_says(
        fresh_db: Path, ops: list[tuple[str, int, int, bool]]) -> None:
    """The writing store keeps each run's pending count without a COUNT (pendingcount): after
    any sequence of leases, submits (late ones too), failures, reaps, releases, discards, new
    jobs and batches that roll back — inside a batch and out — it equals a COUNT of the file."""
    path = fresh_db.with_name(f"p{abs(hash(tuple(ops)))}.sqlite")
    shutil.copy(fresh_db, path)
    with Store.open(path) as store:
        runs = [store.create_run(f"r{i}", {}, i, "v0", {}) for i in range(2)]
        for r in runs:
            start_initial(store, r, size=4, episodes=3)
        leased: list[int] = []

        def step(op: str, which: int, n: int) -> None:
            r = runs[which]
            if op == "lease":
                leased.extend(j.id for j in store.lease(f"w{which}", {"sim"}, n, 1.0, 0.0, r))
            elif op == "submit" and leased:  # late ones too: their lease may have been reaped
                store.submit_many([(j, "w0", OK) for j in leased[:n]], 2.0)
                del leased[:n]
            elif op == "fail" and leased:
                store.fail(leased[-1], f"w{which}", "boom", 2.0, 10)
            elif op == "reap":
                store.reap_expired(5.0, 10)
            elif op == "release":
                store.release_worker(f"w{which}")
            elif op == "discard":
                store.discard(r, 0, "w0", "a liar")
            elif op == "new":
                store.create_jobs(jobs_for(r, None, [n % 4], episodes=n))  # transfer tests
            elif op == "raise":  # a burst that fails after a lease: rolled back
                store.lease(f"w{which}", {"sim"}, n, 1.0, 0.0, r)
                raise RuntimeError("a burst that fails")

        def check() -> None:
            for r in runs:
                assert store.pending(r) == store.read(jobqueue.pending, r)

        for op, which, n, in_batch in ops:
            try:
                if in_batch:
                    with store.batch():
                        step(op, which, n)
                        check()
                else:
                    step(op, which, n)
            except RuntimeError:
                pass
            check()
