"""The analysis commands end to end on a real run's DB: output, --json, DB:ID, one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ens3.common.errors import Ens3Error
from ens3.common.network import load_genome
from ens3.coordinator.netref import resolve_network
from ens3.coordinator.store.sqlite import Store
from tests.analysis.images import assert_picture, assert_svg
from tests.analysis.rundb import build_run_db
from tests.ens3cli import ens3_error
from tests.ens3cli import ens3_ok as ens3

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def db(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_run_db(tmp_path_factory.mktemp("cli") / "tiny.sqlite")


def _best(db: Path) -> int:
    with Store.open(db, readonly=True) as store:
        return max(store.members(1, 3), key=lambda m: (m.fitness, -m.number)).number


def test_runs_table_and_json(db: Path) -> None:
    """`ens3 runs`: a header and one line per run; --json the same facts."""
    lines = ens3("runs", db).splitlines()
    assert lines[0].split()[:4] == ["run", "name", "seed", "status"]
    assert lines[1].split()[:6] == ["1", "tiny", "5", "finished", "4", "4"]
    [run] = json.loads(ens3("runs", db, "--json"))
    assert (run["id"], run["seed"], run["completed"]) == (1, 5, 4)


def test_best_defaults_to_last_generation_and_json_parses(db: Path) -> None:
    """`ens3 best`: the last completed generation, best first, --top N rows."""
    out = json.loads(ens3("best", db, "--top", "2", "--json"))
    assert (out["run"], out["generation"]) == (1, 3)
    assert len(out["best"]) == 2 and out["best"][0]["number"] == _best(db)
    assert out["best"][0]["fitness"] >= out["best"][1]["fitness"]
    text = ens3("best", db, "--generation", "1")
    assert text.startswith("run 1 generation 1 (stage 0, world open_arena)")
    assert "generation 7 does not exist" in ens3_error("best", db, "-g", "7")


def test_lineage_json_dot_and_descendants(db: Path) -> None:
    """--json: steps back to a parentless root; --dot: one edge per parent link; forward too."""
    out = json.loads(ens3("lineage", db, "best", "--json"))
    steps = out["steps"]
    assert out["direction"] == "ancestry" and steps[0]["number"] == _best(db)
    assert steps[-1]["parent_number"] is None and steps[-1]["birth_generation"] == 0
    dot = ens3("lineage", db, "best", "--dot")
    assert dot.startswith('digraph "run 1"') and dot.count("->") >= len(steps) - 1
    root = steps[-1]["number"]
    forward = json.loads(ens3("lineage", db, f"1/{root}", "--descendants", "--json"))
    assert forward["steps"][0]["number"] == root
    assert steps[-2]["number"] in {s["number"] for s in forward["steps"]}
    assert "ancestry of" in ens3("lineage", db, "best")


def test_export_writes_the_stored_network(db: Path, tmp_path: Path) -> None:
    """`ens3 export DB best -o f` writes the individual's genome as ens3.network/1."""
    ens3("export", db, "best", "-o", tmp_path / "net.json")
    exported = load_genome(tmp_path / "net.json")
    with Store.open(db, readonly=True) as store:
        stored = store.individual(1, _best(db))
    assert stored is not None and exported.model_dump(exclude_none=True) == stored.genome
    assert exported == resolve_network(f"{db}:best") == resolve_network(f"{db}:1/{_best(db)}")


def test_network_references_and_their_errors(db: Path, tmp_path: Path) -> None:
    """DB:ID, DB:RUN/ID, DB:best resolve; an unknown individual, a non-DB, a bare DB refuse."""
    assert resolve_network(f"{db}:0").synapses == []  # an initial, empty network
    with pytest.raises(Ens3Error, match="run 1 has no individual 999"):
        resolve_network(f"{db}:999")
    other = tmp_path / "notes.json"
    other.write_text("{}")
    with pytest.raises(Ens3Error, match="not an SQLite database"):
        resolve_network(f"{other}:1")
    with pytest.raises(Ens3Error, match="is a run database; name an individual"):
        resolve_network(str(db))


def test_edit_then_plot_the_result(db: Path, tmp_path: Path) -> None:
    """`ens3 edit DB:best --add … -o f` writes a valid file; `plot net` draws it (PNG, SVG)."""
    net = resolve_network(f"{db}:best")
    out = tmp_path / "edited.json"
    present = {(x.source, x.target) for x in net.synapses}
    source, target = next((s, t) for t in (8, 9) for s in range(10) if (s, t) not in present)
    ens3("edit", f"{db}:best", "--add", f"{source}->{target}=1.5", "-o", out)
    edited = load_genome(out)
    assert len(edited.synapses) == len(net.synapses) + 1
    missing = ens3_error("edit", out, "--delete", "7->8", "--delete", "7->9", "-o", out)
    assert "synapse 7->" in missing and "does not exist" in missing
    ens3("plot", "net", out, "--weights", "-o", tmp_path / "net.png")
    assert_picture(tmp_path / "net.png", (6.16, 4.4))
    ens3("plot", "net", out, "-o", tmp_path / "net.svg")
    assert_svg(tmp_path / "net.svg")


def test_lesion_json_and_unknown_synapse(db: Path) -> None:
    """`ens3 lesion --json` parses: the intact score and one row per lesion; a synapse the
    network lacks (--synapse) is a clear error."""
    args = ("lesion", f"{db}:best", "--world", "simple", "--episodes", "2", "--steps", "40")
    out = json.loads(ens3(*args, "--json"))
    net = resolve_network(f"{db}:best")
    loops = sum(s.source == s.target for s in net.synapses)
    assert len(out["lesions"]) == len(net.synapses) - loops + 3 * loops
    assert set(out["intact"]) == {"fitness", "episodes", "bumped"}
    assert "fitness" in ens3(*args)
    assert "synapse 7->7 does not exist" in ens3_error(*args, "--synapse", "7->7")


def test_plot_run_and_paths(db: Path, tmp_path: Path) -> None:
    """`plot run` draws the run (fig. 3); `plot paths` several episodes (fig. 7)."""
    ens3("plot", "run", db, "-o", tmp_path / "run.png")
    assert_picture(tmp_path / "run.png", (7.0, 6.4))
    ens3("plot", "paths", f"{db}:best", "--world", "simple", "--episodes", "2", "--steps", "50",
         "-o", tmp_path / "paths.png")
    assert (tmp_path / "paths.png").stat().st_size > 10_000
    assert "unknown picture format" in ens3_error("plot", "run", db, "-o", tmp_path / "r.txt")


def test_replay_activity(db: Path, tmp_path: Path) -> None:
    """`ens3 replay … --activity a.png` also writes the activity picture."""
    ens3("replay", f"{db}:best", "--world", "simple", "--steps", "40", "-o", tmp_path / "p.png",
         "--activity", tmp_path / "a.png")
    assert_picture(tmp_path / "a.png", (7.6, 6.4))


def test_real_entry_point_prints_one_line_and_exits_2(db: Path) -> None:
    """Through the console entry point a bad individual is `ens3: error: …`, exit 2."""
    assert (ens3_error("lineage", db, "4242", process=True)
            == f"{db}: run 1 has no individual 4242")
