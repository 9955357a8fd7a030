"""The workbench's read-only queries, on a real run database (tests/analysis/rundb.py)."""

from __future__ import annotations

from pathlib import Path

from ens3.coordinator.store.sqlite import Store
from ens3.workbench import queries


def test_the_run_page_data_match_the_store(finished_db: tuple[Path, int]) -> None:
    """Curve rows are the completed generations' stats (``after`` skips the ones a page has);
    the population is the last completed generation, best first; the stage change at
    generation 2 and the live change are listed; the stored trace is found."""
    db, job = finished_db
    with Store.open(db, readonly=True) as store:
        data = queries.run_overview(store, 1)
        history = store.history(1)
        members = store.members(1, 3)
    f = data["fields"]
    assert [r[f.index("generation")] for r in data["curve"]] == [0, 1, 2, 3]
    assert [r[f.index("best")] for r in data["curve"]] == [p.stats["best"] for p in history]
    assert [r[f.index("mean_synapses")] for r in data["curve"]] \
        == [p.stats["mean_synapses"] for p in history]
    with Store.open(db, readonly=True) as store:
        assert [r[0] for r in queries.curve(store, 1, after=1)] == [2, 3]
    pop = data["population"]
    assert pop["generation"] == 3
    fitness = [m["fitness"] for m in pop["members"]]
    assert fitness == sorted(fitness, reverse=True)
    assert sorted(m["number"] for m in pop["members"]) == sorted(m.number for m in members)
    assert [(s["generation"], s["stage"], s["world"]) for s in data["stages"]] \
        == [(0, 0, "open_arena"), (2, 1, "simple")]
    assert [(c["key"], c["new"], c["generation"]) for c in data["changes"]] \
        == [("selection.gamma", 2.0, 2)]
    assert [t["job_id"] for t in data["traces"]] == [job]
    assert data["run"]["stages"] == ["open_arena", "simple"]


def test_the_version_moves_with_what_the_page_shows(finished_db: tuple[Path, int],
                                                    tmp_path: Path) -> None:
    """The event stream's change detector: the same file gives the same version; a new
    parameter change gives another one."""
    db = tmp_path / "copy.sqlite"
    db.write_bytes(finished_db[0].read_bytes())
    with Store.open(db, readonly=True) as store:
        first = queries.version(store, 1)
        assert queries.version(store, 1) == first
    with Store.open(db) as store:
        store.set_params(1, store.run(1).params, [("selection.gamma", 2.0, 3.0)], 4)
    with Store.open(db, readonly=True) as store:
        assert queries.version(store, 1) != first
