"""``ens3 retest NET SUITE`` (ens3/analysis/retest.py, ens3/cli/suite_commands.py): per world the
successes with a Wilson 95 % interval, the suite's verdict against its bar, the deadline
judged on real episodes, and every use of a sealed suite recorded in a run DB."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import pytest

from ens3.analysis.retest import network_hash, wilson
from ens3.common.network import load_genome
from ens3.common.suite import load_suite, suite_hash
from ens3.coordinator.store.sqlite import Store
from tests.ens3cli import ROOT, ens3_error, ens3_ok

CHAMPION = ROOT / "experiments" / "phototaxis_champion.json"
# The shipped champion reaches this lamp, 1.1 m ahead of a fixed start, at 19.5-20.1 s in
# every episode and stays (measured with ens3.worker.behaviour on seeds 5/0-5).
LATE = """name = "far lamp"
arena = { width = 1400, height = 600 }
lights = [ { position = [1250, 300] } ]
starts = [ { pose = [150, 300, 0] } ]
"""
OPEN = """name = "open"
arena = { width = 1000, height = 1000 }
start_region = { x = [100, 900], y = [100, 900] }
"""


def _suite(folder: Path, deadline_s: float, *, sealed: bool = False) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "late.toml").write_text(LATE)
    path = folder / f"late_{deadline_s:g}.toml"
    path.write_text(("sealed = true\n" if sealed else "")
                    + f'name = "late"\nworlds = ["late.toml"]\nepisodes = 6\nsteps = 400\n'
                    f'seed = 5\nbar = 0.5\n[criterion]\nkind = "reach_and_stay"\n'
                    f"deadline_s = {deadline_s}\n")
    return path


def test_the_deadline_decides_the_verdict_on_real_episodes(tmp_path: Path) -> None:
    """``--json``: the last line is one object with per-world counts and Wilson intervals. The
    lamp reached at ~20 s and held: every episode passes with a 30 s deadline, none with 10 s,
    so the suite's verdict turns."""
    in_time = json.loads(ens3_ok("retest", CHAMPION, _suite(tmp_path, 30), "--json")
                         .splitlines()[-1])
    late = json.loads(ens3_ok("retest", CHAMPION, _suite(tmp_path, 10), "--json")
                      .splitlines()[-1])
    assert in_time["passed"] and not late["passed"]
    [w30], [w10] = in_time["worlds"], late["worlds"]
    assert (w30["successes"], w30["episodes"], w30["passed"]) == (6, 6, True)
    assert (w10["successes"], w10["episodes"], w10["passed"]) == (0, 6, False)
    assert (w30["low"], w30["high"]) == pytest.approx(wilson(6, 6))
    assert w30["world"] == "late.toml" and in_time["suite"] == "late"


def test_the_table_shows_counts_intervals_and_the_verdict(tmp_path: Path) -> None:
    """Without --json: one row a world (successes, rate, interval, pass/FAIL), then the verdict."""
    out = ens3_ok("retest", CHAMPION, _suite(tmp_path, 10)).splitlines()
    assert out[0].split()[:3] == ["world", "successes", "rate"]
    assert out[1].split() == ["late.toml", "0/6", "0%", "[0%,", "39%]", "FAIL"]
    assert out[-1] == "suite late fails"


@pytest.mark.parametrize(("k", "n"), [(7, 10), (0, 6), (20, 20), (13, 40)])
def test_wilson_interval_is_the_score_interval(k: int, n: int) -> None:
    """The interval is Wilson's score interval at 95 %, (p + z²/2n ± z·√(p(1−p)/n + z²/4n²)) /
    (1 + z²/n) with z = 1.959964, written out here apart from scipy."""
    z, p = 1.959964, k / n
    centre, half = p + z * z / (2 * n), z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    expected = ((centre - half) / (1 + z * z / n), (centre + half) / (1 + z * z / n))
    assert wilson(k, n) == pytest.approx(expected, abs=1e-6)


def test_a_sealed_suite_needs_a_db_and_every_use_is_recorded(tmp_path: Path) -> None:
    """A sealed suite without a DB to record it in is refused before any episode; with
    ``--db`` each use is one row: the suite's hash and name, the command, the network as
    named and its hash, the verdict."""
    suite = _suite(tmp_path, 30, sealed=True)
    assert "a sealed suite: every use is recorded in a run DB; give --db DB" in \
        ens3_error("retest", CHAMPION, suite)
    db = tmp_path / "ledger.sqlite"
    ens3_ok("retest", CHAMPION, suite, "--db", db)
    ens3_ok("retest", CHAMPION, suite, "--db", db, "--json")
    with Store.open(db, readonly=True) as store:
        uses = store.suite_uses()
        assert uses == store.suite_uses(suite_hash(load_suite(suite)))
    assert len(uses) == 2 and uses[0].used_at <= uses[1].used_at
    assert {(u.suite_name, u.command, u.network, u.passed) for u in uses} == \
        {("late", "retest", str(CHAMPION), True)}
    assert uses[0].network_hash == network_hash(load_genome(CHAMPION))
    unsealed = _suite(tmp_path / "open", 30)
    ens3_ok("retest", CHAMPION, unsealed, "--db", db)
    with Store.open(db, readonly=True) as store:
        assert len(store.suite_uses()) == 2  # an unsealed suite's use is not a consultation


def test_a_sealed_suite_on_a_db_network_is_recorded_in_that_db(tmp_path: Path, run_db: Path) -> None:
    """``DB:best`` names the network and the DB the use is recorded in; survive on an
    obstacle network."""
    db = tmp_path / "run.sqlite"
    shutil.copy(run_db, db)
    (tmp_path / "open.toml").write_text(OPEN)
    suite = tmp_path / "s.toml"
    suite.write_text('sealed = true\nname = "open"\nworlds = ["open.toml"]\nepisodes = 3\n'
                     'steps = 50\nseed = 1\nbar = 0.5\n[criterion]\nkind = "survive"\n')
    report = json.loads(ens3_ok("retest", f"{db}:best", suite, "--json").splitlines()[-1])
    assert report["sealed"] and report["worlds"][0]["episodes"] == 3
    with Store.open(db, readonly=True) as store:
        [use] = store.suite_uses()
    assert (use.network, use.passed) == (f"{db}:best", report["passed"])
