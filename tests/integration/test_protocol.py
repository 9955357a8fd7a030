"""The coordinator's zenoh protocol under bad input: it rejects, counts, and keeps running."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
import zenoh

from ens3.common import keys, limits
from ens3.common.messages import (
    LeaseReply,
    LeaseRequest,
    Result,
    SubmitReply,
    SubmitRequest,
    decode,
    encode,
    submit_header,
)
from tests.integration.helpers import (
    count,
    ens3,
    generations_done,
    query,
    served,
    wait_for,
)

pytestmark = pytest.mark.slow


def ask(session: zenoh.Session, key: str, payload: bytes,
        attachment: bytes | None = None) -> tuple[bool, bytes]:
    for reply in session.get(key, payload=payload, attachment=attachment, timeout=5.0):
        if reply.ok is not None:
            return True, bytes(reply.ok.payload.to_bytes())
        return False, bytes(reply.err.payload.to_bytes())
    raise AssertionError(f"no reply on {key}")


def submit(session: zenoh.Session, run: str, worker: str, job_id: int, token: str = "") -> str:
    """The outcome of one result, or 'refused: …' when the whole submit is refused."""
    result = Result(job_id=job_id, fitness=1.0, steps=3, token=token)
    req = SubmitRequest(worker_id=worker, results=[result])
    ok, body = ask(session, keys.submit(run, worker), encode(req), submit_header([result]))
    return decode(SubmitReply, body).outcomes[0] if ok else f"refused: {body.decode()}"


def test_bad_submissions_and_requests_are_rejected_and_counted(tmp_path: Path) -> None:
    """Malformed, unknown-job, duplicate and late submissions, and bad `set` requests, are refused
    and counted; good ones still work; the coordinator then completes the run."""
    with served(tmp_path, "p") as run:
        abuse(run.session, run.db, run.endpoint)
        assert run.coordinator.poll() is None, run.output()
        run.also("worker", "--connect", run.endpoint)
        assert run.coordinator.wait(120) == 0, run.output()
    db = run.db
    changes = query(db, "SELECT key, new, generation FROM param_changes ORDER BY id")
    assert [(k, g) for k, _, g in changes] == [("selection.gamma", 1),
                                               ("variation.weight_change", 1)]
    assert generations_done(db) == 4
    # t1's two accepted results were made up (fitness 1 in 3 steps): re-computation before
    # selection discards them, and the real workers' take their place
    assert query(db, "SELECT count(*) FROM evaluations WHERE worker_id = 't1'") == [(0,)]
    assert "worker t1 quarantined" in (tmp_path / "coord.log").read_text()


def abuse(session: zenoh.Session, db: Path, endpoint: str) -> None:
    """Send every kind of bad request, and a few good ones, checking each answer."""
    wait_for(lambda: count(db, "SELECT count(*) FROM jobs") > 0)
    run = json.loads(query(db, "SELECT experiment FROM runs")[0][0])["key"]
    wait_for(lambda: ask_ok(session, run))

    ok, err = ask(session, keys.lease(run, "t1"), b"{not json")
    assert not ok and b"LeaseRequest" in err
    lease = LeaseRequest(worker_id="t1", max_jobs=2, sim_version=limits.sim_version())
    jobs = decode(LeaseReply, ask(session, keys.lease(run, "t1"), encode(lease))[1]).jobs
    assert len(jobs) == 2
    (a, ta), (b, tb) = (jobs[0].job_id, jobs[0].token), (jobs[1].job_id, jobs[1].token)
    header = f"{a}:{ta}".encode()
    ok, err = ask(session, keys.submit(run, "t1"),
                  b'{"schema": 99, "worker_id": "t1", "results": []}', header)
    assert not ok and b"schema" in err
    nan = f'{{"schema": 1, "worker_id": "t1", "results": [{{"job_id": {a}, "fitness": NaN}}]}}'
    assert not ask(session, keys.submit(run, "t1"), nan.encode(), header)[0]

    assert submit(session, run, "t1", a, ta) == "accepted"
    assert "retired" in submit(session, run, "t1", a, ta)  # a replay of an accepted result
    assert "token" in submit(session, run, "t2", a, ta)  # another identity's lease
    assert "token" in submit(session, run, "t1", 10**9, ta)  # no lease of that job
    assert "token" in submit(session, run, "t2", b, tb)  # the token is t1's only
    assert submit(session, run, "t1", b, tb) == "accepted"

    bad = ens3("set", "--connect", endpoint, "selection.gamma=-1", check=False)
    assert bad.returncode == 2 and "selection.gamma" in bad.stderr
    assert "Traceback" not in bad.stderr
    bad = ens3("set", "--connect", endpoint, "bogus.key=1", check=False)
    assert bad.returncode == 2 and "unknown parameter" in bad.stderr
    good = ens3("set", "--connect", endpoint, "selection.gamma=2", "variation.weight_change=0.2")
    assert "from generation 1" in good.stdout

    status = json.loads(ens3("status", "--connect", endpoint, "--json").stdout)
    counters = status["counters"]
    assert counters["malformed"] == 6
    assert (counters["rejected_retired"], counters["rejected_token"]) == (1, 3)
    assert "duplicate" not in counters  # a replay is refused from its header, never looked up
    assert counters["control_rejected"] == 2 and counters["control_ok"] == 1
    assert status["params"]["selection"]["gamma"] == 2
    status_names_the_run(endpoint, run)


def status_names_the_run(endpoint: str, run: str) -> None:
    """A plain zenoh client (no ens3 code) asking ``ens3/*/status`` gets the reply on the
    concrete key ``ens3/<run>/status``, so it learns the run key from the reply."""
    config = zenoh.Config()
    config.insert_json5("mode", '"client"')
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    config.insert_json5("scouting/multicast/enabled", "false")
    with zenoh.open(config) as plain:
        replies = [r.ok for r in plain.get("ens3/*/status", timeout=5.0) if r.ok is not None]
    assert [str(r.key_expr) for r in replies] == [f"ens3/{run}/status"]
    assert json.loads(replies[0].payload.to_bytes())["run"] == run


def ask_ok(session: zenoh.Session, run: str) -> bool:
    try:
        return ask(session, keys.status(run), b"")[0]
    except AssertionError:
        time.sleep(0.1)
        return False
