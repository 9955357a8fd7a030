"""Attacks on the trust of docs/design.md §8, performed by a hostile zenoh peer against a live
coordinator: each fails.

Every attack here succeeded against the coordinator before lease tokens, fitness bounds,
worker-blamed errors and bounded messages. Afterwards the run completes with honest workers
and its lineage is the one an undisturbed ``ens3 run --inline`` gives for the same seed.
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any

import pytest
import zenoh

from ens3.common import keys, limits
from ens3.common.messages import (
    Announce,
    LeasedJob,
    LeaseReply,
    LeaseRequest,
    Result,
    SubmitReply,
    SubmitRequest,
    decode,
    encode,
    submit_header,
)
from ens3.deployment.zenoh_config import make_config, open_session
from tests.integration.helpers import (
    TINY,
    canonical_lineage,
    count,
    free_port,
    query,
    served,
    start,
    stop,
    wait_for,
)
from tests.integration.test_protocol import ask, ask_ok

pytestmark = pytest.mark.slow


def lease(s: zenoh.Session, run: str, worker: str, n: int) -> list[LeasedJob]:
    req = LeaseRequest(worker_id=worker, max_jobs=n, sim_version=limits.sim_version())
    ok, body = ask(s, keys.lease(run, worker), encode(req))
    assert ok, body
    return decode(LeaseReply, body).jobs


def send(s: zenoh.Session, run: str, worker: str, *results: Result) -> list[str]:
    """The results' outcomes, or ['refused: …'] when the whole submit is refused."""
    ok, body = ask(s, keys.submit(run, worker), encode(SubmitRequest(worker_id=worker,
                                                                     results=list(results))),
                   submit_header(list(results)))
    return decode(SubmitReply, body).outcomes if ok else [f"refused: {body.decode()}"]


def refused(outcomes: list[str]) -> bool:
    return len(outcomes) == 1 and outcomes[0].startswith("refused: ")


def run_key(db: Path) -> str:
    wait_for(lambda: count(db, "SELECT count(*) FROM jobs") > 0)
    return str(json.loads(query(db, "SELECT experiment FROM runs")[0][0])["key"])


def test_hostile_peer_neither_poisons_nor_kills_a_run(tmp_path: Path, inline_reference: Path,
                                                     cli: Any) -> None:
    """Forged, unleased, other-run, out-of-bounds, 2^63, NaN, 1e308, 30 MB and deep submits are
    refused (an impossible result is said once on the coordinator's stderr); three rounds of
    lease-then-error quarantine no job and get the liar quarantined; absurd `set` values are
    refused; the run then ends with the undisturbed lineage."""
    other_db = tmp_path / "b.sqlite"
    with served(tmp_path, "a") as served_run:
        s, db, endpoint = served_run.session, served_run.db, served_run.endpoint
        served_run.also("coordinator", str(TINY), "--db", str(other_db), "--connect", endpoint,
                        "--listen", f"tcp/127.0.0.1:{free_port()}", log=tmp_path / "other.log")
        run, other_run = run_key(db), run_key(other_db)
        wait_for(lambda: ask_ok(s, run) and ask_ok(s, other_run))
        bystander = s.liveliness().declare_token(keys.worker_token("bystander", "1"))
        token = s.liveliness().declare_token(keys.worker_token("evil", "1"))
        forge(s, run, other_run)
        crash(s, run)
        liar = lie_about_errors(s, run)
        steer(cli, endpoint, run)
        token.undeclare()
        bystander.undeclare()
        assert served_run.coordinator.poll() is None, served_run.output()
        served_run.also("worker", "--connect", endpoint, "-n", "2")
        assert served_run.coordinator.wait(120) == 0, served_run.output()
        refusals = [ln for ln in served_run.output().splitlines() if "refused a result" in ln]
        assert len(refusals) == 1 and "from evil" in refusals[0], refusals  # once, not per lie
    assert canonical_lineage(db) == canonical_lineage(inline_reference)
    assert query(db, "SELECT count(*) FROM evaluations WHERE worker_id = 'evil'") == [(0,)]
    assert query(db, "SELECT count(*) FROM jobs WHERE state = 'quarantined'") == [(0,)]
    assert query(other_db, "SELECT count(*) FROM evaluations WHERE worker_id = 'evil'") == [(0,)]
    log = (tmp_path / "coord.log").read_text()
    assert "worker evil quarantined" in log and "Traceback" not in log
    assert {j.job_id for j in liar} <= {r[0] for r in query(db, "SELECT job_id FROM evaluations")}


def forge(s: zenoh.Session, run: str, other_run: str) -> None:
    """Results without the lease's token, or that the task cannot produce, are refused (a
    submit without one valid token is refused before its body is parsed)."""
    assert refused(send(s, run, "evil", Result(job_id=1, fitness=1.0, steps=10)))
    forged = Result(job_id=1, fitness=1.0, steps=10, token="0" * 32)
    assert refused(send(s, run, "evil", forged))
    theirs = lease(s, other_run, "evil", 1)[0]  # a job of another run, with its real token
    stolen = Result(job_id=theirs.job_id, fitness=1.0, steps=10, token=theirs.token)
    assert refused(send(s, run, "evil", stolen))
    mine = lease(s, run, "evil", 2)
    job, token = mine[0].job_id, mine[0].token
    steps = mine[0].spec.steps
    for fitness, n in ((99999.0, steps), (1e308, steps), (1.0, steps + 1)):
        assert send(s, run, "evil", Result(job_id=job, fitness=fitness, steps=n,
                                           token=token)) == ["rejected"]
    # a replay of another job's token for this job is refused too
    assert refused(send(s, run, "evil", Result(job_id=mine[1].job_id, fitness=1.0, steps=1,
                                               token=token)))
    status = json.loads(ask(s, keys.status(run), b"")[1])
    assert status["counters"]["rejected_token"] == 4
    assert status["counters"]["rejected_result"] == 3
    assert "accepted" not in status["counters"]


def crash(s: zenoh.Session, run: str) -> None:
    """Messages that used to kill the coordinator get an error reply; it keeps serving."""
    big = 2**63
    job = lease(s, run, "evil", 1)[0]  # a real token in the header: the body is parsed
    header = f"{job.job_id}:{job.token}".encode()
    for body in (
        f'{{"schema":1,"worker_id":"evil","results":[{{"job_id":{big},"fitness":1}}]}}',
        f'{{"schema":1,"worker_id":"evil","results":[{{"job_id":1,"steps":{big}}}]}}',
        '{"schema":1,"worker_id":"evil","results":[{"job_id":1,"fitness":NaN}]}',
        '{"schema":1,"worker_id":"evil","results":[{"job_id":1,"trace":'
        + "[" * 100_000 + "]" * 100_000 + "}]}",
    ):
        ok, err = ask(s, keys.submit(run, "evil"), body.encode(), header)
        # refused by the parser, or unparsed: more bytes than one lease's result may take
        assert not ok and (b"SubmitRequest" in err or b"current leases" in err)
    assert send(s, run, "evil", Result(job_id=job.job_id, error="boom",
                                       token=job.token)) == ["pending"]
    started = time.monotonic()
    huge = b'{"schema":1,"worker_id":"evil","results":[{"job_id":1,"error":"' + b"x" * 30_000_000
    replies = list(s.get(keys.submit(run, "evil"), payload=huge + b'"}]}', attachment=header,
                         timeout=5.0))
    assert all(r.ok is None for r in replies)  # refused (or dropped by zenoh's own cap)
    assert time.monotonic() - started < 30  # no timing claim: only that it did not hang
    wait_for(lambda: ask_ok(s, run), timeout=30)


def lie_about_errors(s: zenoh.Session, run: str) -> list[LeasedJob]:
    """Three rounds of lease-then-error on three jobs leave them pending, not quarantined."""
    jobs: list[LeasedJob] = []
    for _ in range(3):
        jobs = lease(s, run, "evil", 3)
        assert len(jobs) == 3
        errors = [Result(job_id=j.job_id, error="boom", token=j.token) for j in jobs]
        assert send(s, run, "evil", *errors) == ["pending"] * 3
    status = json.loads(ask(s, keys.status(run), b"")[1])
    assert status["jobs"]["quarantined"] == 0
    return jobs


def steer(cli: Any, endpoint: str, run: str) -> None:
    """`ens3 set` refuses values that would ruin the run, with one line each (``--run``: two
    coordinators answer on this network, each on its own key)."""
    for change in ("task.k1=NaN", "task.k1=1e308", "task.episodes=100000000",
                   "selection.max_size=100000000", "generations=1e999", "task.k2=Infinity"):
        bad = cli("set", "--connect", endpoint, "--run", run, change)
        assert bad.returncode == 2, (change, bad.stdout)
        assert bad.stderr.startswith("ens3: error: rejected") and bad.stderr.count("\n") == 1


def test_worker_refuses_a_fake_coordinators_absurd_jobs(tmp_path: Path) -> None:
    """A peer announcing a fake run and serving an episode of 10**9 steps, a network of 10**9
    inputs or a world of 10**12 mm² gets no evaluation: the job is refused at once."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    fake = open_session(make_config(listen=[endpoint]))
    spec: dict[str, Any] = {
        "genome": {"inputs": 8, "outputs": 2, "neurons": [{"id": 8}, {"id": 9}]},
        "world": {"name": "w", "arena": {"width": 1000, "height": 1000},
                  "start_region": {"x": [100, 900], "y": [100, 900]}},
        "robot": {}, "task": {"steps": 10}, "seed": 1, "steps": 10,
    }
    absurd = [
        {**spec, "steps": 10**9},
        {**spec, "genome": {**spec["genome"], "inputs": 10**9}},
        {**spec, "world": {**spec["world"], "arena": {"width": 1e6, "height": 1e6}}},
    ]
    served, submitted = iter([*absurd, spec]), []
    lock = threading.Lock()

    def on_lease(q: zenoh.Query) -> None:
        with lock:
            body = next(served, None)
        jobs = [] if body is None else [{"job_id": 7, "deadline": 0, "spec": body, "token": "t"}]
        q.reply(q.key_expr, json.dumps({"schema": 1, "run": "fake", "jobs": jobs}).encode())

    def on_submit(q: zenoh.Query) -> None:
        req = decode(SubmitRequest, q.payload.to_bytes() if q.payload else b"")
        submitted.extend(req.results)
        q.reply(q.key_expr, encode(SubmitReply(outcomes=["accepted"] * len(req.results))))

    entities = [fake.declare_queryable(keys.leases("fake"), on_lease),
                fake.declare_queryable(keys.submits("fake"), on_submit)]
    worker = start("worker", "--connect", endpoint, "--batch", "1", log=tmp_path / "w.log")
    try:
        deadline = time.monotonic() + 60
        while len(submitted) < 3 and time.monotonic() < deadline:
            fake.put(keys.announce("fake"), encode(Announce(run="fake", pending=1)))
            time.sleep(0.2)
    finally:
        stop(worker)
        for e in entities:
            e.undeclare()
        fake.close()
    # 10**9 steps does not even decode (the whole lease is dropped); the other two are refused
    # with an error result; the sane job after them is evaluated.
    assert [r.error is not None for r in submitted[:3]] == [True, True, False]
    assert "job refused: genome: inputs" in (submitted[0].error or "")
    assert "job refused: world: arena" in (submitted[1].error or "")
    assert submitted[2].steps == 10 and all(r.token == "t" for r in submitted)


def test_dialing_a_remote_router_in_clear_needs_insecure(
        tmp_path: Path, cli: Any, capsys: pytest.CaptureFixture[str]) -> None:
    """`ens3 coordinator --connect tcp/<remote>` is refused in one line (exit 2) before any DB
    is made, as `--listen` off loopback is; --insecure allows it, loudly; loopback and tls/
    pass."""
    from ens3.common.errors import Ens3Error
    from ens3.deployment.exposure import check_exposure

    out = cli("coordinator", str(TINY), "--db", str(tmp_path / "x.sqlite"),
              "--connect", "tcp/198.18.0.9:7447")
    assert out.returncode == 2 and "not encrypted" in out.stderr and "--insecure" in out.stderr
    assert out.stderr.count("\n") == 1 and not (tmp_path / "x.sqlite").exists()
    with pytest.raises(Ens3Error, match=r"--connect tcp/10\.0\.0\.1"):
        check_exposure([], None, False, ["tls/10.0.0.2:7447", "tcp/10.0.0.1:7447"])
    check_exposure(["tcp/127.0.0.1:7447"], None, False, ["tcp/127.0.0.1:1", "tls/10.0.0.2:1"])
    capsys.readouterr()
    check_exposure(["tcp/127.0.0.1:7447"], None, True, ["tcp/10.0.0.1:7447"])
    assert "WARNING: --insecure" in capsys.readouterr().err


def test_plausible_lies_are_caught_discarded_and_run_again(tmp_path: Path,
                                                           inline_reference: Path) -> None:
    """A peer with real lease tokens claiming a fitness inside the task's range (near the
    largest eq. (2) allows) is caught by the coordinator's re-computation before selection:
    it is quarantined, every result of it is discarded and run again by honest workers, and
    the run ends with the undisturbed lineage."""
    with served(tmp_path, "l") as served_run:
        s, db = served_run.session, served_run.db
        run = run_key(db)
        wait_for(lambda: ask_ok(s, run))
        token = s.liveliness().declare_token(keys.worker_token("liar", "1"))
        jobs = lease(s, run, "liar", 64)
        assert jobs  # alone, it gets the whole generation
        lies = [Result(job_id=j.job_id, fitness=1.99 * j.spec.steps, steps=j.spec.steps,
                       token=j.token) for j in jobs]
        assert send(s, run, "liar", *lies) == ["accepted"] * len(jobs)  # plausible
        served_run.also("worker", "--connect", served_run.endpoint, "-n", "2")
        wait_for(lambda: "worker liar quarantined" in served_run.output())
        assert refused(send(s, run, "liar", *lies))  # nothing more from it is taken
        token.undeclare()
        assert served_run.coordinator.wait(120) == 0, served_run.output()
    assert canonical_lineage(db) == canonical_lineage(inline_reference)
    assert query(db, "SELECT count(*) FROM evaluations WHERE worker_id = 'liar'") == [(0,)]
    log = (tmp_path / "coord.log").read_text()
    assert "re-computed" in log and "Traceback" not in log
