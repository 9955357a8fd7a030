"""The champion chosen through real workers: ``ens3 run --workers 2`` (zenoh on loopback, worker
processes) scores the candidates on its validation worlds like any job and stores the very
choice an inline run of the same seed makes."""

from __future__ import annotations

from pathlib import Path

import pytest

import ens3
from tests.coordinator.test_champion import TINY as CHAMPION_EXPERIMENT
from tests.integration.helpers import ens3 as run_ens3
from tests.integration.helpers import query

pytestmark = pytest.mark.slow


def test_workers_choose_the_champion_an_inline_run_chooses(tmp_path: Path) -> None:
    """Every champion job is evaluated by a worker process (not inline), the stored champion
    and every candidate's successes equal the inline run's, and the run's summary names it."""
    experiment = tmp_path / "tiny.toml"
    experiment.write_text(CHAMPION_EXPERIMENT)
    inline = ens3.run_experiment(experiment, db=tmp_path / "inline.sqlite").db
    workers = tmp_path / "workers.sqlite"
    out = run_ens3("run", str(experiment), "--workers", "2", "--db", str(workers)).stdout
    evaluated_by = query(workers, "SELECT DISTINCT e.worker_id FROM evaluations e JOIN jobs j "
                                  "ON j.id = e.job_id WHERE j.purpose = 'champion'")
    assert evaluated_by and all(w != "inline" for (w,) in evaluated_by)
    with ens3.open_db(inline) as a, ens3.open_db(workers) as b:
        assert b.run().status == "finished"
        assert (b.champion().number, b.champion().scores) == (a.champion().number,
                                                               a.champion().scores)
        assert f"champion: individual {b.champion().number} (" in out
