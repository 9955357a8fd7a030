"""The distributed service end to end: coordinator, zenoh on loopback, worker processes, SQLite."""

from __future__ import annotations

import signal
from pathlib import Path

import pytest

from tests.integration.helpers import (
    PACED,
    TINY,
    canonical_lineage,
    count,
    ens3,
    free_port,
    generations_done,
    query,
    start,
    stop,
    wait_for,
)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One uninterrupted run with 2 workers: the lineage the other tests compare against."""
    db = tmp_path_factory.mktemp("ref") / "ref.sqlite"
    ens3("run", str(TINY), "--workers", "2", "--db", str(db))
    return db


def test_run_with_two_workers_stores_the_whole_lineage(reference: Path) -> None:
    """Every generation is complete, every member's individual exists, every job has one evaluation."""
    assert query(reference, "SELECT status FROM runs") == [("finished",)]
    assert generations_done(reference) == 4
    orphans = query(reference, "SELECT count(*) FROM members m LEFT JOIN individuals i "
                               "ON i.run_id = m.run_id AND i.number = m.number WHERE i.id IS NULL")
    assert orphans == [(0,)]
    jobs = query(reference, "SELECT count(*), sum(state = 'done') FROM jobs")[0]
    evals = query(reference, "SELECT count(*), count(DISTINCT job_id) FROM evaluations")[0]
    assert jobs[0] == jobs[1] == evals[0] == evals[1]
    members = query(reference, "SELECT count(*) FROM members")[0][0]
    assert evals[0] == 2 * members  # two episodes per member and generation
    workers = query(reference, "SELECT count(DISTINCT worker_id) FROM evaluations")[0][0]
    assert workers == 2


def test_same_seed_same_lineage_with_one_and_three_workers(reference: Path, tmp_path: Path) -> None:
    """The lineage depends on the seed only, not on the number of workers."""
    one = tmp_path / "one.sqlite"
    three = tmp_path / "three.sqlite"
    ens3("run", str(TINY), "--workers", "1", "--db", str(one))
    ens3("run", str(TINY), "--workers", "3", "--db", str(three))
    assert canonical_lineage(one) == canonical_lineage(reference)
    assert canonical_lineage(three) == canonical_lineage(reference)


def test_a_phototaxis_run_over_zenoh_takes_its_stages_weights(tmp_path: Path) -> None:
    """The shipped phototaxis weights (facing term, reversing cost) over real workers: every
    result is taken (the lease book's range knows every term) and the run finishes; the last
    stage's jobs carry its search term, the first stage's the run's weights."""
    db = tmp_path / "light.sqlite"
    ens3("run", str(TINY.with_name("tiny_light.toml")), "--workers", "1", "--db", str(db),
         timeout=90)
    assert query(db, "SELECT status FROM runs") == [("finished",)]
    assert generations_done(db) == 3
    rows = query(db, "SELECT j.generation, json_extract(j.payload, '$.task.k8'), "
                     "json_extract(j.payload, '$.task.k5'), max(e.fitness) FROM jobs j "
                     "JOIN evaluations e ON e.job_id = j.id GROUP BY j.generation")
    assert [(g, k8, k5) for g, k8, k5, _ in rows] == [(0, 0.0, 6.0), (1, 0.0, 6.0), (2, 5.0, 6.0)]
    assert max(best for *_, best in rows) > 0  # positive results were refused before


def test_sigkill_of_a_worker_loses_nothing(reference: Path, tmp_path: Path) -> None:
    """A worker killed mid-generation: its leases come back, the run completes, no evaluation twice."""
    db = tmp_path / "k.sqlite"
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    coord = start("coordinator", str(TINY), "--db", str(db), "--listen", endpoint,
                  log=tmp_path / "coord.log")
    victim = start("worker", "--connect", endpoint, "--batch", "4")
    survivor = start("worker", "--connect", endpoint)
    try:
        wait_for(lambda: count(db, "SELECT count(*) FROM evaluations") > 0)
        stop(victim, signal.SIGKILL)
        assert coord.wait(120) == 0, (tmp_path / "coord.log").read_text()
    finally:
        survivor_exit = stop(survivor)
        stop(coord)
    assert survivor_exit == 0  # SIGTERM: a clean exit
    assert canonical_lineage(db) == canonical_lineage(reference)
    dup = query(db, "SELECT count(*) FROM (SELECT job_id FROM evaluations GROUP BY job_id "
                    "HAVING count(*) > 1)")
    assert dup == [(0,)]


def test_sigkill_of_the_coordinator_then_resume(tmp_path: Path) -> None:
    """A coordinator killed mid-run and resumed from its DB ends with the uninterrupted lineage."""
    db, reference = tmp_path / "c.sqlite", tmp_path / "ref.sqlite"
    ens3("run", str(PACED), "--generations", "12", "--inline", "--db", str(reference))
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    workers = start("worker", "--connect", endpoint, "-n", "2")
    try:
        coord = start("coordinator", str(PACED), "--generations", "12", "--db", str(db),
                      "--listen", endpoint)
        wait_for(lambda: generations_done(db) >= 2, timeout=120)
        stop(coord, signal.SIGKILL)
        assert query(db, "SELECT status FROM runs") == [("running",)]
        out = ens3("coordinator", "--resume", str(db), "--listen", endpoint)
        assert "finished" in out.stdout
    finally:
        stop(workers)
    assert canonical_lineage(db) == canonical_lineage(reference)
