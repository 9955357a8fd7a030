"""ens3's Python API (ens3/api.py, re-exported by ens3): the documented surface, on the real
simulator, real SQLite files and real runs.

The rules checked: every example of docs/python.md runs and prints what the page shows;
``import ens3`` imports nothing heavy; the CLI's evaluate and replay give the API's numbers;
a run from a file and from a config object is the same lineage, read back through the
read-only database API; bad arguments are one-line Ens3Errors that store nothing.
"""

from __future__ import annotations

import doctest
import hashlib
import json
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

import ens3
from ens3.cli.main import build_app

ROOT = Path(__file__).resolve().parents[1]
CHAMPION = ROOT / "experiments" / "phototaxis_champion.json"
BRAITENBERG = ROOT / "experiments" / "braitenberg.json"
TINY = ROOT / "tests" / "integration" / "tiny.toml"  # 4 generations of 8, 60-step episodes
HEAVY = ("numpy", "numba", "pymunk", "sqlalchemy", "zenoh", "gymnasium", "matplotlib", "typer")


def test_docs_python_md_examples_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """docs/python.md is a doctest: each example runs, in a directory beside experiments/,
    and prints exactly what the page shows (generation lines up to their eval/s rate)."""
    (tmp_path / "experiments").symlink_to(ROOT / "experiments")
    monkeypatch.chdir(tmp_path)
    result = doctest.testfile(str(ROOT / "docs" / "python.md"), module_relative=False,
                              optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 30
    assert result.failed == 0, "docs/python.md: see the doctest report above"


def test_import_ens3_is_cheap() -> None:
    """``import ens3`` (every worker process pays it) loads none of the heavy libraries, and
    ``ens3.api`` none beyond numpy and pydantic: they come with the function that needs them."""
    probe = ("import sys, importlib; importlib.import_module(sys.argv[1]); "
             f"print([m for m in {HEAVY!r} if m in sys.modules])")
    for module, allowed in (("ens3", []), ("ens3.api", ["numpy"])):
        out = subprocess.run([sys.executable, "-c", probe, module], capture_output=True,
                             text=True, check=True).stdout
        assert json.loads(out.replace("'", '"')) == allowed, module


def test_public_names_resolve_and_nothing_else_is_exported() -> None:
    """Every name of ``ens3.__all__`` is there; internals are not reachable as ``ens3.X``."""
    for name in ens3.__all__:
        assert getattr(ens3, name) is not None
    assert {"evaluate", "open_db", "run_experiment", "Genome"} <= set(dir(ens3))
    for private in ("Store", "run_episodes", "Lockstep", "SimBodies"):
        with pytest.raises(AttributeError):
            getattr(ens3, private)


def test_cli_evaluate_and_replay_are_the_api() -> None:
    """``ens3 evaluate --json`` prints the API's numbers exactly (both tasks); ``ens3
    replay --episode k`` is ``ens3.replay(episode=k)``, which is episode k of evaluate."""
    cli = CliRunner()
    app = build_app()
    for net, world in ((CHAMPION, "light_obstacles"), (BRAITENBERG, "challenging")):
        out = cli.invoke(app, ["evaluate", str(net), "--world", world, "--episodes", "3",
                               "--seed", "1", "--json"])
        assert out.exit_code == 0, out.output
        printed = json.loads(out.output)
        got = ens3.evaluate(net, world, episodes=3, seed=1)
        assert [e["fitness"] for e in printed["episodes"]] == [r.fitness for r in got.episodes]
        assert printed["mean_fitness"] == got.mean_fitness
    ep = ens3.replay(BRAITENBERG, "challenging", seed=1, episode=1)
    assert (ep.fitness, ep.steps, ep.bumped) == (got.episodes[1].fitness, 891, True)
    assert ep.trace is not None and len(ep.trace.pose) == 891


def test_costs_and_tasks() -> None:
    """``Evaluation.fitness`` is the coordinator's score (mean minus network cost); an
    explicit task and episode length are used as given."""
    net = ens3.load_network(BRAITENBERG)
    task = ens3.TaskConfig(kind="obstacle", cost_synapse=0.5, cost_neuron=3.0)
    ev = ens3.evaluate(net, "simple", episodes=2, seed=4, task=task, steps=120)
    assert ev.task.steps == 120 and all(r.steps <= 120 for r in ev.episodes)
    assert ev.fitness == task.total_fitness([r.fitness for r in ev.episodes], 0, 12)
    assert ev.fitness == pytest.approx(ev.mean_fitness - 6.0)


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_runs_from_file_and_config_are_one_lineage_read_back(tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]
                                                             ) -> None:
    """An experiment run inline from its file and from the same config built in Python (its
    worlds relative to ``base``) gives the same lineage; the read-only API reads it back
    (runs, best, history, individual, network, lineage) without changing the file."""
    by_file = ens3.run_experiment(TINY, db=tmp_path / "a.sqlite")
    config = ens3.load_experiment(TINY)
    by_config = ens3.run_experiment(config.model_dump(), db=tmp_path / "b.sqlite",
                                    base=TINY.parent)
    assert "gen    3" in capsys.readouterr().out
    before = _sha(by_file.db)
    with by_file.open() as a, by_config.open() as b:
        (run,) = a.runs()
        assert (run.status, run.completed, run.name) == ("finished", 4, "tiny")
        assert [g.stats for g in a.history()] == [g.stats for g in b.history()]
        best = a.best(top=3)
        assert best == b.best(top=3) and len(best) == 3
        assert best[0].fitness >= best[1].fitness >= best[2].fitness
        champion = a.network("best")
        assert champion == b.network(best[0].number) == a.network(f"{run.id}/{best[0].number}")
        assert a.individual("best").number == best[0].number
        line = a.lineage("best")
        assert line[0].number == best[0].number
        assert line[-1].parent_number is None and line[-1].birth_generation == 0
        assert a.lineage(line[-1].number, descendants=True)[0].number == line[-1].number
    assert _sha(by_file.db) == before
    # the stored network is the one ens3's CLI loads from DB:best
    assert ens3.load_network(f"{by_file.db}:best") == champion


def test_resume_needs_an_unfinished_run(tmp_path: Path) -> None:
    """resume_run on a finished run is a one-line error, and the file is left as it was."""
    done = ens3.run_experiment(TINY, db=tmp_path / "t.sqlite", generations=1)
    before = _sha(done.db)
    with pytest.raises(ens3.Ens3Error, match="no unfinished run"):
        ens3.resume_run(done.db)
    assert _sha(done.db) == before


@pytest.mark.parametrize("call, words", [
    (lambda: ens3.evaluate(BRAITENBERG, "nowhere"), "unknown world 'nowhere'"),
    (lambda: ens3.evaluate(BRAITENBERG, "simple", episodes=0), "episodes"),
    (lambda: ens3.evaluate(BRAITENBERG, "simple", seed=-3), "seed"),
    (lambda: ens3.evaluate(BRAITENBERG, "simple", steps=10**9), "steps"),
    (lambda: ens3.evaluate(BRAITENBERG, "simple", task="swim"), "swim"),
    (lambda: ens3.evaluate(BRAITENBERG, "simple", task="phototaxis"), "16"),
    (lambda: ens3.evaluate(BRAITENBERG, "simple", start=("x", 1, 2)), "start"),
    (lambda: ens3.evaluate(BRAITENBERG, "simple", start=(-50.0, 1.0, 0.0)), "world simple"),
    (lambda: ens3.replay(BRAITENBERG, "simple", episode=-1), "episode"),
    (lambda: ens3.load_network("missing.json"), "missing.json"),
    (lambda: ens3.open_db("missing.sqlite"), "missing.sqlite"),
    (lambda: ens3.run_experiment({"name": "x"}), "stages"),
    (lambda: ens3.run_experiment(TINY, generations=0), "generations"),
])
def test_bad_arguments_are_one_line_errors(call: object, words: str, tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """Each bad argument raises Ens3Error with one line naming it, and creates no file."""
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ens3.Ens3Error) as err:
        call()  # type: ignore[operator]
    assert words in str(err.value) and "\n" not in str(err.value)
    assert list(tmp_path.iterdir()) == []
