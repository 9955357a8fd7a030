"""Status-flood benchmark (issue 35): an operator's `ens3 status` while a worker certificate
sends 2,000 status queries a second.

In runs of the tiny experiment with one honest worker, phases of ``--seconds`` each, an
operator asking status every 0.1 s (timeout 1 s) in each, the flood from 4 processes:

* ``quiet``: a loopback coordinator without certificates, no flood (the baseline);
* ``door``: the same coordinator (no access control), the flooder on ``status/worker.flood``:
  only the coordinator's per-identity door stands between it and the operator's
  ``status/operator.op``;
* ``shared``: the same flood and the operator both on the bare key — one door for everyone,
  what every asker had before issue 35;
* ``tls_quiet`` and ``deploy`` (not at ``--smoke``): on `ens3 deploy` credentials over tls/
  on loopback, without and with a process holding a worker certificate flooding status (on
  its own door key, the operator's and the bare key in turn): the access control denies all
  of it at the router.

It prints, per phase, the share of operator queries answered within 1 s and the ratio to the
quiet baseline, and what the coordinators dropped of the floods.

    python bench/flood.py [--rate 2000] [--seconds 10]
    python bench/flood.py --smoke        # a tiny size, for the suite
    python bench/flood.py --flood …      # the flooder alone (a child of this script, or of
    python bench/flood.py --probe …      # tests/deploy), and the operator's prober alone
"""

from __future__ import annotations

import argparse
import contextlib
import json
import subprocess
import sys
import tempfile
import time
from contextlib import ExitStack
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ens3.common import keys  # noqa: E402
from ens3.deployment.zenoh_config import make_config, open_session  # noqa: E402

TINY = ROOT / "tests" / "integration" / "tiny.toml"
ENS3 = [sys.executable, "-m", "ens3"]


def session(connect: str | None, config: str | None) -> Any:
    s = open_session(make_config(connect=[connect] if connect else None, config_file=config))
    time.sleep(1.0)  # let the link come up
    return s


def identity(config: str | None) -> str | None:
    from ens3.deployment.pki import config_identity

    return config_identity(make_config(config_file=config)) if config else None


def flood(s: Any, keys_: list[str], rate: float, seconds: float) -> int:
    """Status queries at ``rate`` a second for ``seconds``, cycling over ``keys_``, never
    waiting for a reply (each waits out its 0.5 s timeout on its own); how many were sent."""
    sent, start = 0, time.monotonic()
    end = start + seconds
    while (now := time.monotonic()) < end:
        due = int((now - start) * rate)
        while sent < due:
            with contextlib.suppress(Exception):  # zenoh refusing one under load: sent anyway
                s.get(keys_[sent % len(keys_)], handler=lambda reply: None, timeout=0.5)
            sent += 1
        time.sleep(0.001)
    return sent


def probe(s: Any, key: str, count: int, every: float) -> list[float | None]:
    """``count`` status queries, one every ``every`` s: each one's reply time (None: none
    within 1 s)."""
    out: list[float | None] = []
    for _ in range(count):
        asked = time.monotonic()
        got = [r for r in s.get(key, timeout=1.0) if r.ok is not None]
        took = time.monotonic() - asked
        out.append(took if got and took < 1.0 else None)
        time.sleep(max(0.0, every - took))
    return out


def run_key(s: Any) -> str:
    """The run's key, from its announces (a worker certificate may not ask status)."""
    found: list[str] = []
    sub = s.declare_subscriber(keys.ALL_ANNOUNCE, lambda sample: found.append(
        str(sample.key_expr).split("/")[1]))
    deadline = time.monotonic() + 60
    while not found and time.monotonic() < deadline:
        time.sleep(0.1)
    sub.undeclare()
    if not found:
        raise SystemExit("flood.py: error: no run announced itself within 60 s")
    return found[0]


def child(args: argparse.Namespace) -> None:
    """``--flood`` or ``--probe``: one JSON line on stdout."""
    s = session(args.connect, args.zenoh_config)
    try:
        me = args.as_ or identity(args.zenoh_config)
        if args.flood:
            run = args.run or run_key(s)
            doors = [keys.status(run, me)] if args.as_ else [
                keys.status(run, me), keys.status(run, "operator.op"), keys.status("*")]
            if args.as_ == "bare":
                doors = [keys.status(run)]
            sent = flood(s, doors, args.rate, args.seconds)
            print(json.dumps({"sent": sent, "rate": round(sent / args.seconds)}), flush=True)
        else:
            key = keys.asked_as(keys.status("*"), None if me == "bare" else me)
            times = probe(s, key, args.count, args.every)
            answered = [t for t in times if t is not None]
            print(json.dumps({"asked": len(times), "answered_1s": len(answered),
                              "slowest_s": round(max(answered, default=0.0), 3)}), flush=True)
    finally:
        s.close()


FLOODERS = 4  # processes sharing the rate: one Python process sends ~500 queries/s


def _children(connect: list[str], flooder: list[str], operator: list[str], rate: float,
              seconds: float, flood_on: bool, run: str) -> dict[str, Any]:
    """The flooders (if ``flood_on``) and the prober as processes of their own; their JSON
    (the flooders' summed)."""
    me = [sys.executable, str(Path(__file__).resolve())]
    floods = []
    if flood_on:
        floods = [subprocess.Popen([*me, "--flood", *connect, *flooder, "--run", run, "--rate",
                                    str(rate / FLOODERS), "--seconds", str(seconds + 8)],
                                   stdout=subprocess.PIPE, text=True) for _ in range(FLOODERS)]
        time.sleep(6.0)  # they find the run and are flooding before the operator asks
    count = max(5, int(seconds / 0.1))
    probe = subprocess.Popen([*me, "--probe", *connect, *operator, "--count", str(count),
                              "--every", "0.1"], stdout=subprocess.PIPE, text=True)
    out: dict[str, Any] = {"probe": _json(probe, seconds)}
    if floods:
        sent = [_json(p, seconds) for p in floods]
        out["flood"] = {"sent": sum(f.get("sent", 0) for f in sent),
                        "rate": sum(f.get("rate", 0) for f in sent)}
    return out


def _json(p: subprocess.Popen[str], seconds: float) -> dict[str, Any]:
    text, _ = p.communicate(timeout=seconds * 3 + 120)
    return dict(json.loads(text.strip().splitlines()[-1])) if text.strip() else {}


def _up(s: Any, asker: str | None) -> str:
    """Wait until the coordinator answers the operator (its start takes seconds); the run."""
    deadline = time.monotonic() + 120
    while not (status := _status(s, asker)) and time.monotonic() < deadline:
        time.sleep(0.5)
    if not status:
        raise SystemExit("flood.py: error: the coordinator did not answer within 120 s")
    return str(status["run"])


def _status(s: Any, asker: str | None) -> dict[str, Any]:
    for r in s.get(keys.asked_as(keys.status("*"), asker), timeout=3.0):
        if r.ok is not None:
            return dict(json.loads(r.ok.payload.to_bytes()))
    return {}


def _counters(s: Any, asker: str | None) -> dict[str, int]:
    return dict(_status(s, asker).get("counters", {}))


def phase_deploy(tmp: Path, port: int, rate: float, seconds: float) -> dict[str, Any]:
    from ens3.deployment import plan

    root = tmp / "deploy"
    plan.init(root, ["127.0.0.1"], port, workers=["w1", "flood"], operators=["op"])
    with ExitStack() as stack:
        procs = [subprocess.Popen([*ENS3, "coordinator", str(TINY), "--db", str(tmp / "d.db"),
                                   "--generations", "100000", "--listen",
                                   f"tls/127.0.0.1:{port}", "--zenoh-config",
                                   str(root / "coordinator/zenoh.json5")],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL),
                 subprocess.Popen([*ENS3, "worker", "--zenoh-config",
                                   str(root / "workers/w1/zenoh.json5")],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
        for p in procs:
            stack.callback(p.wait, 30)
            stack.callback(p.terminate)
        flooder = ["--zenoh-config", str(root / "workers/flood/zenoh.json5")]
        operator = ["--zenoh-config", str(root / "operators/op/zenoh.json5")]
        s = stack.enter_context(_closing(session(None, operator[1])))
        run = _up(s, "operator.op")
        quiet = _children([], flooder, operator, rate, seconds, False, run)
        flooded = _children([], flooder, operator, rate, seconds, True, run)
        counters = _counters(s, "operator.op")
    return {"quiet": quiet, "deploy": flooded,
            "deploy_dropped": {k: v for k, v in counters.items() if k.startswith("dropped")}}


def phase_door(tmp: Path, port: int, rate: float, seconds: float) -> dict[str, Any]:
    endpoint = f"tcp/127.0.0.1:{port}"
    connect = ["--connect", endpoint]
    with ExitStack() as stack:
        procs = [subprocess.Popen([*ENS3, "coordinator", str(TINY), "--db", str(tmp / "l.db"),
                                   "--generations", "100000", "--listen", endpoint],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL),
                 subprocess.Popen([*ENS3, "worker", *connect], stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL)]
        for p in procs:
            stack.callback(p.wait, 30)
            stack.callback(p.terminate)
        s = stack.enter_context(_closing(session(endpoint, None)))
        run = _up(s, "operator.op")
        quiet = _children(connect, [], ["--as", "operator.op"], rate, seconds, False, run)
        own = _children(connect, ["--as", "worker.flood"], ["--as", "operator.op"], rate,
                        seconds, True, run)
        counters = _counters(s, "operator.op")
        shared = _children(connect, ["--as", "bare"], ["--as", "bare"], rate, seconds, True,
                           run)
    return {"quiet": quiet, "door": own, "shared": shared,
            "door_dropped": {k: v for k, v in counters.items() if k.startswith("dropped")}}


class _closing:
    def __init__(self, s: Any):
        self.s = s

    def __enter__(self) -> Any:
        return self.s

    def __exit__(self, *exc: object) -> None:
        self.s.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rate", type=float, default=2000.0, help="flooder's queries a second")
    ap.add_argument("--seconds", type=float, default=10.0, help="each phase's length")
    ap.add_argument("--smoke", action="store_true", help="a tiny size for the suite")
    ap.add_argument("--flood", action="store_true", help="be the flooder (one JSON line)")
    ap.add_argument("--probe", action="store_true", help="be the operator (one JSON line)")
    ap.add_argument("--connect")
    ap.add_argument("--zenoh-config")
    ap.add_argument("--as", dest="as_", help="the identity whose door to use (`bare`: none)")
    ap.add_argument("--run", help="the run's key (default: the first that announces work)")
    ap.add_argument("--count", type=int, default=50)
    ap.add_argument("--every", type=float, default=0.1)
    args = ap.parse_args()
    if args.flood or args.probe:
        return child(args)
    if args.smoke:  # the loopback door only: the deploy phase costs a TLS coordinator more
        args.rate, args.seconds = 400.0, 1.0
    from ens3.worker.pool import free_loopback_port

    with tempfile.TemporaryDirectory(prefix="ens3-flood-") as tmp:
        started = time.monotonic()
        out = phase_door(Path(tmp), free_loopback_port(), args.rate, args.seconds)
        if not args.smoke:
            deploy = phase_deploy(Path(tmp), free_loopback_port(), args.rate, args.seconds)
            out |= {"tls_quiet": deploy.pop("quiet"), **deploy}
    base = out["quiet"]["probe"]
    base_share = base["answered_1s"] / max(1, base["asked"])
    print(f"status flood at {args.rate:.0f}/s for {args.seconds:.0f} s a phase "
          f"({time.monotonic() - started:.0f} s in all); operator queries answered within 1 s:")
    for name in ("quiet", "door", "shared", "tls_quiet", "deploy"):
        if name not in out:
            continue
        p, f = out[name]["probe"], out[name].get("flood", {})
        share = p["answered_1s"] / max(1, p["asked"])
        print(f"  {name:7s} {p['answered_1s']:4d} of {p['asked']:4d} ({100 * share:5.1f} %, "
              f"{share / base_share if base_share else float('nan'):.2f}x quiet; slowest "
              f"{p['slowest_s']} s)" + (f"  flooder sent {f.get('sent')} ({f.get('rate')}/s)"
                                        if f else ""))
    if "deploy_dropped" in out:
        print(f"  dropped by the TLS coordinator: {out['deploy_dropped'] or 'nothing'} (the "
              "ACL denies a worker certificate's queries at the router)")
    print(f"  dropped by the loopback coordinator's door: {out['door_dropped']}")
    print(json.dumps({k: v for k, v in out.items()}), file=sys.stderr)


if __name__ == "__main__":
    main()
