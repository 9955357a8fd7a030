"""ens3 campaign end to end: one coordinator process, local workers, real zenoh, one SQLite DB."""

from __future__ import annotations

import json
import signal
from pathlib import Path

import pytest

from tests.integration.helpers import (
    canonical_lineage,
    ens3,
    generations_done,
    query,
    start,
    stop,
    wait_for,
)

pytestmark = pytest.mark.slow
CAMPAIGN = Path(__file__).with_name("campaign") / "campaign.toml"


def runs_by_cell(db: Path) -> dict[tuple[str, int], int]:
    out = {}
    for run_id, record in query(db, "SELECT id, experiment FROM runs"):
        tag = json.loads(record)["campaign"]
        out[(tag["arm"], tag["seed"])] = run_id
    return out


def lineages(db: Path) -> dict[tuple[str, int], list[tuple]]:
    return {cell: canonical_lineage(db, run_id) for cell, run_id in runs_by_cell(db).items()}


@pytest.mark.timeout(480)  # several processes; a loaded machine can make them slow
def test_killed_campaign_resumed_gives_the_uninterrupted_lineages(tmp_path: Path) -> None:
    """SIGKILL of the campaign process (coordinator and its workers) mid-way, then --resume:
    every run of every arm (ENS³, NEAT, CMA-ES) ends with the lineage of an uninterrupted
    campaign that ran one run at a time — same seed, same lineage, whatever the concurrency and
    the restarts. A second start without --resume is refused."""
    ref = tmp_path / "ref.sqlite"
    ens3("campaign", str(CAMPAIGN), "--db", str(ref), "--workers", "2", "--concurrent", "1",
         timeout=240)
    killed = tmp_path / "killed.sqlite"
    proc = start("campaign", str(CAMPAIGN), "--db", str(killed), "--workers", "2",
                 log=tmp_path / "killed.log")
    try:
        wait_for(lambda: generations_done(killed) >= 3, timeout=240)
    finally:
        stop(proc, signal.SIGKILL)
    unfinished = query(killed, "SELECT count(*) FROM runs WHERE status != 'finished'")[0][0]
    assert unfinished > 0, "the kill came too late to test anything"
    refused = ens3("campaign", str(CAMPAIGN), "--db", str(killed), check=False)
    assert refused.returncode == 2 and "--resume" in refused.stderr
    out = ens3("campaign", str(CAMPAIGN), "--db", str(killed), "--workers", "2", "--resume",
               timeout=240)
    assert "all 3 runs finished" in out.stdout
    assert query(killed, "SELECT count(*) FROM runs WHERE status = 'finished'") == [(3,)]
    assert set(runs_by_cell(killed)) == {("ens3", 3), ("neat", 3), ("cmaes", 3)}
    assert lineages(killed) == lineages(ref)
    report = tmp_path / "report"
    out = ens3("compare", str(killed), "-o", str(report), "--json", timeout=240)
    summary = json.loads(out.stdout)
    assert list(summary["arms"]) == ["ens3", "neat", "cmaes"]
    assert all(r["generations"] == 3 for r in summary["runs"])
    assert all(r["held_out"] is not None for r in summary["runs"])  # re-tested in "challenging"
    text = (report / "report.md").read_text()
    assert "## Which arm wins on what" in text and "| neat | 1 (1) |" in text
    for png in ("curves.png", "champions.png"):
        assert (report / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bad = ens3("compare", str(tmp_path / "none.sqlite"), "-o", str(report), check=False)
    assert bad.returncode == 2 and bad.stderr.startswith("ens3: error:")
