"""Revocation without a restart (issue 35, item 6): on the configs `ens3 deploy init` makes,
over tls/ on loopback (no namespaces needed), a coordinator runs with an honest worker and a
worker started on a *copy* of w2's credentials; `ens3 deploy revoke` w2 while the coordinator
runs: within 10 s the copied credentials hold no lease and lease nothing more, their results
are no longer taken, and the run goes on with the honest worker."""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path
from typing import Any

import pytest

from ens3.common import keys, limits
from ens3.common.messages import LeaseRequest, encode
from ens3.deployment import plan
from ens3.deployment.zenoh_config import make_config, open_session
from tests.deploy.test_deploy import polled
from tests.integration.helpers import TINY, free_port, generations_done, start, stop, wait_for

pytestmark = pytest.mark.slow
W2 = "worker.w2"


@pytest.mark.timeout(240)
def test_a_revoked_workers_copied_credentials_lease_nothing_within_10_s(
        tmp_path: Path, cli: Any) -> None:
    """Before: the copy leases and its results are stored. After `ens3 deploy revoke`: no job
    is leased to w2 within 10 s, none after, no result of it stored, a lease request on its
    credentials is not answered, the coordinator says so; the honest worker goes on."""
    port = free_port()
    root = tmp_path / "deploy"
    plan.init(root, ["127.0.0.1"], port, workers=["w1", "w2"], operators=["op"])
    stolen = tmp_path / "stolen"
    shutil.copytree(root / "workers/w2", stolen)  # what an attacker took from the host
    db, log = tmp_path / "run.sqlite", tmp_path / "coord.log"
    coord = start("coordinator", str(TINY), "--db", str(db), "--generations", "100000",
                  "--listen", f"tls/127.0.0.1:{port}", "--zenoh-config",
                  str(root / "coordinator/zenoh.json5"), log=log)
    procs = [coord, start("worker", "--zenoh-config", str(stolen / "zenoh.json5"),
                          log=tmp_path / "w2.log"),
             start("worker", "--zenoh-config", str(root / "workers/w1/zenoh.json5"),
                   log=tmp_path / "w1.log")]
    by_w2 = "SELECT count(*) FROM evaluations WHERE worker_id = ? AND created_at > ?"
    leased_w2 = "SELECT count(*) FROM jobs WHERE state = 'leased' AND lease_owner = ?"
    try:
        wait_for(lambda: polled(db, by_w2, W2, 0) > 0 or coord.poll() is not None,
                 timeout=120, every=0.2)
        assert coord.poll() is None, log.read_text()[-3000:]
        revoked = cli("deploy", "revoke", str(root), "w2")
        assert revoked.returncode == 0, revoked.stderr
        at = time.time()
        wait_for(lambda: polled(db, leased_w2, W2) == 0, timeout=10, every=0.1)
        settled = time.time()  # what w2 had leased is back; from here on it gets nothing
        gens = generations_done(db)
        s = open_session(make_config(config_file=stolen / "zenoh.json5"))
        try:
            time.sleep(1.0)
            run = next(iter(s.get(keys.status("*", "operator.op"), timeout=0.1)), None)
            assert run is None  # not the operator's: denied by the ACL, as before
            asked = LeaseRequest(worker_id=W2, max_jobs=8, sim_version=limits.sim_version())
            key = str(json.loads(_status(root))["run"])
            replies = [r for r in s.get(keys.lease(key, W2), payload=encode(asked),
                                        timeout=2.0) if r.ok is not None]
        finally:
            s.close()
        wait_for(lambda: generations_done(db) > gens + 1, timeout=60)  # the run goes on
        assert polled(db, leased_w2, W2) == 0
        assert polled(db, by_w2, W2, settled) == 0  # no result of it taken since
        assert coord.poll() is None
    finally:
        for p in procs:
            stop(p)
    print(f"revoked at +0 s; w2's leases were back after {settled - at:.1f} s")
    assert replies == []  # its lease request was dropped at the door
    text = log.read_text()
    assert "revoked worker.w2" in text and "Traceback" not in text


def _status(root: Path) -> str:
    """The run's status, as the operator asks for it."""
    from ens3.coordinator.client import query

    return query([], root / "operators/op/zenoh.json5", keys.status("*"))[0].decode()
