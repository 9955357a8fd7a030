"""The phototaxis recipe with restarts (experiments/phototaxis_restarts.py, docs/phototaxis.md):
run k has seed S + 1000·k; restarts end at the first choice over F's bar, else the best choice
is kept; what the folder already holds is used again; bad flags and files are one line."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from .scripts import EXPERIMENTS, load_script

load_script("phototaxis_select")  # imported by the next as its sibling
restarts = load_script("phototaxis_restarts")
_PATH = EXPERIMENTS / "phototaxis_restarts.py"
_TINY = Path(__file__).resolve().parents[1] / "integration" / "tiny_light.toml"
_CHOICE = ("--choice=--generated 2 --centre 1 --pursuit 1 --gen-episodes 1 --steps 60 --gens 1 "
           "--top 2")


def _c(run: int, score: float) -> object:
    return restarts.Choice(run, restarts.run_seed(7, run), 100 + run, score)


def test_run_k_is_seeded_s_plus_1000_k() -> None:
    """Run 0 is the experiment at the seed asked for; each restart is 1000 further on."""
    assert [restarts.run_seed(7, k) for k in range(3)] == [7, 1007, 2007]


def test_restarts_end_at_the_first_choice_over_the_bar() -> None:
    """The first choice at or over the bar is the champion, even if a later one scores more;
    with none over it, none is picked (another run is due)."""
    choices = [_c(0, 0.90), _c(1, 0.95), _c(2, 0.99)]
    assert restarts.pick(choices, 0.95).run == 1
    assert restarts.pick(choices[:1], 0.95) is None


def test_with_none_over_the_bar_the_best_is_kept_the_earliest_on_a_tie() -> None:
    """After the last run, the highest score wins, and of equal scores the earliest run."""
    assert restarts.best([_c(0, 0.80), _c(1, 0.90), _c(2, 0.85)]).run == 1
    assert restarts.best([_c(0, 0.90), _c(1, 0.90)]).run == 0


def _run(tmp_path: Path, *flags: str, seed: str = "3") -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(_PATH), str(_TINY), "--seed", seed, "--dir",
                           str(tmp_path), "-o", str(tmp_path / "net.json"), *flags],
                          capture_output=True, text=True, timeout=300)


def _seed_in(db: Path) -> tuple[int, str]:
    con = sqlite3.connect(db)
    try:
        return con.execute("SELECT seed, status FROM runs").fetchone()
    finally:
        con.close()


@pytest.mark.slow
def test_real_runs_stop_at_the_bar_then_go_on_from_what_is_there(tmp_path: Path) -> None:
    """Real `ens3 run`s on SQLite files: at bar 0 the first run's choice is the champion and no
    second run is made; asked again with a bar no choice reaches, run 0 is used as it is (no
    episode simulated again), run 1 is made with seed S + 1000, and the champion is the best of
    the two, its genome written to -o with a summary beside it."""
    first = _run(tmp_path, "--runs", "2", "--bar", "0", _CHOICE)
    assert first.returncode == 0, first.stderr
    assert _seed_in(tmp_path / "seed3_run0.sqlite") == (3, "finished")
    assert not (tmp_path / "seed3_run1.sqlite").exists()
    assert (tmp_path / "net.json").read_text() == (tmp_path / "seed3_run0.json").read_text()
    scored = json.loads((tmp_path / "seed3_run0.scores.json").read_text())["kinds"]
    assert scored[-2:] == ["centre", "pursuit"] and len(scored) == 4  # F's three sets of worlds

    again = _run(tmp_path, "--runs", "2", "--bar", "100", _CHOICE)
    assert again.returncode == 0, again.stderr
    before_run1 = again.stdout.split("run 0 (seed 3)")[0]
    assert "run 1 finished" not in before_run1 and "/3 (" not in before_run1  # reused
    assert _seed_in(tmp_path / "seed3_run1.sqlite") == (1003, "finished")
    summary = json.loads((tmp_path / "net.restarts.json").read_text())
    choices = [restarts.Choice(**c) for c in summary["runs"]]
    assert [c.seed for c in choices] == [3, 1003]
    assert restarts.Choice(**summary["chosen"]) == restarts.best(choices)
    chosen = tmp_path / f"seed3_run{summary['chosen']['run']}.json"
    assert (tmp_path / "net.json").read_text() == chosen.read_text()


@pytest.mark.slow
def test_an_unfinished_run_goes_on_from_its_database(tmp_path: Path) -> None:
    """A run left unfinished (its coordinator killed) is resumed with `ens3 run --resume`, not
    started afresh: its members stay as they were and it ends finished."""
    assert _run(tmp_path, "--bar", "0", _CHOICE).returncode == 0
    db = tmp_path / "seed3_run0.sqlite"
    con = sqlite3.connect(db)
    with con:
        con.execute("UPDATE runs SET status = 'interrupted', finished_at = NULL")
    members = con.execute("SELECT generation, number, fitness FROM members ORDER BY 1, 2").fetchall()
    con.close()
    (tmp_path / "seed3_run0.scores.json").unlink()  # so that F runs again on the resumed run
    again = _run(tmp_path, "--bar", "0", _CHOICE)
    assert again.returncode == 0, again.stderr
    assert "run 1 finished" in again.stdout and _seed_in(db) == (3, "finished")
    con = sqlite3.connect(db)
    assert con.execute("SELECT generation, number, fitness FROM members ORDER BY 1, 2").fetchall() \
        == members
    con.close()


@pytest.mark.parametrize(("flags", "message"), [
    (["--dir", "/nonexistent/runs"], "--dir /nonexistent/runs: no such folder"),
    (["--choice=--gens 1"], "--choice='--gens 1': F needs --generated K (generated worlds)"),
    (["--choice=--generated 1 --scores x.json"],
     "--choice='--generated 1 --scores x.json': the files are this script's to name"),
    (["--choice=--generated 1 --output n.json"],
     "--choice='--generated 1 --output n.json': the files are this script's to name"),
    (["--bar", "101"], "argument --bar: 101 is not from 0 to 100 (see --help)"),
])
def test_bad_flags_are_one_line_before_any_run(tmp_path: Path, flags: list[str],
                                               message: str) -> None:
    """A wrong folder, an F that is not the generated-worlds choice, or a bar past 100 %: one
    line naming it, exit 2, and no run started."""
    done = _run(tmp_path, *flags)
    assert done.returncode == 2
    assert done.stderr.strip() == f"phototaxis_restarts.py: error: {message}"
    assert not list(tmp_path.glob("*.sqlite"))


def test_a_file_in_the_way_that_is_no_run_is_named_and_kept(tmp_path: Path) -> None:
    """A run's database name taken by something else: one line, exit 2, the file untouched."""
    (tmp_path / "seed3_run0.sqlite").write_text("notes\n")
    done = _run(tmp_path, _CHOICE)
    assert done.returncode == 2
    assert done.stderr.strip().startswith(
        f"phototaxis_restarts.py: error: {tmp_path / 'seed3_run0.sqlite'}: not a run database")
    assert (tmp_path / "seed3_run0.sqlite").read_text() == "notes\n"
