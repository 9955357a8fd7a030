"""ens3 across a mesh of two zenoh routers (docs/deploy.md, "Several sites"): the coordinator
and router A on one subnet, router B on another behind a routing namespace, every process in
its own Linux network namespace, all on the configs `ens3 deploy init` and `ens3 deploy
add-router` make (mutual TLS, the per-CN access control at every router). Two workers and an
operator attach to router B, one worker to router A. Root only (CI runs as root); skipped with
the reason elsewhere. The attacks are test_deploy's; this run only has to cross the mesh."""

from __future__ import annotations

import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from ens3.deployment import plan
from tests.deploy.netns import Lab, why_not
from tests.deploy.test_deploy import polled
from tests.ens3cli import COMMAND, ens3_ok
from tests.integration.helpers import (
    TINY,
    canonical_lineage,
    generations_done,
    query,
    wait_for,
)

pytestmark = pytest.mark.slow
COORD, ROUTER_A, ROUTER_B = "198.18.0.1", "198.18.0.2", "198.18.1.2"
MANY = "200"  # the run goes on until the operator ends it (`ens3 set generations`)
WORKERS = ("w1", "w2", "w3")  # w1 and w2 behind router B, w3 at router A


@pytest.fixture
def lab() -> Iterator[Lab]:
    reason = why_not()
    if reason:
        pytest.skip(reason)
    lab = Lab({"coord": 1, "ra": 2, "w3": 13}, far={"rb": 2, "w1": 11, "w2": 12, "op": 21})
    yield lab
    lab.close()


def mesh(root: Path) -> Path:
    """Coordinator ← router A ← router B; w1, w2 and the operator via B, w3 via A."""
    plan.init(root, [COORD], workers=[], operators=[])
    plan.add_router(root, "a", [ROUTER_A], upstream="coordinator")
    plan.add_router(root, "b", [ROUTER_B], upstream="a")
    for w in WORKERS[:2]:
        plan.add(root, w, "worker", via="b")
    plan.add(root, "w3", "worker", via="a")
    plan.add(root, "op", "operator", via="b")
    return root


def evaluations_by(db: Path, worker: str) -> int:
    """Evaluations stored for ``worker`` (0 while the DB is not readable yet)."""
    return polled(db, "SELECT count(*) FROM evaluations WHERE worker_id = ?", worker)


def log_of(path: Path) -> str:
    return path.read_text()[-3000:] if path.exists() else f"(no {path.name})"


@pytest.mark.timeout(300)
def test_a_run_across_a_mesh_of_two_routers_gives_the_inline_lineage(lab: Lab,
                                                                    tmp_path: Path) -> None:
    """Workers behind router B reach the coordinator only through router B → router A (no
    other route is configured), and do jobs; a worker at router A does jobs too; the operator
    behind B ends the run with `ens3 set`; the lineage is `ens3 run --inline`'s, every
    selection job done once, and the workers table holds only the three identities."""
    root = mesh(tmp_path / "deploy")
    db, logs = tmp_path / "run.sqlite", tmp_path
    cfg = {name: str(p / "zenoh.json5") for name, p in (
        ("coord", root / "coordinator"), ("ra", root / "routers/a"), ("rb", root / "routers/b"),
        *((w, root / "workers" / w) for w in ("w1", "w2", "w3")), ("op", root / "operators/op"))}
    procs: dict[str, subprocess.Popen[str]] = {}

    def start(host: str, *argv: str) -> None:
        procs[host] = lab.start(host, [*COMMAND, *argv, "--zenoh-config", cfg[host]],
                                logs / f"{host}.log")

    try:
        start("coord", "coordinator", str(TINY), "--db", str(db), "--generations", MANY)
        for host in ("ra", "rb"):
            start(host, "router")
        for w in WORKERS:
            start(w, "worker")
        try:  # w1 and w2 can reach the coordinator only through router B → router A
            wait_for(lambda: all(evaluations_by(db, f"worker.{w}") > 0 for w in WORKERS)
                     or procs["coord"].poll() is not None, timeout=60, every=0.2)
        except AssertionError:
            raise AssertionError("not every worker did a job:\n" + "\n".join(
                log_of(logs / f"{h}.log") for h in ("coord", "rb", "w1", "w3"))) from None
        assert procs["coord"].poll() is None, log_of(logs / "coord.log")
        generations = max(generations_done(db) for _ in range(3)) + 2  # 0 if not readable
        operator = lab.run("op", [*COMMAND, "set", "--zenoh-config", cfg["op"],
                                  f"generations={generations}"])
        assert operator.returncode == 0, operator.stderr
        assert procs["coord"].wait(60) == 0, log_of(logs / "coord.log")
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.terminate()
                p.wait(20)

    ref = tmp_path / "ref.sqlite"
    done = generations_done(db)
    inline = ens3_ok("run", TINY, "--inline", "--db", ref, "--generations", str(done))
    assert f"{done} generations" in inline
    assert canonical_lineage(db) == canonical_lineage(ref)
    workers = {w: n for w, n in query(db, "SELECT worker_id, count(*) FROM evaluations "
                                          "GROUP BY worker_id")}
    assert set(workers) == {"worker.w1", "worker.w2", "worker.w3"}, workers
    sel = "FROM jobs WHERE purpose = 'selection'"
    jobs, finished = query(db, f"SELECT count(*), sum(state = 'done') {sel}")[0]
    evals, distinct = query(db, "SELECT count(*), count(DISTINCT e.job_id) FROM evaluations e "
                                "JOIN jobs j ON j.id = e.job_id WHERE j.purpose = 'selection'")[0]
    assert jobs == finished == evals == distinct  # nothing lost, nothing counted twice
    assert {w for (w,) in query(db, "SELECT id FROM workers")} <= set(workers)
    assert "Traceback" not in log_of(logs / "coord.log")
