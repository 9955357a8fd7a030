"""The one run path, ``coordinate(store, runs, transport)``, on real SQLite files with inline
evaluation (the zenoh transport: tests/integration)."""

from __future__ import annotations

import sqlite3
from functools import partial
from pathlib import Path
from typing import Any

import pytest

from ens3.coordinator.dispatch.dispatcher import DispatchSettings
from ens3.coordinator.dispatch.transport import Transport
from ens3.coordinator.runner import coordinate
from ens3.coordinator.runs import Prepared, create_run, prepare
from ens3.coordinator.store.sqlite import Store
from tests.campaigndb import Quiet
from tests.coordinator.test_evolution import lineage

TINY = Path(__file__).resolve().parents[1] / "integration" / "tiny.toml"
INLINE = Transport(inline=True)


def test_several_runs_at_once_have_the_lineages_they_have_alone(fresh_db: Path,
                                                                tmp_path: Path) -> None:
    """Two runs driven two at a time, created when their turn comes (ids in order), both end
    'finished' with the very lineage each has when driven alone."""
    seeds = (5, 6)
    with Store.open(fresh_db) as store:
        runs = [partial(create_run, store, prepare(TINY, s)) for s in seeds]
        coordinate(store, runs, INLINE, concurrent=2, watch=Quiet())
        assert [(r.id, r.seed, r.status) for r in store.runs()] == [
            (1, 5, "finished"), (2, 6, "finished")]
        together = [lineage(store, r) for r in (1, 2)]
    for seed, expected in zip(seeds, together, strict=True):
        with Store.open(tmp_path / f"alone{seed}.sqlite") as alone:
            run_id = create_run(alone, prepare(TINY, seed))
            coordinate(alone, run_id, INLINE, watch=Quiet())  # one run: its id alone
            assert lineage(alone, run_id) == expected


class FailsAtFirstGeneration(Quiet):
    def generation(self, coord: Any, report: Any) -> None:
        raise RuntimeError(f"display broke in run {coord.run_id}")


def test_a_failing_run_stops_the_others_and_none_is_left_running(fresh_db: Path) -> None:
    """The first run that fails stops the others; its error propagates and every run it
    drove is left 'interrupted' (resumable), none 'running'."""
    with Store.open(fresh_db) as store:
        runs = [create_run(store, prepare(TINY, s)) for s in (5, 6)]
        with pytest.raises(RuntimeError, match="display broke"):
            coordinate(store, runs, INLINE, concurrent=2, watch=FailsAtFirstGeneration())
        assert [r.status for r in store.runs()] == ["interrupted", "interrupted"]


def test_the_runs_of_one_zenoh_link_share_one_probation_ledger(fresh_db: Path) -> None:
    """Every dispatcher a ``ZenohLink`` makes (a campaign's runs) counts an identity's
    confirmed results in one ledger: a worker serves its probation once per coordinator
    process, not once per run (40 runs re-computed every result of 64 workers)."""
    from types import SimpleNamespace

    from ens3.coordinator.dispatch.transport import ZenohLink
    from ens3.coordinator.local import run_jobs
    from ens3.deployment.zenoh_config import make_config, open_session
    from ens3.worker.pool import loopback_endpoint

    session = open_session(make_config(listen=[loopback_endpoint()]))
    with Store.open(fresh_db) as store:
        link = ZenohLink(session, "here", run_jobs)
        coords = [SimpleNamespace(store=store, run_id=store.create_run(f"r{k}", {}, k, "v", {}),
                                  key=f"run{k}", status=dict, control=None) for k in range(2)]
        a, b = (link.dispatcher(c, DispatchSettings(), None) for c in coords)  # type: ignore[arg-type]
        try:
            assert a.verifier is not None and b.verifier is not None
            a.verifier.held["worker.x"] += 5
            assert b.verifier.held["worker.x"] == 5
        finally:
            a.close()
            b.close()
    session.close()


def test_a_stage_of_several_worlds_is_stored_with_its_run_and_run_in_turn(
        fresh_db: Path, tmp_path: Path) -> None:
    """A stage naming several worlds: the run's record holds every world of the stage (a
    one-world experiment is stored as before, without them), the record read back gives the
    same stage worlds, and episode k of every stored selection job carries world k mod n."""
    exp = tmp_path / "two.toml"
    exp.write_text(TINY.read_text().replace('world = "open_arena"',
                                            'worlds = ["open_arena", "simple"]'))
    prepared = prepare(exp)
    assert [[w["name"] for w in ws] for ws in prepared.stage_worlds] == [
        ["open_arena", "simple"], ["simple"]]
    assert "stage_worlds" not in prepare(TINY).record("k")
    with Store.open(fresh_db) as store:
        run_id = create_run(store, prepared)
        assert Prepared.from_record(store.run(run_id).experiment).stage_worlds == \
            prepared.stage_worlds
        coordinate(store, run_id, INLINE, watch=Quiet())
        con = sqlite3.connect(fresh_db)
        rows = con.execute("SELECT generation, episode, json_extract(payload, '$.world.name') "
                           "FROM jobs WHERE purpose = 'selection'").fetchall()
    assert {g for g, _e, _w in rows} == {0, 1, 2, 3}
    for g, e, name in rows:
        assert name == ("simple" if g >= 2 else ("open_arena", "simple")[e % 2]), (g, e, name)


class Recorder(Quiet):
    """A watch that writes down which hooks it saw, in order."""

    def __init__(self) -> None:
        self.seen: list[str] = []

    def run_started(self, run: Any, where: str | None) -> None:
        self.seen.append(f"start {run.run_id} {where}")

    def generation(self, coord: Any, report: Any) -> None:
        self.seen.append(f"gen {report.generation}")

    def run_done(self, coord: Any) -> None:
        self.seen.append(f"done {coord.run_id}")

    def close(self) -> None:
        self.seen.append("close")


def test_every_watch_of_a_list_sees_every_hook_in_order(fresh_db: Path) -> None:
    """Watches side by side (neat-python's ReporterSet): each of them sees the run start (inline:
    no endpoint), each generation, its end and the close, in that order."""
    watches = [Recorder(), Recorder()]
    with Store.open(fresh_db) as store:
        run_id = create_run(store, prepare(TINY, 5))
        coordinate(store, run_id, INLINE, watch=watches)
        generations = int(store.run(run_id).params["generations"])
    expected = [f"start {run_id} None", *(f"gen {g}" for g in range(generations)),
                f"done {run_id}", "close"]
    assert [w.seen for w in watches] == [expected, expected]
