"""The attacker's host in the deployment tests: ``python -m tests.deploy.attacker MODE …``.

Prints one JSON object: what each attempt got. Modes:

* ``nocreds ENDPOINT FOREIGN_CONFIG``: status queries with no credentials over tls/ and tcp/,
  and with a certificate from another CA;
* ``worker CONFIG ENDPOINT``: with a real worker's credentials, submit without a lease token,
  with a made-up one, and an impossible fitness with the real one; then pose as a
  coordinator (a queryable for a fake run's leases, announces) for ``SECONDS``.
"""

from __future__ import annotations

import json
import sys
import time
from typing import Any

import zenoh

from ens3.common import keys
from ens3.common.messages import (
    Announce,
    LeaseReply,
    LeaseRequest,
    Result,
    SubmitReply,
    SubmitRequest,
    decode,
    encode,
)
from ens3.deployment.zenoh_config import make_config, open_session


def ask(s: zenoh.Session, key: str, payload: bytes = b"") -> list[bytes]:
    out = []
    for reply in s.get(key, payload=payload, timeout=3.0):
        out.append(bytes(reply.ok.payload.to_bytes()) if reply.ok else b"ERR")
    return out


def status_replies(endpoint: str, config: str | None) -> int:
    try:
        s = open_session(make_config(connect=[endpoint], config_file=config))
    except Exception as exc:
        return -1 if "cannot" in str(exc) else -2
    try:
        time.sleep(1.0)
        return len([r for r in ask(s, keys.status("*")) if r != b"ERR"])
    finally:
        s.close()


def nocreds(endpoint: str, foreign: str) -> dict[str, Any]:
    tcp = endpoint.replace("tls/", "tcp/")
    return {"tls_no_creds": status_replies(endpoint, None),
            "tcp": status_replies(tcp, None),
            "foreign_ca": status_replies(endpoint, foreign)}


def worker(config: str, endpoint: str, seconds: float) -> dict[str, Any]:
    s = open_session(make_config(connect=[endpoint], config_file=config))
    # Held like a real worker's: when we leave, the coordinator takes our lease back at once.
    token = s.liveliness().declare_token(keys.worker_token("sim", "mallory"))
    out: dict[str, Any] = {}
    try:
        time.sleep(1.0)
        statuses = [json.loads(r) for r in ask(s, keys.status("*")) if r != b"ERR"]
        out["status_readable"] = len(statuses)
        run = statuses[0]["run"]
        req = LeaseRequest(worker_id="mallory", max_jobs=1)
        for _ in range(100):  # the honest workers may hold every pending job for a moment
            jobs = decode(LeaseReply, ask(s, keys.lease(run), encode(req))[0]).jobs
            if jobs:
                break
            time.sleep(0.05)
        out["leased"] = len(jobs)
        job = jobs[0]
        attempts = {"no_token": Result(job_id=job.job_id, fitness=1.0, steps=1),
                    "made_up_token": Result(job_id=job.job_id, fitness=1.0, steps=1,
                                            token="ab" * 16),
                    "impossible": Result(job_id=job.job_id, fitness=99999.0,
                                         steps=job.spec.steps, token=job.token)}
        for name, result in attempts.items():
            body = ask(s, keys.submit(run), encode(SubmitRequest(worker_id="mallory",
                                                                 results=[result])))
            out[name] = decode(SubmitReply, body[0]).outcomes[0]
        out["fake_queries"] = pose_as_coordinator(s, seconds)
    finally:
        token.undeclare()
        s.close()
    return out


def pose_as_coordinator(s: zenoh.Session, seconds: float) -> int:
    """Serve a fake run; how many lease queries reached us."""
    asked = []
    q = s.declare_queryable(keys.lease("fake-run"), lambda q: asked.append(1))
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        s.put(keys.announce("fake-run"), encode(Announce(run="fake-run", pending=5)))
        time.sleep(0.2)
    q.undeclare()
    return len(asked)


if __name__ == "__main__":
    mode, *args = sys.argv[1:]
    result = nocreds(*args) if mode == "nocreds" else worker(args[0], args[1], float(args[2]))
    print(json.dumps(result), flush=True)
