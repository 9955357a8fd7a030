"""ens3 across real network boundaries: a coordinator (its zenoh router), two workers, an
operator and an attacker, each in its own Linux network namespace on one bridge, all on the
configs `ens3 deploy init` makes. Root only (CI runs as root); skipped with the reason
elsewhere."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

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
GENERATIONS = "30"
RUN = Path(__file__).with_name("run.toml")  # generations long enough to cut a worker off in
ENS3 = COMMAND


@pytest.fixture
def lab() -> Lab:
    reason = why_not()
    if reason:
        pytest.skip(reason)
    if shutil.which("tcpdump") is None:
        pytest.skip("tcpdump is not installed (.ci/run installs it)")
    lab = Lab({"coord": 1, "w1": 11, "w2": 12, "op": 21, "atk": 66})
    yield lab
    lab.close()


def deployment(tmp: Path) -> Path:
    """What `ens3 deploy init` writes for the coordinator's address (its CLI is tested in
    tests/cli), with a shorter zenoh link lease (1 s) so a cut link is noticed quickly; and
    a second deployment, whose CA the coordinator does not know."""
    root = tmp / "deploy"
    deployment_init(root, ["198.18.0.1"], workers=["w1", "w2", "mallory"], operators=["op"])
    for cfg in root.glob("*/**/zenoh.json5"):
        data = json.loads(cfg.read_text())
        data["transport"]["link"]["tx"] = {"lease": 1000, "keep_alive": 4}
        write_private(cfg, json.dumps(data).encode())
    deployment_init(tmp / "foreign", ["198.18.0.1"], workers=["x"])
    return root


def worker_id(lab: Lab, host: str, db: Path) -> str:
    """The id (host-pid-random) of the worker running in ``host``, from its evaluations."""
    pids = subprocess.run(["ip", "netns", "pids", lab.ns[host]], capture_output=True,
                          text=True).stdout.split()
    ids = {w for (w,) in query(db, "SELECT DISTINCT worker_id FROM evaluations")
           if any(f"-{p}-" in w for p in pids)}
    assert len(ids) == 1, ids
    return ids.pop()


def test_a_run_across_namespaces_is_private_authenticated_and_whole(lab: Lab,
                                                                   tmp_path: Path) -> None:
    """Over the deploy configs: the run ends with the `--inline` lineage; no-credential and
    foreign-CA peers cannot connect; worker credentials cannot `set`, submit without the
    lease's token, or serve jobs as a fake coordinator, while the operator's can `set`; a
    worker whose link is cut loses its leases to pending and rejoins when it is back; the
    bridge never carries a genome in clear text; nothing is lost or counted twice."""
    ref = tmp_path / "ref.sqlite"
    ens3("run", str(RUN), "--inline", "--db", str(ref), "--generations", GENERATIONS)
    root = deployment(tmp_path)
    db, logs = tmp_path / "run.sqlite", tmp_path
    cap = lab.capture(tmp_path / "bridge.pcap")
    coord = lab.start("coord", [*ENS3, "coordinator", str(RUN), "--db", str(db),
                                "--generations", GENERATIONS, "--listen", "tls/0.0.0.0:7447",
                                "--zenoh-config", str(root / "coordinator/zenoh.json5")],
                      logs / "coord.log")
    connect = ["--connect", "tls/198.18.0.1:7447"]
    workers = [lab.start(w, [*ENS3, "worker", *connect, "--zenoh-config",
                             str(root / f"workers/{w}/zenoh.json5")], logs / f"{w}.log")
               for w in ("w1", "w2")]
    mallory_cfg = str(root / "workers/mallory/zenoh.json5")
    attack = [sys.executable, "-m", "tests.deploy.attacker"]
    rejoined = "SELECT count(*) FROM evaluations WHERE worker_id = ? AND created_at > ?"
    try:
        wait_for(lambda: generations_done(db) >= 1 or coord.poll() is not None, timeout=90)
        assert coord.poll() is None, (logs / "coord.log").read_text()
        w2 = worker_id(lab, "w2", db)
        leased = "SELECT id FROM jobs WHERE state = 'leased' AND lease_owner = ?"
        wait_for(lambda: bool(query(db, leased, w2)), timeout=60, every=0.01)
        lab.link("w2", up=False)  # zenoh's lease ends: its token goes, its leases go back
        held = [j for (j,) in query(db, leased, w2)]
        attackers = {
            "mallory": lab.start("atk", [*attack, "worker", mallory_cfg, "tls/198.18.0.1:7447",
                                         "3"], logs / "mallory.log"),
            "strangers": lab.start("atk", [*attack, "nocreds", "tls/198.18.0.1:7447",
                                           str(tmp_path / "foreign/workers/x/zenoh.json5")],
                                   logs / "strangers.log"),
            "steer": lab.start("atk", [*ENS3, "set", *connect, "--zenoh-config", mallory_cfg,
                                       "generations=99"], logs / "steer.log"),
            "operator": lab.start("op", [*ENS3, "set", *connect, "--zenoh-config",
                                         str(root / "operators/op/zenoh.json5"),
                                         f"generations={GENERATIONS}"], logs / "operator.log"),
        }
        # every job w2 held is given back (its last error names w2) — unless w2's submit of it
        # had reached the coordinator before the cut and was still being written when `held`
        # was read: then w2's evaluation of it is stored (batches take milliseconds now)
        ids = ",".join(map(str, held))
        settled = (f"SELECT count(*) FROM jobs j WHERE j.id IN ({ids}) "
                   "AND (j.state != 'leased' OR j.lease_owner != ?) AND (j.last_error LIKE ? "
                   "OR EXISTS (SELECT 1 FROM evaluations e WHERE e.job_id = j.id "
                   "AND e.worker_id = ?))")
        wait_for(lambda: query(db, settled, w2, f"%{w2}%", w2)[0][0] == len(held),
                 timeout=60, every=0.2)
        given_back = (f"SELECT count(*) FROM jobs WHERE id IN ({ids}) AND last_error LIKE ?")
        assert query(db, given_back, f"%{w2}%")[0][0] > 0, "no lease of w2 went back"
        lab.link("w2", up=True)
        back = time.time()
        wait_for(lambda: query(db, rejoined, w2, back)[0][0] > 0 or coord.poll() is not None,
                 timeout=60, every=0.2)
        codes = {name: p.wait(90) for name, p in attackers.items()}
        assert coord.wait(180) == 0, (logs / "coord.log").read_text()
    finally:
        for p in (*workers, coord):
            if p.poll() is None:
                p.terminate()
                p.wait(20)
        cap.terminate()
        cap.wait(10)

    assert query(db, rejoined, w2, back)[0][0] > 0, "the worker did no job once it was back"
    assert codes["operator"] == 0, (logs / "operator.log").read_text()
    assert codes["steer"] == 2 and "no coordinator answered" in (logs / "steer.log").read_text()
    strangers = (logs / "strangers.log").read_text().splitlines()[-1]
    assert json.loads(strangers) == {"tls_no_creds": 0, "tcp": 0, "foreign_ca": 0}
    mallory = json.loads((logs / "mallory.log").read_text().splitlines()[-1])
    assert mallory["status_readable"] == 1 and mallory["leased"] == 1
    assert (mallory["no_token"], mallory["made_up_token"], mallory["impossible"]) == (
        "rejected", "rejected", "rejected")
    assert mallory["fake_queries"] == 0

    assert canonical_lineage(db) == canonical_lineage(ref)
    jobs, done = query(db, "SELECT count(*), sum(state = 'done') FROM jobs")[0]
    evals, distinct = query(db, "SELECT count(*), count(DISTINCT job_id) FROM evaluations")[0]
    assert jobs == done == evals == distinct  # nothing lost, nothing counted twice
    assert query(db, "SELECT count(*) FROM evaluations WHERE worker_id = 'mallory'") == [(0,)]

    pcap = (tmp_path / "bridge.pcap").read_bytes()
    assert len(pcap) > 50_000  # the run's traffic was captured …
    for clear in (b"ens3.network/1", b'"synapses"', b'"neurons"', b"worker_id"):
        assert clear not in pcap  # … and none of it is readable
