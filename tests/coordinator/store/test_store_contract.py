"""The store contract: one suite, run against the SQLite store and the in-memory fake alike.

Every case states a rule of ``ens3.coordinator.store.records.RunStore`` that the ENS³ loop, the dispatchers
or the coordinator rely on; each runs twice (``[sqlite]`` on a real file, ``[memory]``), so the
fake the unit tests use cannot drift from the store the runs use.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from ens3.common.errors import Ens3Error
from ens3.coordinator.store.memory import MemoryStore
from ens3.coordinator.store.records import (
    EvaluationResult,
    FinishedGeneration,
    NewIndividual,
    NewJob,
    NewMember,
    RunStore,
    SubmitOutcome,
)
from ens3.coordinator.store.sqlite import Store

NOW = 1_000_000.0


@pytest.fixture(params=["sqlite", "memory"])
def store(request: pytest.FixtureRequest, fresh_db: Path) -> Iterator[RunStore]:
    """Each case on the in-memory store and on its own copy of the migrated template."""
    if request.param == "memory":
        yield MemoryStore()
        return
    with Store.open(fresh_db) as s:
        yield s


def _ind(n: int, parent: int | None = None, born: int = 0) -> NewIndividual:
    return NewIndividual(n, {"n": n}, parent, born, [] if parent is None else [f"w {n}"], n, 2 * n)


def _job(run: int, g: int | None, n: int, ep: int = 0, target: str = "sim",
         purpose: str = "selection") -> NewJob:
    return NewJob(run, g, n, ep, 100 * n + ep, target, purpose, {"n": n, "ep": ep})


def _result(f: float = 1.0, target: str = "sim") -> EvaluationResult:
    return EvaluationResult(f, 10, False, 0.01, target)


def _generation0(store: RunStore, run: int, size: int = 3, episodes: int = 1) -> None:
    """Generation 0 of ``size`` individuals with ``episodes`` jobs each (0: none)."""
    inds = [_ind(n) for n in range(size)]
    jobs = [_job(run, 0, n, ep) for n in range(size) for ep in range(episodes)]
    assert store.start_generation(run, 0, 0, "w0", inds, [NewMember(n, "initial")
                                                          for n in range(size)], jobs)


@pytest.fixture
def run(store: RunStore) -> int:
    return store.create_run("contract", {"key": "k"}, 42, "v0", {"generations": 3})


def test_a_new_run_is_running_and_reads_back(store: RunStore, run: int) -> None:
    """create_run → status 'running', fields as given; runs() oldest first; no such run →
    Ens3Error; 'finished' stamps finished_at; an unknown status is refused."""
    info = store.run(run)
    assert (info.name, info.seed, info.status, info.params) == ("contract", 42, "running",
                                                                 {"generations": 3})
    assert info.experiment == {"key": "k"} and info.finished_at is None
    second = store.create_run("b", {}, 1, "v0", {})
    assert [r.id for r in store.runs()] == [run, second]
    with pytest.raises(Ens3Error):
        store.run(second + 99)
    store.set_run_status(run, "finished")
    assert store.run(run).status == "finished" and store.run(run).finished_at is not None
    with pytest.raises(ValueError):
        store.set_run_status(run, "sleeping")


def test_params_and_their_changes(store: RunStore, run: int) -> None:
    """set_params replaces the live parameters and appends each change, in order."""
    store.set_params(run, {"generations": 5}, [("generations", 3, 5)], 2)
    store.set_params(run, {"generations": 6}, [("generations", 5, 6)], 4)
    assert store.run(run).params == {"generations": 6}
    assert [(c.key, c.old, c.new, c.generation) for c in store.param_changes(run)] == [
        ("generations", 3, 5, 2), ("generations", 5, 6, 4)]


def test_a_generation_is_created_once_and_closed_with_the_next(store: RunStore, run: int) -> None:
    """start_generation creates individuals, roster and jobs; repeating it changes nothing and
    says False; passing ``finish`` closes the previous generation in the same call."""
    assert store.last_generation(run) is None and store.next_number(run) == 0
    _generation0(store, run)
    assert not store.start_generation(run, 0, 0, "w0", [_ind(9)], [NewMember(9, "initial")],
                                      [_job(run, 0, 9)])
    assert store.next_number(run) == 3 and store.individual(run, 9) is None
    assert store.job_counts(run, 0)["pending"] == 3
    assert [m.fitness for m in store.members(run, 0)] == [None, None, None]
    finish = FinishedGeneration(0, {"best": 3.0}, {0: 1.0, 1: 3.0, 2: 2.0})
    child = _ind(3, parent=1, born=1)
    assert store.start_generation(run, 1, 1, "w1", [child],
                                  [NewMember(1, "elite"), NewMember(3, "child")], [], finish)
    g0, g1 = store.generation(run, 0), store.last_generation(run)
    assert g0 is not None and g0.completed_at is not None and g0.stats == {"best": 3.0}
    assert g1 is not None and (g1.index, g1.stage, g1.world, g1.completed_at) == (1, 1, "w1", None)
    assert [(m.number, m.fitness, m.role) for m in store.members(run, 0)] == [
        (0, 1.0, "initial"), (1, 3.0, "initial"), (2, 2.0, "initial")]
    assert [(m.number, m.role, m.parent_number) for m in store.members(run, 1)] == [
        (1, "elite", None), (3, "child", 1)]
    assert store.individual(run, 3) == child and store.next_number(run) == 4


def test_finishing_refuses_a_missing_generation_or_a_stranger(store: RunStore, run: int) -> None:
    """Fitness for a non-member, or for a generation that does not exist, is a ValueError."""
    _generation0(store, run)
    with pytest.raises(ValueError):
        store.finish_generation(run, 0, {}, {0: 1.0, 77: 2.0}, {})
    with pytest.raises(ValueError):
        store.finish_generation(run, 5, {}, {}, {})


def test_lease_oldest_first_by_capability_and_run(store: RunStore, run: int) -> None:
    """lease hands out the oldest pending jobs whose target the worker has, at most max_jobs,
    only of the run asked for, with deadline now + lease_s; leased jobs are not handed twice."""
    other = store.create_run("other", {}, 1, "v0", {})
    _generation0(store, run, 4, 0)
    _generation0(store, other, 1, 0)
    ids = store.create_jobs([_job(other, None, 0), _job(run, None, 1, target="robot"),
                             _job(run, None, 2), _job(run, None, 3)])
    assert store.lease("w", {"sim"}, 0, 30.0, NOW, run) == []
    got = store.lease("w", {"sim"}, 1, 30.0, NOW, run)
    assert [(j.id, j.run_id, j.target, j.deadline) for j in got] == [(ids[2], run, "sim",
                                                                      NOW + 30.0)]
    assert got[0].payload == {"n": 2, "ep": 0}
    assert [j.id for j in store.lease("w", {"sim", "robot"}, 9, 30.0, NOW, run)] == [ids[1],
                                                                                     ids[3]]
    assert [j.id for j in store.lease("w2", {"sim"}, 9, 30.0, NOW)] == [ids[0]]
    assert store.lease("w2", {"sim", "robot"}, 9, 30.0, NOW) == []


def test_first_valid_result_wins(store: RunStore, run: int) -> None:
    """A result is accepted once; the same worker again is DUPLICATE, another worker LATE, an
    unknown job UNKNOWN; a job can be done without ever being leased (an expired lease's
    worker still counts)."""
    _generation0(store, run, 2, 0)
    a, b = store.create_jobs([_job(run, None, 0), _job(run, None, 1)])
    store.lease("w1", {"sim"}, 1, 30.0, NOW, run)
    out = store.submit_many([(a, "w1", _result()), (a, "w1", _result()), (a, "w2", _result()),
                             (999, "w1", _result()), (b, "w2", _result(2.0))], NOW)
    assert out == [SubmitOutcome.ACCEPTED, SubmitOutcome.DUPLICATE, SubmitOutcome.LATE,
                   SubmitOutcome.UNKNOWN, SubmitOutcome.ACCEPTED]
    assert store.submit_many([(a, "w2", _result())], NOW) == [SubmitOutcome.LATE]
    assert store.job_counts(run)["done"] == 2
    assert {(w.id, w.jobs_done) for w in store.workers()} == {("w1", 1), ("w2", 1)}


def test_failures_retry_then_quarantine(store: RunStore, run: int) -> None:
    """Only the lease holder can fail a job; it goes back to pending until it has used up
    max_attempts leases, then it is quarantined, and a late result for it is LATE."""
    _generation0(store, run, 1, 0)
    [j] = store.create_jobs([_job(run, None, 0)])
    assert store.fail(999, "w", "boom", NOW, 2) == "unknown"
    store.lease("w", {"sim"}, 1, 30.0, NOW, run)
    assert store.fail(j, "intruder", "boom", NOW, 2) == "leased"
    assert store.fail(j, "w", "boom", NOW, 2) == "pending"
    store.lease("w", {"sim"}, 1, 30.0, NOW, run)
    assert store.fail(j, "w", "boom", NOW, 2) == "quarantined"
    assert store.fail(j, "w", "boom", NOW, 2) == "quarantined"
    assert store.submit_many([(j, "w", _result())], NOW) == [SubmitOutcome.LATE]
    assert store.job_counts(run) == {"pending": 0, "leased": 0, "done": 0, "quarantined": 1}


def test_leases_come_back(store: RunStore, run: int) -> None:
    """A departed worker's leases, a restarted run's leases and expired leases go back to
    pending (counted); with max_attempts, a job out of attempts is quarantined instead."""
    _generation0(store, run, 4, 0)
    ids = store.create_jobs([_job(run, None, n) for n in range(4)])
    store.lease("a", {"sim"}, 2, 30.0, NOW, run)
    store.lease("b", {"sim"}, 1, 10.0, NOW, run)
    assert store.pending(run) == 1
    assert store.reap_expired(NOW + 5.0, 3) == 0
    assert store.reap_expired(NOW + 20.0, 3) == 1  # b's lease expired
    assert store.release_worker("a", max_attempts=1) == 2  # one lease each: out of attempts
    assert store.job_counts(run) == {"pending": 2, "leased": 0, "done": 0, "quarantined": 2}
    store.lease("c", {"sim"}, 9, 30.0, NOW, run)
    assert store.release_run(run) == 2 and store.pending(run) == 2
    assert store.submit_many([(ids[0], "a", _result())], NOW) == [SubmitOutcome.LATE]


def test_a_generation_is_done_when_its_selection_jobs_are(store: RunStore, run: int) -> None:
    """generation_done ignores transfer jobs; evaluations come back by individual and episode,
    a generation's selection results apart from the transfer tests outside any generation."""
    _generation0(store, run, size=2, episodes=2)
    [t] = store.create_jobs([_job(run, None, 1, 10_000, "robot", "transfer")])
    assert not store.generation_done(run, 0)
    jobs = store.lease("w", {"sim"}, 9, 30.0, NOW, run)
    assert len(jobs) == 4
    items = [(j.id, "w", _result(float(j.payload["n"] * 10 + j.payload["ep"])))
             for j in reversed(jobs)]
    store.submit_many(items, NOW)
    assert store.generation_done(run, 0) and store.pending(run) == 1
    assert store.job_counts(run, 0, "selection")["done"] == 4
    assert store.job_counts(run, None, "transfer")["pending"] == 1
    assert [(e.number, e.episode, e.fitness) for e in store.evaluations(run, 0)] == [
        (0, 0, 0.0), (0, 1, 1.0), (1, 0, 10.0), (1, 1, 11.0)]
    store.lease("r", {"robot"}, 1, 30.0, NOW, run)
    store.submit_many([(t, "r", _result(5.0, "robot"))], NOW)
    assert [(e.number, e.target, e.worker_id) for e in store.evaluations(run, None, "transfer")
            ] == [(1, "robot", "r")]
    assert store.evaluations(run, None) == []


def test_workers_are_recorded(store: RunStore) -> None:
    """touch_worker records a worker's kind and host; workers() lists them by id."""
    store.touch_worker("b", "robot", "pi", NOW)
    store.touch_worker("a", "sim", "box", NOW)
    store.touch_worker("a", "sim", "box2", NOW + 1)
    assert [(w.id, w.kind, w.host, w.jobs_done) for w in store.workers()] == [
        ("a", "sim", "box2", 0), ("b", "robot", "pi", 0)]


def test_a_touch_that_names_no_host_keeps_the_known_one(store: RunStore) -> None:
    """Presence (a liveliness token) names no host: its touch, with host "", keeps the host a
    lease request gave, before or after it — the row does not flip, and a touch that does not
    change it is not a write every time (a campaign's dispatchers each see every token)."""
    store.touch_worker("a", "sim", "box", NOW)
    store.touch_worker("a", "sim", "", NOW + 10)
    store.touch_worker("a", "sim", "", NOW + 20)
    assert [(w.host, w.last_seen) for w in store.workers()] == [("box", NOW + 20)]
    store.touch_worker("b", "sim", "", NOW)
    store.touch_worker("b", "sim", "pi", NOW + 1)
    assert {w.id: w.host for w in store.workers()} == {"a": "box", "b": "pi"}


def test_the_loop_and_the_fake_need_no_sqlalchemy_or_zenoh() -> None:
    """docs/design.md §1: the ENS³ loop never imports SQLAlchemy or zenoh, and neither does the fake
    that stands in for the store in its unit tests (checked in a fresh interpreter)."""
    code = ("import sys, ens3.coordinator.evolution, ens3.coordinator.store.memory;"
            "print(sorted(m for m in ('sqlalchemy', 'zenoh') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=60)
    assert out.stdout.strip() == "[]"
