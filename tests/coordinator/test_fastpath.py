"""The store's fast path (ens3/coordinator/store/openjobs.py): open jobs held in memory, batches
of calls in one transaction, lease replies spliced from the stored JSON — on real SQLite files."""

from __future__ import annotations

import sqlite3
from contextlib import closing
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sqlalchemy.dialects import sqlite as sqlite_dialect

from ens3.common.messages import LeasedJob, LeaseReply, decode, encode
from ens3.coordinator.dispatch.dispatcher import lease_reply
from ens3.coordinator.store import jobqueue
from ens3.coordinator.store.records import EvaluationResult, NewIndividual, NewJob, NewMember
from ens3.coordinator.store.sqlite import Store

RESULT = EvaluationResult(1.0, 10, False, 0.1)
SPEC = {"genome": {"neurons": [], "synapses": []}, "world": {"name": "w"}, "robot": {},
        "task": {}, "seed": 3, "steps": 10, "start": None, "trace": False}


def start(store: Store, run: int, size: int = 4, episodes: int = 3) -> None:
    inds = [NewIndividual(n, {"id": n}, None, 0, [], 0, 0) for n in range(size)]
    jobs = [NewJob(run, 0, n, e, 10 * n + e, "sim", "selection", {**SPEC, "seed": 10 * n + e})
            for n in range(size) for e in range(episodes)]
    assert store.start_generation(run, 0, 0, "w", inds, [NewMember(n, "initial")
                                                         for n in range(size)], jobs)


def file_pending(db: Path, run: int) -> list[int]:
    with closing(sqlite3.connect(db)) as con:
        return [i for (i,) in con.execute(
            "SELECT id FROM jobs WHERE run_id = ? AND state = 'pending' ORDER BY id", (run,))]


def test_a_reopened_store_leases_what_the_running_one_would(tmp_path: Path) -> None:
    """The open jobs are rebuilt from the file: after leases, results, a failure and a released
    worker, a store opened on a copy of the file counts the same pending jobs and leases the
    same jobs, oldest first, as the store that made those changes."""
    db, copy = tmp_path / "a.sqlite", tmp_path / "copy.sqlite"
    with Store.open(db) as a:
        run = a.create_run("r", {}, 1, "v", {})
        start(a, run)
        first = a.lease("w1", {"sim"}, 5, 30.0, run_id=run)
        a.submit_many([(j.id, "w1", RESULT) for j in first[:3]])
        assert a.fail(first[3].id, "w1", "boom", 0.0, 3) == "pending"
        a.lease("w2", {"sim"}, 2, 30.0, run_id=run)
        assert a.release_worker("w2") == 2
        with closing(sqlite3.connect(db)) as src, closing(sqlite3.connect(copy)) as dst:
            src.backup(dst)
        with Store.open(copy) as b:
            assert b.pending(run) == a.pending(run) == len(file_pending(db, run)) == 8
            from_b = [j.id for j in b.lease("x", {"sim"}, 100, 30.0, run_id=run)]
        from_a = [j.id for j in a.lease("x", {"sim"}, 100, 30.0, run_id=run)]
    assert from_a == from_b == sorted(from_a) and len(from_a) == 8


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(["lease", "submit", "fail", "release", "reap",
                                             "reopen"]), st.integers(0, 6)), max_size=25))
def test_memory_and_file_always_agree(tmp_path_factory: pytest.TempPathFactory,
                                      ops: list[tuple[str, int]]) -> None:
    """Whatever the sequence of leases, results, failures, releases, expiries and reopenings,
    the pending count and the generation's completion the store reads from memory equal the
    file's, and the next lease takes the file's oldest pending job."""
    db = tmp_path_factory.mktemp("p") / "p.sqlite"
    store = Store.open(db)
    run = store.create_run("r", {}, 1, "v", {})
    start(store, run, 3, 2)
    leased: list[int] = []
    pending = file_pending(db, run)
    try:
        for op, k in ops:
            if op == "lease":
                leased += [j.id for j in store.lease(f"w{k % 2}", {"sim"}, k + 1, 30.0, now=0.0,
                                                     run_id=run)]
            elif op == "submit" and leased:
                store.submit_many([(leased.pop(k % len(leased)), "w0", RESULT)])
            elif op == "fail" and leased:
                store.fail(leased.pop(k % len(leased)), "w0", "e", 0.0, 1 + k % 3)
            elif op == "release":
                store.release_worker(f"w{k % 2}", 1 + k % 3)
            elif op == "reap":
                store.reap_expired(100.0, 1 + k % 3)
            elif op == "reopen":
                store.close()
                store = Store.open(db)
            pending = file_pending(db, run)
            assert store.pending(run) == len(pending)
            counts = store.job_counts(run, 0)
            assert store.generation_done(run, 0) == (counts["pending"] + counts["leased"] == 0)
        nxt = store.lease("z", {"sim"}, 1, 30.0, run_id=run)
        assert [j.id for j in nxt] == pending[:1]
    finally:
        store.close()


def test_a_batch_is_one_transaction_and_a_failed_call_in_it_is_undone_alone(tmp_path: Path
                                                                           ) -> None:
    """Inside ``batch()`` nothing is visible to a reader until the batch commits; a call that
    fails inside it changes nothing (a savepoint) while the others are kept; the in-memory
    open jobs agree with the file afterwards."""
    db = tmp_path / "b.sqlite"
    with Store.open(db) as store, Store.open(db, readonly=True) as reader:
        run = store.create_run("r", {}, 1, "v", {})
        start(store, run)
        with store.batch():
            jobs = store.lease("w", {"sim"}, 4, 30.0, run_id=run)
            store.submit_many([(j.id, "w", RESULT) for j in jobs[:2]])
            with pytest.raises(TypeError):
                store.create_jobs([NewJob(run, None, 0, 99, 1, "sim", "transfer",
                                          {"x": object()})])
            assert reader.job_counts(run)["pending"] == 12  # not committed yet
        assert reader.job_counts(run) == {"pending": 8, "leased": 2, "done": 2,
                                          "quarantined": 0}
        assert store.pending(run) == 8 == len(file_pending(db, run))


def test_a_batch_rolled_back_loses_nothing_and_counts_nothing(tmp_path: Path) -> None:
    """An error escaping a batch rolls all of it back: no result stored, no job leased, and the
    store (memory rebuilt from the file) leases the same jobs again."""
    db = tmp_path / "c.sqlite"
    with Store.open(db) as store:
        run = store.create_run("r", {}, 1, "v", {})
        start(store, run)
        with pytest.raises(RuntimeError), store.batch():
            jobs = store.lease("w", {"sim"}, 3, 30.0, run_id=run)
            store.submit_many([(jobs[0].id, "w", RESULT)])
            raise RuntimeError("the coordinator fell over")
        assert store.job_counts(run)["done"] == 0 and store.pending(run) == 12
        again = store.lease("w", {"sim"}, 3, 30.0, run_id=run)
        assert [j.id for j in again] == [j.id for j in jobs]


def test_lease_reply_splices_the_stored_spec_into_the_same_message(tmp_path: Path) -> None:
    """The lease reply built from the stored JSON text decodes to exactly the message the
    pydantic encoding of the same jobs and tokens gives."""
    with Store.open(tmp_path / "d.sqlite") as store:
        run = store.create_run("r", {}, 1, "v", {})
        start(store, run)
        jobs = store.lease("w", {"sim"}, 3, 30.0, now=1.5, run_id=run)
    assert all(j.payload_json for j in jobs)
    tokens = ["a" * 32, "b" * 32, 'c"\\']
    fast = decode(LeaseReply, lease_reply("run/x", jobs, tokens))
    slow = LeaseReply(run="run/x", jobs=[
        LeasedJob(job_id=j.id, deadline=j.deadline, target=j.target, spec=j.payload, token=t)
        for j, t in zip(jobs, tokens, strict=True)])
    assert fast == decode(LeaseReply, encode(slow))


def _plan(store: Store, stmt: object) -> str:
    sql = str(stmt.compile(dialect=sqlite_dialect.dialect(),  # type: ignore[attr-defined]
                           compile_kwargs={"literal_binds": True}))
    with closing(sqlite3.connect(store.path)) as con:
        return " | ".join(r[-1] for r in con.execute(f"EXPLAIN QUERY PLAN {sql}"))


def test_the_fast_paths_queries_use_an_index(tmp_path: Path) -> None:
    """EXPLAIN QUERY PLAN: loading a run's open jobs, reaping expired leases and giving back a
    run's leases search an index of ``jobs``, never scan the table (whose done jobs grow
    without bound in a long run); leasing and marking jobs done find them by primary key,
    never through an index holding every pending job."""
    from sqlalchemy import select, update

    with Store.open(tmp_path / "e.sqlite") as store:
        c = jobqueue.JOBS.c
        load = select(c.id).where(c.run_id == 1, c.state.in_(("pending", "leased")))
        reap = update(jobqueue.JOBS).where(c.state == "leased", c.lease_deadline < 5.0) \
            .values(state="pending")
        give_back = update(jobqueue.JOBS).where(c.state == "leased", c.run_id == 1) \
            .values(state="pending")
        for stmt in (load, reap, give_back):
            plan = _plan(store, stmt)
            assert "USING" in plan and "INDEX" in plan, plan
        with closing(sqlite3.connect(store.path)) as con:
            lease = con.execute(f"EXPLAIN QUERY PLAN {jobqueue.lease_sql(3)}",
                                ("w", 1.0, 1, 2, 3)).fetchall()
            done = con.execute(f"EXPLAIN QUERY PLAN {jobqueue._MARK_DONE}", (1.0, "w", 1)).fetchall()
        for plan in (lease, done):  # by id: not a range of pending or leased jobs
            assert "INTEGER PRIMARY KEY" in " | ".join(r[-1] for r in plan), plan


def test_a_batch_belongs_to_its_thread(tmp_path: Path) -> None:
    """A campaign drives runs from several threads over one store: a write from another thread
    while a batch is open is its own transaction (it waits for the batch, and is kept when
    that batch rolls back), never a part of the other thread's batch."""
    import threading

    with Store.open(tmp_path / "f.sqlite") as store:
        run = store.create_run("r", {}, 1, "v", {})
        start(store, run)
        in_batch, other_called = threading.Event(), threading.Event()
        made: list[int] = []

        def other() -> None:
            in_batch.wait()
            other_called.set()
            made.append(store.create_run("other", {}, 2, "v", {}))

        t = threading.Thread(target=other)
        t.start()
        with pytest.raises(RuntimeError), store.batch():
            store.lease("w", {"sim"}, 2, 30.0, run_id=run)
            in_batch.set()
            other_called.wait()
            threading.Event().wait(0.2)  # let the other thread reach the store (not asserted)
            raise RuntimeError("this batch rolls back")
        t.join()
        assert [r.name for r in store.runs()] == ["r", "other"] and made
        assert store.pending(run) == 12 and store.job_counts(run)["leased"] == 0
