"""The store's champions and sealed-suite uses (revision suites_tables): champion jobs are
allowed by the job queue's CHECK, a run chooses once, uses read back in order, and the
revision's downgrade takes it all back out."""

from __future__ import annotations

import sqlite3
from contextlib import closing
from pathlib import Path

import pytest
from alembic import command

from ens3.coordinator.store.database import alembic_config, make_engine, writer
from ens3.coordinator.store.memory import MemoryStore
from ens3.coordinator.store.records import (
    ChampionRecord,
    NewIndividual,
    NewJob,
    NewMember,
    SuiteUse,
)
from ens3.coordinator.store.sqlite import Store

GENOME = {"format": "ens3.network/1", "inputs": 8, "outputs": 2,
          "neurons": [{"id": 8}, {"id": 9}], "synapses": []}


def _run_with_champion_job(store: Store | MemoryStore) -> int:
    run = store.create_run("r", {}, 1, "test", {})
    store.start_generation(run, 0, 0, "w", [NewIndividual(0, GENOME, None, 0, [], 0, 0)],
                           [NewMember(0, "initial")], [])
    store.create_jobs([NewJob(run, None, 0, 20_000, 7, "sim", "champion", {"seed": 7})])
    return run


@pytest.mark.parametrize("kind", ["sqlite", "memory"])
def test_a_run_chooses_once_and_uses_read_back(tmp_path: Path, kind: str) -> None:
    """Both stores: a champion job is queued, the champion reads back, a second choice for the
    run is refused; suite uses come back oldest first, all or of one suite."""
    store: Store | MemoryStore = Store.open(tmp_path / "s.db") if kind == "sqlite" else MemoryStore()
    run = _run_with_champion_job(store)
    assert store.job_counts(run, None, "champion")["pending"] == 1
    assert store.champion(run) is None
    chosen = ChampionRecord(run, 0, 3, 4, {"candidates": [{"number": 0, "successes": [3]}]}, 5.0)
    store.set_champion(chosen)
    assert store.champion(run) == chosen
    with pytest.raises(Exception):  # noqa: B017 - sqlite's IntegrityError or the fake's ValueError
        store.set_champion(chosen)
    uses = [SuiteUse("h2", "b", 2.0, "retest", "n.json", "g", True),
            SuiteUse("h1", "a", 1.0, "retest", "db:best", "g", False)]
    for u in uses:
        store.record_suite_use(u)
    if kind == "sqlite":
        assert store.suite_uses() == [uses[1], uses[0]]
    assert store.suite_uses("h2") == [uses[0]]


def test_downgrade_removes_the_tables_and_the_champion_jobs(tmp_path: Path) -> None:
    """Down to 0003: no champions or suite_uses table, the champion jobs gone and the CHECK
    refusing them again; up again, they are allowed."""
    db = tmp_path / "s.db"
    with Store.open(db) as store:
        _run_with_champion_job(store)
    engine = make_engine(db)
    with writer(engine).begin() as conn:
        command.downgrade(alembic_config(conn), "0003")
    engine.dispose()
    with closing(sqlite3.connect(db)) as conn:
        tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        assert not {"champions", "suite_uses"} & tables
        assert conn.execute("SELECT count(*) FROM jobs").fetchone() == (0,)
        with pytest.raises(sqlite3.IntegrityError, match="ck_jobs_purpose"):
            conn.execute("INSERT INTO jobs (run_id, number, episode, seed, target, purpose, "
                         "payload, state, attempts, created_at) "
                         "VALUES (1, 0, 0, 0, 'sim', 'champion', '{}', 'pending', 0, 0)")
        assert conn.execute("PRAGMA integrity_check").fetchone() == ("ok",)
    with Store.open(db) as store:
        store.create_jobs([NewJob(1, None, 0, 20_000, 7, "sim", "champion", {})])
