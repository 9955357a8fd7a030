"""A worker certificate flooding status across a router (issue 35, item 3): the coordinator on
one subnet, an honest worker, the operator and the attacker on another behind a router
namespace, each in its own network namespace, on the configs `ens3 deploy init` makes. Four
processes holding one stolen worker certificate send 2,000 status queries a second in all (on
its own door key, the operator's and the bare key, in turn: `bench/flood.py --flood`) while
the operator asks status ten times a second. Root only; skipped with the reason elsewhere."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from ens3.deployment.plan import init as deployment_init
from tests.deploy.netns import Lab, why_not
from tests.ens3cli import COMMAND, ROOT
from tests.integration.helpers import TINY, generations_done, query, wait_for

pytestmark = pytest.mark.slow
COORD = "198.18.0.1"
FLOOD = [sys.executable, str(ROOT / "bench" / "flood.py")]
FLOODERS, RATE, SECONDS = 4, 2000, 20.0


@pytest.fixture
def lab() -> Iterator[Lab]:
    reason = why_not()
    if reason:
        pytest.skip(reason)
    lab = Lab({"coord": 1}, far={"w1": 11, "op": 21, "atk": 66})
    yield lab
    lab.close()


def last_json(text: str) -> dict[str, Any]:
    lines = text.strip().splitlines()
    assert lines, "no output"
    return dict(json.loads(lines[-1]))


@pytest.mark.timeout(300)
def test_a_status_flood_from_a_worker_certificate_leaves_the_operator_answered(
        lab: Lab, tmp_path: Path) -> None:
    """≥ 95 % of the operator's status queries are answered within 1 s during the flood; the
    deploy access control denies the worker certificate's queries at the router, so the
    coordinator drops none of them (it never sees them) and answers the worker nothing."""
    root = tmp_path / "deploy"
    deployment_init(root, [COORD], workers=["w1", "mallory"], operators=["op"])
    cfg = {n: str(root / p / "zenoh.json5") for n, p in (
        ("coord", "coordinator"), ("w1", "workers/w1"), ("atk", "workers/mallory"),
        ("op", "operators/op"))}
    db = tmp_path / "run.sqlite"
    coord = lab.start("coord", [*COMMAND, "coordinator", str(TINY), "--db", str(db),
                                "--generations", "100000", "--listen", "tls/0.0.0.0:7447",
                                "--zenoh-config", cfg["coord"]], tmp_path / "coord.log")
    procs = [coord, lab.start("w1", [*COMMAND, "worker", "--zenoh-config", cfg["w1"]],
                              tmp_path / "w1.log")]
    try:
        wait_for(lambda: generations_done(db) >= 1 or coord.poll() is not None, timeout=120)
        assert coord.poll() is None, (tmp_path / "coord.log").read_text()[-3000:]
        run = json.loads(query(db, "SELECT experiment FROM runs")[0][0])["key"]
        floods = [lab.start("atk", [*FLOOD, "--flood", "--zenoh-config", cfg["atk"], "--run",
                                    run, "--rate",
                                    str(RATE / FLOODERS), "--seconds", str(SECONDS)],
                            tmp_path / f"flood{i}.log") for i in range(FLOODERS)]
        procs += floods
        wait_for(lambda: all((tmp_path / f"flood{i}.log").exists() for i in range(FLOODERS)))
        time.sleep(6.0)  # the flooders have found the run and are flooding
        probe = lab.run("op", [*FLOOD, "--probe", "--zenoh-config", cfg["op"], "--count", "100",
                               "--every", "0.1"], timeout=120)
        assert probe.returncode == 0, probe.stderr[-2000:]
        operator = last_json(probe.stdout)
        for p in floods:
            p.wait(60)
        sent = [last_json((tmp_path / f"flood{i}.log").read_text()) for i in range(FLOODERS)]
        after = lab.run("op", [*COMMAND, "status", "--json", "--zenoh-config", cfg["op"]],
                        timeout=60)
        assert after.returncode == 0, after.stderr
        counters = json.loads(after.stdout)["counters"]
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
                p.wait(20)
    rate = sum(f["rate"] for f in sent)
    share = operator["answered_1s"] / operator["asked"]
    print(f"\noperator during the flood: {operator}")
    print(f"flood {rate}/s from a worker certificate: operator answered within 1 s "
          f"{operator['answered_1s']} of {operator['asked']} ({100 * share:.0f} %), slowest "
          f"{operator['slowest_s']} s; coordinator counters {counters}")
    assert rate >= RATE * 0.75, sent  # the flood was on (a loaded host sends a little less)
    assert share >= 0.95, operator
    dropped = {k: v for k, v in counters.items() if k.startswith("dropped")}
    assert dropped == {}, dropped  # the flood never reached the coordinator's door
