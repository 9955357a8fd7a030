"""The attacker's host in the deployment tests: ``python -m tests.deploy.attacker MODE …``.

Prints one JSON object: what each attempt got. Modes:

* ``nocreds ENDPOINT FOREIGN_CONFIG``: status queries with no credentials over tls/ and tcp/,
  and with a certificate from another CA;
* ``liar CONFIG [OPERATOR_CONFIG]``: with a stolen worker certificate (identity ``worker.mallory``): frame
  another worker (lease, error and submit as it), Sybil 1,000 liveliness tokens, lease jobs
  and submit plausible lies with their real tokens, pose as a coordinator, and once caught
  flood 7 MB submits; a worker certificate may not ask status (issue 35), so what status
  says is read with the operator's config;
* ``hoarder CONFIG``: with another stolen certificate (``worker.trudy``): lease everything
  it can as a robot-worker and never submit, ask again once the lease expired, then lease
  and vanish and report errors under made-up ids.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from typing import Any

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

VICTIM = "worker.w1"


def ask(s: zenoh.Session, key: str, payload: bytes = b"", attachment: bytes | None = None,
        timeout: float = 3.0) -> list[bytes]:
    """Every reply: its payload, or b'ERR:' + the error."""
    out = []
    for reply in s.get(key, payload=payload, attachment=attachment, timeout=timeout):
        out.append(bytes(reply.ok.payload.to_bytes()) if reply.ok else
                   b"ERR:" + bytes(reply.err.payload.to_bytes()) if reply.err else b"ERR:")
    return out


def status_replies(endpoint: str, config: str | None) -> int:
    try:
        s = open_session(make_config(connect=[endpoint], config_file=config))
    except Exception as exc:
        return -1 if "cannot" in str(exc) else -2
    try:
        time.sleep(1.0)
        return len([r for r in ask(s, keys.status("*")) if not r.startswith(b"ERR")])
    finally:
        s.close()


def nocreds(endpoint: str, foreign: str) -> dict[str, Any]:
    tcp = endpoint.replace("tls/", "tcp/")
    return {"tls_no_creds": status_replies(endpoint, None),
            "tcp": status_replies(tcp, None),
            "foreign_ca": status_replies(endpoint, foreign)}


def status(s: zenoh.Session, asker: str | None = None) -> dict[str, Any]:
    replies = [json.loads(r) for r in ask(s, keys.asked_as(keys.status("*"), asker))
               if not r.startswith(b"ERR")]
    return replies[0] if replies else {}


def announced_run(s: zenoh.Session, timeout: float = 60.0) -> str:
    """The key of a run that announces work (what a worker learns runs by)."""
    found: list[str] = []
    sub = s.declare_subscriber(keys.ALL_ANNOUNCE, lambda x: found.append(
        str(x.key_expr).split("/")[1]))
    deadline = time.monotonic() + timeout
    while not found and time.monotonic() < deadline:
        time.sleep(0.05)
    sub.undeclare()
    return found[0] if found else ""


class Observer:
    """Status as the operator sees it (``--zenoh-config`` of an operator), or as ``s`` does."""

    def __init__(self, s: zenoh.Session, config: str | None):
        from ens3.deployment.pki import config_identity

        self.own = open_session(make_config(config_file=config)) if config else None
        self.s = self.own or s
        self.asker = config_identity(make_config(config_file=config)) if config else None

    def __call__(self) -> dict[str, Any]:
        return status(self.s, self.asker)

    def close(self) -> None:
        if self.own is not None:
            self.own.close()


def lease(s: zenoh.Session, run: str, me: str, key_as: str | None = None, **kw: Any
          ) -> list[bytes]:
    req = LeaseRequest(worker_id=kw.pop("worker_id", me), sim_version=limits.sim_version(), **kw)
    return ask(s, keys.lease(run, key_as or me), encode(req))


def jobs_of(replies: list[bytes]) -> list[LeasedJob]:
    return decode(LeaseReply, replies[0]).jobs if replies and not replies[0].startswith(
        b"ERR") else []


def submit(s: zenoh.Session, run: str, me: str, results: list[Result],
           key_as: str | None = None, worker_id: str | None = None) -> list[bytes]:
    body = encode(SubmitRequest(worker_id=worker_id or me, results=results))
    return ask(s, keys.submit(run, key_as or me), body, submit_header(results))


SEEN: dict[str, int] = {}  # what lease_some's replies were: for the report


def lease_some(s: zenoh.Session, run: str, me: str, **kw: Any) -> list[LeasedJob]:
    for _ in range(300):  # the honest workers may hold every pending job for a moment
        replies = lease(s, run, me, **kw)
        what = (replies[0][:60].decode(errors="replace") if replies and replies[0].startswith(
            b"ERR") else "jobs" if jobs_of(replies) else "none" if replies else "no reply")
        SEEN[what] = SEEN.get(what, 0) + 1
        if jobs := jobs_of(replies):
            return jobs
        time.sleep(0.05)
    return []


def liar(config: str, observer: str | None = None) -> dict[str, Any]:
    me = "worker.mallory"
    s = open_session(make_config(config_file=config))
    token = s.liveliness().declare_token(keys.worker_token(me, "0"))
    out: dict[str, Any] = {}
    look = Observer(s, observer)
    try:
        time.sleep(1.0)
        run = announced_run(s)
        # status and control are the operators': a worker certificate is answered on no key
        out["status_as_worker"] = sum(len([r for r in ask(s, k) if not r.startswith(b"ERR")])
                                      for k in (keys.status("*"), keys.status("*", me),
                                                keys.status("*", "operator.op")))
        st = look()
        out["status_workers"] = sorted(st["workers"])
        # framing: the victim's keys are not ours; our key with its name is refused
        out["lease_as_victim_key"] = len(lease(s, run, me, key_as=VICTIM, worker_id=VICTIM))
        out["lease_wildcard_key"] = len(ask(s, f"ens3/{run}/lease/*", encode(LeaseRequest(
            worker_id=me, sim_version=limits.sim_version()))))
        named = lease(s, run, me, worker_id=VICTIM)
        out["lease_victim_name"] = named[0].decode(errors="replace")[:120] if named else ""
        error = Result(job_id=1, error="boom", token="ab" * 16)
        out["error_as_victim_key"] = len(submit(s, run, me, [error], key_as=VICTIM,
                                                worker_id=VICTIM))
        # Sybil: 1,000 tokens of ours, and some in the victim's space
        sybil = [s.liveliness().declare_token(keys.worker_token(me, f"s{i}"))
                 for i in range(1000)]
        sybil += [s.liveliness().declare_token(keys.worker_token(f"worker.fake{i}", "0"))
                  for i in range(20)]
        time.sleep(2.0)
        out["workers_with_sybil"] = sorted(look()["workers"])
        # plausible lies with real tokens, near the largest fitness eq. (2) allows
        jobs = lease_some(s, run, me, max_jobs=8)
        lies = [Result(job_id=j.job_id, fitness=1.99 * j.spec.steps, steps=j.spec.steps,
                       token=j.token) for j in jobs]
        outcome = submit(s, run, me, lies)
        out["lies"] = decode(SubmitReply, outcome[0]).outcomes if outcome and not outcome[
            0].startswith(b"ERR") else [r.decode(errors="replace")[:80] for r in outcome]
        for t in sybil:
            t.undeclare()
        out["fake_queries"] = pose_as_coordinator(s, 2.0)
        deadline = time.monotonic() + 120  # the coordinator checks the lies at generation end
        while time.monotonic() < deadline:
            again = lease(s, run, me)
            if again and b"quarantined" in again[0]:
                out["lease_after_lies"] = again[0].decode(errors="replace")[:120]
                break
            time.sleep(0.5)
        # flood: 7 MB submits as fast as we can send them for a few seconds
        header = b"1:" + b"ab" * 16
        big = b'{"schema":1,"worker_id":"' + me.encode() + b'","results":[{"job_id":1,' \
            b'"error":"' + b"x" * 7_000_000 + b'"}]}'
        sent: list[int] = []
        end = time.monotonic() + 4.0

        def flood() -> None:  # each waits out its own timeout: the coordinator drops these
            while time.monotonic() < end:
                list(s.get(keys.submit(run, me), payload=big, attachment=header, timeout=0.3))
                sent.append(1)

        threads = [threading.Thread(target=flood) for _ in range(8)]
        for th in threads:
            th.start()
        answered, slowest = 0, 0.0
        while time.monotonic() < end:
            asked = time.monotonic()
            answered += bool(look())
            slowest = max(slowest, time.monotonic() - asked)
        for th in threads:
            th.join()
        sent_n = len(sent)
        out["flood_sent"], out["status_during_flood"] = sent_n, answered
        out["status_slowest_s"] = round(slowest, 3)  # reported, not asserted
    finally:
        token.undeclare()
        look.close()
        s.close()
    return out


def hoarder(config: str, lease_s: float) -> dict[str, Any]:
    me = "worker.trudy"
    s = open_session(make_config(config_file=config))
    out: dict[str, Any] = {"vanished_with": 0, "errors": []}
    try:
        time.sleep(1.0)
        run = announced_run(s)
        for i in range(3):  # lease and vanish: a token, a lease, an error, the token gone
            token = s.liveliness().declare_token(keys.worker_token(me, f"v{i}"))
            time.sleep(0.5)
            jobs = lease_some(s, run, me, max_jobs=64)
            out["vanished_with"] += len(jobs)
            if jobs and i < 2:  # two errors: strikes, but not the three that quarantine us
                err = Result(job_id=jobs[0].job_id, error="boom", token=jobs[0].token)
                out["errors"] += [r.decode(errors="replace")[:80]
                                  for r in submit(s, run, me, [err])]
            token.undeclare()
            time.sleep(1.0)
        made_up = [r.decode(errors="replace")[:80] for i in range(3) for r in submit(
            s, run, me, [Result(job_id=1, error="boom", token="ab" * 16)],
            worker_id=f"worker.made-up{i}")]
        out["errors_under_made_up_ids"] = made_up
        token = s.liveliness().declare_token(keys.worker_token(me, "h"))
        asked = time.time()
        jobs = lease_some(s, run, me, kind="robot", capabilities=["robot"], max_jobs=1024)
        out["hoarded"], out["targets"] = len(jobs), sorted({j.target for j in jobs})
        out["lease_s"] = max((j.deadline for j in jobs), default=0.0) - asked
        time.sleep(lease_s + 3.0)  # never submit: the lease expires
        out["after_expiry"] = len(jobs_of(lease(s, run, me, max_jobs=1024)))
        out["lease_replies"] = SEEN
        out["counters"] = status(s).get("counters", {})
        token.undeclare()
    finally:
        s.close()
    return out


def pose_as_coordinator(s: zenoh.Session, seconds: float) -> int:
    """Serve a fake run; how many lease queries reached us."""
    asked = []
    q = s.declare_queryable(keys.leases("fake-run"), lambda q: asked.append(1))
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        s.put(keys.announce("fake-run"), encode(Announce(run="fake-run", pending=5)))
        time.sleep(0.2)
    q.undeclare()
    return len(asked)


if __name__ == "__main__":
    mode, *args = sys.argv[1:]
    result = (nocreds(*args) if mode == "nocreds" else liar(*args) if mode == "liar"
              else hoarder(args[0], float(args[1])))
    print(json.dumps(result), flush=True)
