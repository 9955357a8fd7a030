"""Traces in the store (rev. 0003): kept with an accepted result, never with a dropped one."""

from __future__ import annotations

import sqlite3
from collections.abc import Iterator
from contextlib import closing
from pathlib import Path

import pytest

from ens3.coordinator.store.records import EvaluationResult, NewIndividual, NewJob, SubmitOutcome
from ens3.coordinator.store.sqlite import Store

TRACE = {"format": "ens3.trace/1", "steps": 2, "n_inputs": 8, "neuron_ids": [8, 9],
         "proximity": [[0] * 8, [3] * 8], "outputs": [[0.5, 0.5], [0.4, -0.1]]}


def _result(trace: dict[str, object] | None, fitness: float = 3.0) -> EvaluationResult:
    return EvaluationResult(fitness, 2, False, 0.2, "robot", trace)


@pytest.fixture
def store(tmp_path: Path) -> Iterator[Store]:
    with Store.open(tmp_path / "ens3.db") as s:
        yield s


def _robot_jobs(store: Store, numbers: list[int]) -> tuple[int, list[int]]:
    """A run with individuals ``numbers`` and one robot transfer job each; (run, job ids)."""
    run = store.create_run("t", {}, 1, "v", {})
    genome = {"format": "ens3.network/1", "inputs": 8, "outputs": 2}
    store.start_generation(run, 0, 0, "w", [NewIndividual(n, genome, None, 0, [], 0, 0)
                                            for n in numbers], [], [])
    jobs = store.create_jobs([NewJob(run, None, n, 1000, n, "robot", "transfer", {})
                              for n in numbers])
    return run, jobs


def test_an_accepted_result_keeps_its_trace(store: Store, tmp_path: Path) -> None:
    """The trace lands in ``traces`` under the job's run and individual, with its format."""
    run, (job,) = _robot_jobs(store, [4])
    store.lease("khepera", {"robot"}, 1, 60.0, now=1.0)
    assert store.submit(job, "khepera", _result(TRACE), now=2.0) is SubmitOutcome.ACCEPTED
    assert store.trace(job) == TRACE
    assert store.traces(run, 4) == {job: TRACE}
    with closing(sqlite3.connect(tmp_path / "ens3.db")) as conn:
        rows = conn.execute("SELECT job_id, run_id, number, format FROM traces").fetchall()
    assert rows == [(job, run, 4, "ens3.trace/1")]


def test_a_dropped_result_stores_no_trace(store: Store) -> None:
    """First result wins: a duplicate's or a late worker's trace is not stored (nor for an
    unknown job); a result without a trace stores none."""
    run, (first, second) = _robot_jobs(store, [1, 2])
    store.lease("khepera", {"robot"}, 2, 60.0, now=1.0)
    items = [(first, "khepera", _result(TRACE)), (first, "khepera", _result({"other": 1}, 9.0)),
             (second, "khepera", _result(None)), (999, "khepera", _result({"lost": 1}))]
    outcomes = store.submit_many(items, now=2.0)
    assert [o.value for o in outcomes] == ["accepted", "duplicate", "accepted", "unknown"]
    store.submit(first, "khepera-2", _result({"late": 1}), now=3.0)
    assert store.trace(first) == TRACE
    assert store.trace(second) is None and store.traces(run, 2) == {}


def test_traces_of_an_individual_come_oldest_job_first(store: Store) -> None:
    """``traces(run, number)`` gives every trace of that individual, by job id."""
    run, jobs = _robot_jobs(store, [5])
    more = store.create_jobs([NewJob(run, None, 5, 1001, 9, "robot", "transfer", {})])
    store.lease("khepera", {"robot"}, 2, 60.0, now=1.0)
    for k, job in enumerate(reversed(jobs + more)):
        store.submit(job, "khepera", _result({**TRACE, "steps": k}), now=2.0)
    assert list(store.traces(run, 5)) == sorted(jobs + more)
