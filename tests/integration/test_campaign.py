"""ens3 campaign end to end: one coordinator process, local workers, real zenoh, one SQLite DB."""

from __future__ import annotations

import contextlib
import hashlib
import json
import signal
import subprocess
from pathlib import Path

import pytest

from tests.campaigndb import build_campaign_db
from tests.integration.helpers import (
    canonical_lineage,
    count,
    ens3,
    free_port,
    generations_done,
    query,
    start,
    stop,
    stranger_answers,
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


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The campaign run undisturbed, one run at a time, every episode inline (no zenoh)."""
    return build_campaign_db(tmp_path_factory.mktemp("campaign-ref") / "ref.sqlite")


@pytest.mark.timeout(480)  # several processes; a loaded machine can make them slow
def test_killed_campaign_resumed_gives_the_uninterrupted_lineages(tmp_path: Path,
                                                                  reference: Path) -> None:
    """SIGKILL of the campaign process (coordinator and its workers) mid-way, then --resume:
    every run of every arm (ENS³, NEAT, CMA-ES) ends with the lineage of an uninterrupted
    campaign that ran one run at a time inline — same seed, same lineage, whatever the
    concurrency, the workers and the restarts. A second start without --resume is refused."""
    ref = reference
    killed = tmp_path / "killed.sqlite"
    proc = start("campaign", str(CAMPAIGN), "--db", str(killed), "--workers", "2",
                 log=tmp_path / "killed.log")
    try:
        wait_for(lambda: generations_done(killed) >= 2, timeout=240)
    finally:
        stop(proc, signal.SIGKILL)
    unfinished = query(killed, "SELECT count(*) FROM runs WHERE status != 'finished'")[0][0]
    assert unfinished > 0, "the kill came too late to test anything"
    # pre-registered by the campaign process before its first run: the file's hash and seeds
    (sha, seeds, registered), = query(killed, "SELECT file_sha256, seeds, registered_at FROM "
                                              "campaigns WHERE name = 'tiny-peers'")
    assert sha == hashlib.sha256(CAMPAIGN.read_text().encode()).hexdigest()
    assert json.loads(seeds) == [3]
    assert registered <= query(killed, "SELECT min(created_at) FROM runs")[0][0]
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


def exits_within(proc: subprocess.Popen[str], sig: int, log: Path, bound_s: float = 30) -> int:
    """Signal the campaign process alone (not its workers: it must stop them itself) and wait
    for it; no worker may outlive it. The bound is generous: an upper bound, not a timing."""
    proc.send_signal(sig)
    try:
        rc = proc.wait(bound_s)
    except subprocess.TimeoutExpired:
        stop(proc, signal.SIGKILL)
        raise AssertionError(f"still running {bound_s} s after {sig!r}:\n{log.read_text()}"
                             ) from None
    def left() -> list[str]:  # its process group, zombies aside (they run nothing)
        group = subprocess.run(["ps", "-o", "stat=,pid=,args=", "-g", str(proc.pid)],
                               capture_output=True, text=True).stdout.splitlines()
        return [p for p in group if not p.startswith("Z")]

    # multiprocessing's resource tracker ends on its own once the process is gone
    with contextlib.suppress(AssertionError):
        wait_for(lambda: not left(), timeout=10)
    assert left() == [], "left running after the campaign ended"
    return rc


@pytest.mark.timeout(480)
def test_signalled_campaign_stops_promptly_and_resumes(tmp_path: Path, reference: Path) -> None:
    """SIGTERM as soon as the campaign has made its DB, and SIGINT while its runs go on: each
    time it stops (well within 30 s), stops its local workers, exits 130 as `ens3 run` does,
    says how to go on, and leaves no run 'running'; --resume then ends every run with the
    lineage of the undisturbed campaign."""
    db, log = tmp_path / "c.sqlite", tmp_path / "c.log"
    args = ("campaign", str(CAMPAIGN), "--db", str(db), "--workers", "1")
    proc = start(*args, log=log)
    wait_for(db.exists, timeout=120, every=0.005)
    assert exits_within(proc, signal.SIGTERM, log) == 130, log.read_text()
    assert "go on with" in log.read_text() and "Traceback" not in log.read_text()
    proc = start(*args, "--resume", log=log)
    wait_for(lambda: generations_done(db) >= 2, timeout=240)
    assert exits_within(proc, signal.SIGINT, log) == 130, log.read_text()
    statuses = [s for (s,) in query(db, "SELECT status FROM runs")]
    assert "interrupted" in statuses and "running" not in statuses, statuses
    assert "Traceback" not in log.read_text()
    out = ens3(*args, "--resume", timeout=240)
    assert "all 3 runs finished" in out.stdout
    assert lineages(db) == lineages(reference)


@pytest.mark.timeout(300)
def _endless_campaign(tmp_path: Path) -> Path:
    """One arm of the tiny experiment with far more generations than a test waits for: the
    campaign is still running whenever a check looks at it, however loaded the machine (with
    the tiny campaign's 3, a second process had sometimes started after it finished)."""
    (tmp_path / "tiny.toml").write_text(CAMPAIGN.with_name("tiny.toml").read_text())
    path = tmp_path / "endless.toml"
    path.write_text('name = "endless"\nseeds = [3]\n\n[[arms]]\nname = "ens3"\n'
                    'experiment = "tiny.toml"\noverrides = { generations = 500 }\n')
    return path


def test_campaign_workers_hold_a_per_run_secret(tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    """`ens3 campaign --workers N` gives its local workers a per-run secret, as `ens3 run`
    does: they serve the runs; a peer without the secret (another local user, who cannot read
    this user's secret directory) gets no job and no status on the same port. While it runs,
    a second `ens3 campaign --resume` of its DB is refused (it would drive the same runs)."""
    db, port = tmp_path / "c.sqlite", free_port()
    campaign = _endless_campaign(tmp_path)
    proc = start("campaign", str(campaign), "--db", str(db), "--workers", "1",
                 "--listen", f"tcp/127.0.0.1:{port}", log=tmp_path / "c.log")
    try:
        wait_for(lambda: count(db, "SELECT count(*) FROM jobs") > 0, timeout=120)
        second = ens3("campaign", str(campaign), "--db", str(db), "--resume", check=False)
        monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path / "another-user"))
        answers, leases = stranger_answers(port)
        wait_for(lambda: generations_done(db) >= 2, timeout=120)  # its own workers serve it
    finally:
        stop(proc)
    assert answers == [] and leases == [], (tmp_path / "c.log").read_text()
    # one campaign process per DB: a second one would drive the same runs at the same time
    assert second.returncode == 2 and "in use by another ens3 campaign" in second.stderr
