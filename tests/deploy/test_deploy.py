"""ens3 across real network boundaries: a coordinator (its zenoh router) on one subnet; two
workers, an operator and an attacker holding two stolen worker certificates on another, behind
a router namespace; each in its own Linux network namespace, all on the configs `ens3 deploy
init` makes. Every attack of issue 16 is performed in the one run (the suite stays short).
Root only (CI runs as root); skipped with the reason elsewhere."""

from __future__ import annotations

import contextlib
import json
import shutil
import sqlite3
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from ens3.deployment.plan import init as deployment_init
from ens3.deployment.secrets import write_private
from tests.deploy.netns import Lab, why_not
from tests.ens3cli import COMMAND
from tests.integration.helpers import (
    canonical_lineage,
    ens3,
    generations_done,
    query,
    wait_for,
)

pytestmark = pytest.mark.slow
MANY = "1000"  # the attacked run goes on until the operator ends it (`ens3 set generations`)
RUN = Path(__file__).with_name("run.toml")  # generations long enough to cut a worker off in
ENS3 = COMMAND


@pytest.fixture
def lab() -> Iterator[Lab]:
    reason = why_not()
    if reason:
        pytest.skip(reason)
    if shutil.which("tcpdump") is None:
        pytest.skip("tcpdump is not installed (.ci/run installs it)")
    lab = Lab({"coord": 1}, far={"w1": 11, "w2": 12, "op": 21, "atk": 66})
    yield lab
    lab.close()


COORD = "198.18.0.1"
LEASE_S = 30.0  # DispatchSettings.lease_s, the longest lease: the hoarder waits this out


def deployment(tmp: Path) -> Path:
    """What `ens3 deploy init` writes for the coordinator's address (its CLI is tested in
    tests/cli), with a shorter zenoh link lease (1 s) so a cut link is noticed quickly; two
    stolen worker certificates (mallory, trudy); and a second deployment, whose CA the
    coordinator does not know."""
    root = tmp / "deploy"
    deployment_init(root, [COORD], workers=["w1", "w2", "mallory", "trudy"], operators=["op"])
    for cfg in root.glob("*/**/zenoh.json5"):
        data = json.loads(cfg.read_text())
        data["transport"]["link"]["tx"] = {"lease": 1000, "keep_alive": 4}
        write_private(cfg, json.dumps(data).encode())
    deployment_init(tmp / "foreign", [COORD], workers=["x"])
    return root


def polled(db: Path, sql: str, *params: Any) -> int:
    """A count for a wait: 0 while the file cannot be opened read-only for a moment (a
    WAL database between its writer's connections has no -shm to map)."""
    try:
        return int(query(db, sql, *params)[0][0])
    except sqlite3.OperationalError:
        return 0


def peak_rss_mib(pid: int) -> float:
    """The process's peak resident memory (VmHWM) in MiB."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    raise AssertionError(f"no VmHWM for {pid}")


def last_json(log: Path) -> dict[str, Any]:
    lines = log.read_text().splitlines()
    assert lines, f"{log} is empty"
    try:
        return dict(json.loads(lines[-1]))
    except json.JSONDecodeError:
        raise AssertionError(log.read_text()[-3000:]) from None


@pytest.mark.timeout(420)
def test_a_run_across_a_router_survives_stolen_worker_certificates(lab: Lab,
                                                                  tmp_path: Path) -> None:
    """Over the deploy configs, workers behind a router: the run ends with the `--inline`
    lineage, although
    * no-credential and foreign-CA peers cannot connect, worker credentials cannot `set` or
      serve jobs, while the operator's can `set` and queue a transfer with --zenoh-config
      alone; `coordinator --connect tcp/<router>` is refused;
    * a stolen worker certificate cannot frame another worker (its keys are denied, its name
      in our payload refused), its 1,000 liveliness tokens count as one worker, its 7 MB
      submit flood leaves the coordinator under 500 MiB and status answering, and its
      plausible lies are re-computed, discarded and get it quarantined;
    * another one, leasing as a robot-worker, gets sim jobs for the sim lease only, is benched
      once its lease expired, and lease-and-vanish or errors quarantine no job;
    * a worker whose link is cut loses its leases to pending and rejoins;
    the bridges never carry a genome in clear text; nothing is lost or counted twice."""
    root = deployment(tmp_path)
    db, logs = tmp_path / "run.sqlite", tmp_path
    clear = lab.run("coord", [*ENS3, "coordinator", str(RUN), "--db", str(tmp_path / "x.db"),
                              "--connect", "tcp/198.18.0.254:7447"])
    assert clear.returncode == 2 and "--insecure" in clear.stderr, clear.stderr
    cap = lab.capture(tmp_path / "bridge.pcap", "br1")
    coord = lab.start("coord", [*ENS3, "coordinator", str(RUN), "--db", str(db),
                                "--generations", MANY, "--listen", "tls/0.0.0.0:7447",
                                "--zenoh-config", str(root / "coordinator/zenoh.json5")],
                      logs / "coord.log")
    connect = ["--connect", f"tls/{COORD}:7447"]
    workers = [lab.start(w, [*ENS3, "worker", "--zenoh-config",
                             str(root / f"workers/{w}/zenoh.json5")], logs / f"{w}.log")
               for w in ("w1", "w2")]
    op = ["--zenoh-config", str(root / "operators/op/zenoh.json5")]
    attack = [sys.executable, "-m", "tests.deploy.attacker"]
    w2 = "worker.w2"
    rejoined = "SELECT count(*) FROM evaluations WHERE worker_id = ? AND created_at > ?"
    attackers: dict[str, subprocess.Popen[str]] = {}
    try:
        wait_for(lambda: generations_done(db) >= 1 or coord.poll() is not None, timeout=90)
        assert coord.poll() is None, (logs / "coord.log").read_text()
        transfer = lab.run("op", [*ENS3, "transfer", f"{db}:best", *op])  # robot jobs queued
        assert transfer.returncode == 0, transfer.stderr
        attackers |= {
            "liar": lab.start("atk", [*attack, "liar", str(root / "workers/mallory/zenoh.json5"),
                                      str(root / "operators/op/zenoh.json5")],
                              logs / "liar.log"),
            "hoarder": lab.start("atk", [*attack, "hoarder",
                                         str(root / "workers/trudy/zenoh.json5"), str(LEASE_S)],
                                 logs / "hoarder.log"),
            "strangers": lab.start("atk", [*attack, "nocreds", f"tls/{COORD}:7447",
                                           str(tmp_path / "foreign/workers/x/zenoh.json5")],
                                   logs / "strangers.log"),
            "steer": lab.start("atk", [*ENS3, "set", *connect, "--zenoh-config",
                                       str(root / "workers/mallory/zenoh.json5"),
                                       "generations=99"], logs / "steer.log"),
        }
        leased = "SELECT id FROM jobs WHERE state = 'leased' AND lease_owner = ?"
        # a lease w2 took a moment ago: it is still computing that batch when its link goes
        fresh = leased + " AND lease_deadline > ?"

        def cut_w2() -> set[int]:
            """Cut w2's link while it holds a fresh lease; the held jobs it gives back."""
            # (a lease lasts what the batch should take w2, 3–30 s: "fresh" is over a second left)
            wait_for(lambda: polled(db, fresh.replace("SELECT id", "SELECT count(*)"), w2,
                                    time.time() + 1.0) > 0, timeout=60, every=0.01)
            lab.link("w2", up=False)  # zenoh's lease ends: its token goes, its leases go back
            held = [j for (j,) in query(db, leased, w2)]
            # every job w2 held is given back (its last error names w2) — unless w2's submit of it
            # had reached the coordinator before the cut and was still being written when `held`
            # was read: then w2's evaluation of it is stored (batches take milliseconds now)
            ids = ",".join(map(str, held))
            settled = (f"SELECT j.id FROM jobs j WHERE j.id IN ({ids}) "
                       "AND (j.state != 'leased' OR j.lease_owner != ?) AND (j.last_error LIKE ? "
                       "OR EXISTS (SELECT 1 FROM evaluations e WHERE e.job_id = j.id "
                       "AND e.worker_id = ?))")
            # a job seen settled once counts: given back, it may go to the hoarder next, whose
            # lapsed lease then writes its own name over w2's in last_error
            seen: set[int] = set()
            given_back: set[int] = set()  # seen with w2's name in last_error, for the same reason
            went_back = f"SELECT id FROM jobs WHERE id IN ({ids}) AND last_error LIKE ?"

            def all_settled() -> bool:
                with contextlib.suppress(sqlite3.OperationalError):  # unreadable a moment: polled
                    seen.update(j for (j,) in query(db, settled, w2, f"%{w2}%", w2))
                    given_back.update(j for (j,) in query(db, went_back, f"%{w2}%"))
                return len(seen) == len(held)

            wait_for(all_settled, timeout=60, every=0.2)
            return given_back

        # the cut can fall just after w2 submitted all it held (batches take milliseconds):
        # then nothing was left to give back, and the link is cut again, up to three times
        for _ in range(3):
            given_back = cut_w2()
            if given_back:
                break
            lab.link("w2", up=True)
        assert given_back, "no lease of w2 went back"
        lab.link("w2", up=True)
        back = time.time()
        wait_for(lambda: attackers["liar"].poll() is not None, timeout=180)
        peak = peak_rss_mib(coord.pid)
        wait_for(lambda: polled(db, rejoined, w2, back) > 0 or coord.poll() is not None,
                 timeout=60, every=0.2)
        codes = {name: p.wait(180) for name, p in attackers.items()}
        # the operator ends the run a little after the attacks
        generations = max(generations_done(db) for _ in range(3)) + 6  # 0 if not readable
        operator = lab.run("op", [*ENS3, "set", *op, f"generations={generations}"])
        assert coord.wait(240) == 0, (logs / "coord.log").read_text()[-3000:]
    finally:
        for p in (*attackers.values(), *workers, coord):
            if p.poll() is None:
                p.terminate()
                p.wait(20)
        cap.terminate()
        cap.wait(10)

    liar = last_json(logs / "liar.log")
    print(f"coordinator peak RSS {peak:.0f} MiB; during the flood ({liar['flood_sent']} "
          f"7 MB submits) status answered {liar['status_during_flood']} times, slowest "
          f"{liar['status_slowest_s']} s")
    assert query(db, rejoined, w2, back)[0][0] > 0, "the worker did no job once it was back"
    assert operator.returncode == 0, operator.stderr
    assert codes["steer"] == 2 and "no coordinator answered" in (logs / "steer.log").read_text()
    assert last_json(logs / "strangers.log") == {"tls_no_creds": 0, "tcp": 0, "foreign_ca": 0}

    assert codes["liar"] == 0 and set(liar["status_workers"]) <= {
        "worker.w1", "worker.w2", "worker.mallory", "worker.trudy"}  # identities only
    assert liar["lease_as_victim_key"] == liar["lease_wildcard_key"] == 0  # denied by the ACL
    assert liar["status_as_worker"] == 0  # status is the operators' (issue 35)
    assert liar["error_as_victim_key"] == 0
    assert "not the identity" in liar["lease_victim_name"]
    assert set(liar["workers_with_sybil"]) <= set(liar["status_workers"]) | {"worker.mallory",
                                                                             "worker.trudy"}
    assert liar["flood_sent"] > 10 and liar["status_during_flood"] > 0
    assert liar["lies"] and set(liar["lies"]) == {"accepted"}  # plausible: taken at first …
    assert "quarantined" in liar["lease_after_lies"]  # … then caught
    assert liar["fake_queries"] == 0
    assert peak < 500, f"coordinator peak RSS {peak:.0f} MiB during the flood"

    hoard = last_json(logs / "hoarder.log")
    assert codes["hoarder"] == 0 and hoard["vanished_with"] > 0
    assert all("pending" in e for e in hoard["errors"])  # an error quarantines no job
    assert all("not the identity" in e or "token of a lease of worker.trudy" in e
               for e in hoard["errors_under_made_up_ids"])
    # it vanished with leases three times: from the second it is benched like a lapse (issue
    # 35), so what it leases at once is nothing, or (the bench over) sim jobs only, though it
    # asked as a robot-worker, on a sim job's lease, not a robot's 30 min
    assert hoard["targets"] in ([], ["sim"])
    assert hoard["lease_s"] <= LEASE_S + 5
    if hoard["targets"]:  # it hoarded and let the lease lapse: benched for a lease period
        assert hoard["after_expiry"] == 0
    else:  # benched for vanishing, the bench over by now: one job at a time, no more
        assert hoard["after_expiry"] <= 1

    ref = tmp_path / "ref.sqlite"  # as many generations as the run had when the `set` came
    ens3("run", str(RUN), "--inline", "--db", str(ref), "--generations",
         str(generations_done(db)), timeout=300)
    assert canonical_lineage(db) == canonical_lineage(ref)
    sel = "FROM jobs WHERE purpose = 'selection'"
    jobs, done = query(db, f"SELECT count(*), sum(state = 'done') {sel}")[0]
    evals, distinct = query(db, "SELECT count(*), count(DISTINCT e.job_id) FROM evaluations e "
                                "JOIN jobs j ON j.id = e.job_id WHERE j.purpose = 'selection'")[0]
    assert jobs == done == evals == distinct  # nothing lost, nothing counted twice
    assert query(db, "SELECT count(*) FROM jobs WHERE state = 'quarantined'") == [(0,)]
    stolen = "SELECT count(*) FROM evaluations WHERE worker_id IN ('worker.mallory', " \
             "'worker.trudy')"
    assert query(db, stolen) == [(0,)]
    assert query(db, "SELECT count(*) FROM evaluations WHERE target = 'robot'") == [(0,)]
    assert query(db, "SELECT count(*) FROM traces") == [(0,)]
    assert {w for (w,) in query(db, "SELECT id FROM workers")} <= {
        "worker.w1", "worker.w2", "worker.mallory", "worker.trudy"}  # one row per identity
    log = (logs / "coord.log").read_text()
    assert "worker worker.mallory quarantined" in log and "Traceback" not in log

    pcap = (tmp_path / "bridge.pcap").read_bytes()
    assert len(pcap) > 50_000  # the run's traffic was captured …
    for clear_text in (b"ens3.network/1", b'"synapses"', b'"neurons"', b"worker_id"):
        assert clear_text not in pcap  # … and none of it is readable
