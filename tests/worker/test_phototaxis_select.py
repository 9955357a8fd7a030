"""Which candidates the phototaxis champion's choice scores (experiments/phototaxis_select.py,
docs/phototaxis.md): the best members of each generation of one window, or of several."""

from __future__ import annotations

import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from .scripts import EXPERIMENTS, load_script

select = load_script("phototaxis_select")
_PATH = EXPERIMENTS / "phototaxis_select.py"


@pytest.fixture
def db() -> sqlite3.Connection:
    """Ten generations of three members: member number 10·g + k has fitness k, so the best of
    generation g is 10·g + 2; individual 7 is an elite that survives from generation 0 to 9."""
    con = sqlite3.connect(":memory:")
    con.execute("CREATE TABLE members (generation INTEGER, number INTEGER, fitness REAL)")
    for g in range(10):
        con.executemany("INSERT INTO members VALUES (?, ?, ?)",
                        [(g, 10 * g + k, float(k)) for k in range(2)] + [(g, 7, 5.0)])
    con.execute("INSERT INTO members VALUES (9, 99, NULL)")  # not evaluated: never a candidate
    return con


def test_one_window_takes_the_best_of_each_of_its_generations(db: sqlite3.Connection) -> None:
    """A window of `gens` generations ending at `last` gives the `top` best members of each,
    each individual once, in generation order; an unevaluated member is never a candidate."""
    assert select.candidates(db, [9], 2, 2) == [7, 81, 91]
    assert 99 not in select.candidates(db, [9], 10, 3)


def test_several_windows_give_the_union_the_earlier_first(db: sqlite3.Connection) -> None:
    """`--last 3 9`: the candidates of the window ending at 3, then those ending at 9 that are
    not already in (the first wins a tie in the choice); a window reaching before generation 0
    starts at 0."""
    assert select.candidates(db, [3, 9], 2, 2) == [7, 21, 31, 81, 91]
    assert select.candidates(db, [1], 5, 2) == [7, 1, 11]


def test_a_window_with_no_member_is_said_in_one_line(tmp_path: Path) -> None:
    """Windows past the run's end give one line naming every window, exit 2, nothing written."""
    run = tmp_path / "run.sqlite"
    con = sqlite3.connect(run)
    con.execute("CREATE TABLE members (generation INTEGER, number INTEGER, fitness REAL)")
    con.execute("INSERT INTO members VALUES (0, 1, 1.0)")
    con.commit()
    con.close()
    done = subprocess.run([sys.executable, str(_PATH), str(run), "-o", str(tmp_path / "n.json"),
                           "--last", "20", "30", "--gens", "5"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip() == (f"phototaxis_select.py: error: {run}: no evaluated member "
                                   "in generations 16–20, 26–30")
    assert not (tmp_path / "n.json").exists()
