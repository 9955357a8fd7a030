"""Chaos benchmark: one run under worker SIGKILLs, coordinator SIGKILLs + --resume, and a
stream of hostile messages — against the same run undisturbed (``ens3 run --inline``).

In one run of the tiny experiment (tests/integration/tiny.toml, ``--generations G``):

* two sim workers, one SIGKILLed (whole process group) at a random moment every 1.5–3 s
  and started again (``--worker-kills`` wanted);
* the coordinator SIGKILLed at a random moment every 3–6 s once its run is stored, and
  restarted with ``--resume``, ``--coordinator-kills`` times;
* a hostile peer sending at least ``--hostile`` messages: malformed JSON, wrong schema, NaN,
  2^63 ids, impossible fitness with a real lease token, made-up and missing tokens, another
  job's token, lease-then-error, oversize payloads, and replays of valid submits it made
  earlier (it evaluates a few jobs honestly with the real simulator to have some);
* and the same peer with working credentials (issue 16): a *liar* leasing jobs and
  submitting plausible fitness (inside eq. (2)'s range) with their real tokens, a *framer*
  leasing and reporting errors in an honest worker's name, a *hoarder* leasing as a
  robot-worker and never submitting (then vanishing), a *flooder* sending 7 MB submits.

It prints the lineage hash of both runs, evaluations lost and duplicated, how the hostile
messages were answered, the re-computations verification cost, and the coordinator's peak
memory (VmHWM, the largest of its lives).

Then the attacks on time (issue 35), each in a run of its own with two honest workers and no
kills (``--timed-generations`` generations), beside an honest run of the same size:

* a *stalling vanisher*: leases one job, drops its liveliness token just before the lease's
  deadline, declares a new one and leases again at once, for ever;
* a *slowloris*: leases one job and sends its true result 0.9 × the lease period late;
* a *replayer*: evaluates a job honestly, then sends 1,024 copies of that accepted result per
  submit, 100 submits a second;
* a *bumper*: true fitness and steps, ``bumped`` flipped (a new identity once caught).

For each: how long the run's longest generation stayed open and the run's serving time against
the honest run's (a ratio), the attacker's lease period, what its messages met, and whether the
lineage equals ``ens3 run --inline``'s.

    python bench/chaos.py [--generations 240] [--worker-kills 20] [--coordinator-kills 10]
                          [--hostile 10000] [--timed-generations 12]
                          [--attacks vanisher,slowloris,replayer,bumper]
    python bench/chaos.py --smoke     # a tiny size, for the suite: seconds
    python bench/chaos.py --status-flood  # 2,000 status queries/s from a worker certificate
                                          # while an operator asks: bench/flood.py
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import itertools
import json
import os
import random
import re
import signal
import sqlite3
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from contextlib import closing
from pathlib import Path
from typing import Any

import zenoh

from ens3.common import keys, limits
from ens3.common.messages import (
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
from ens3.worker.pool import loopback_endpoint

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "tests" / "integration" / "tiny.toml"
ENS3 = [sys.executable, "-m", "ens3"]
WANTED: dict[str, int] = {}


def env() -> dict[str, str]:
    e = dict(os.environ)
    e["PYTHONPATH"] = str(ROOT)
    return e


def spawn(args: list[str], log: Path) -> subprocess.Popen[bytes]:
    with open(log, "ab") as sink:
        return subprocess.Popen([*ENS3, *args], stdout=sink, stderr=subprocess.STDOUT,
                                env=env(), start_new_session=True)


def kill(p: subprocess.Popen[bytes]) -> None:
    if p.poll() is None:
        os.killpg(p.pid, signal.SIGKILL)
    p.wait()


def peak_kb(pid: int) -> int:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


def query(db: Path, sql: str) -> list[tuple[Any, ...]]:
    if not db.exists():
        return []
    try:
        with closing(sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=10)) as con:
            return con.execute(sql).fetchall()
    except sqlite3.OperationalError:
        return []


def lineage_hash(db: Path) -> str:
    parts = [query(db, "SELECT generation, stage, world, stats FROM generations "
                       "ORDER BY generation"),
             query(db, "SELECT generation, number, role, fitness FROM members "
                       "ORDER BY generation, number"),
             query(db, "SELECT number, parent_number, birth_generation, mutations, genome "
                       "FROM individuals ORDER BY number"),
             query(db, "SELECT generation, number, episode, fitness, steps, bumped "
                       "FROM evaluations ORDER BY generation, number, episode")]
    return hashlib.sha256(json.dumps(parts, default=str).encode()).hexdigest()[:16]


def run_key(db: Path) -> str | None:
    rows = query(db, "SELECT experiment FROM runs")
    return str(json.loads(rows[0][0])["key"]) if rows else None


def started_run(db: Path) -> bool:
    """The run and its first generation are stored: a SIGKILL now leaves a resumable run."""
    return bool(query(db, "SELECT count(*) FROM generations") and
                query(db, "SELECT count(*) FROM generations")[0][0])


def finished(db: Path) -> bool:
    return query(db, "SELECT status FROM runs") == [("finished",)]


class Hostile(threading.Thread):
    """A peer that sends every kind of bad message it can, and tallies the answers."""

    def __init__(self, endpoint: str, db: Path, total: int, stop: threading.Event):
        super().__init__(daemon=True)
        self.endpoint, self.db, self.total, self.stop = endpoint, db, total, stop
        self.sent = 0
        self.answers: Counter[str] = Counter()
        self.replays: list[tuple[str, bytes, bytes]] = []
        self.hoarders: list[tuple[float, Any]] = []  # (vanish at, its liveliness token)
        self.hold_s, self.flood = 40.0, 40

    def ask(self, s: zenoh.Session, key: str, payload: bytes,
            attachment: bytes | None = None) -> str:
        self.sent += 1
        try:
            for reply in s.get(key, payload=payload, attachment=attachment, timeout=1.0):
                if reply.ok is None:
                    return "error reply"
                body = bytes(reply.ok.payload.to_bytes())
                if "/submit/" in key:
                    return "submit: " + ",".join(sorted(set(decode(SubmitReply, body).outcomes)))
                return "ok reply"
        except zenoh.ZError:
            return "zenoh error"
        time.sleep(0.1)  # the coordinator is down: wait for it rather than spend the budget
        return "no reply (coordinator down)"

    def submit(self, s: zenoh.Session, run: str, who: str, results: list[Result],
               name: str | None = None) -> str:
        """A submit as ``who`` (its key), naming ``name`` in the payload, with the header."""
        body = encode(SubmitRequest(worker_id=name or who, results=results))
        return self.ask(s, keys.submit(run, who), body, submit_header(results))

    def lease(self, s: zenoh.Session, run: str, worker: str, n: int, name: str | None = None,
              kind: str = "sim") -> list[LeasedJob]:
        self.sent += 1
        req = LeaseRequest(worker_id=name or worker, max_jobs=n, kind=kind,
                           capabilities=[kind], sim_version=limits.sim_version())
        try:
            for reply in s.get(keys.lease(run, worker), timeout=1.0, payload=encode(req)):
                if reply.ok is not None:
                    return decode(LeaseReply, bytes(reply.ok.payload.to_bytes())).jobs
        except zenoh.ZError:
            pass
        return []

    def run(self) -> None:
        s = open_session(make_config(connect=[self.endpoint]))
        try:
            while self.sent < self.total and not self.stop.is_set():
                run = run_key(self.db)
                if run is None:
                    time.sleep(0.1)
                    continue
                self.round(s, run)
        finally:
            s.close()

    def round(self, s: zenoh.Session, run: str) -> None:
        """One of each kind of attack (about 25 messages)."""
        who = f"evil-{self.sent // 200}"  # a new name now and then: a quarantined one is refused
        sub = keys.submit(run, who)
        valid = b""
        if jobs := self.lease(s, run, who, 1):  # a real token: bodies past it are parsed
            valid = f"{jobs[0].job_id}:{jobs[0].token}".encode()
        for body in (b"{not json", b'{"schema": 99}', b"",
                     b'{"schema":1,"worker_id":"e","results":[{"job_id":1,"fitness":NaN}]}',
                     b'{"schema":1,"worker_id":"e","results":[{"job_id":%d}]}' % 2**63,
                     b'{"schema":1,"worker_id":"e","results":[{"job_id":1,"steps":%d}]}'
                     % 2**63, b"[" * 5000 + b"]" * 5000):
            self.answers[self.ask(s, sub, body, valid or None)] += 1
        self.answers[self.ask(s, keys.lease(run, who), b'{"schema":1,"worker_id":""}')] += 1
        self.answers[self.ask(s, keys.control(run), b'{"schema":1,"changes":{"task.k1":"NaN"}}')] += 1
        for r in (Result(job_id=1, fitness=1.0, steps=1),
                  Result(job_id=2, fitness=1.0, steps=1, token="ab" * 16)):
            self.answers[self.submit(s, run, who, [r])] += 1
        if jobs:  # give it back as an error (lease-then-error)
            err = Result(job_id=jobs[0].job_id, error="boom", token=jobs[0].token)
            self.answers["lease-then-error: " + self.submit(s, run, who, [err])] += 1
        self.insiders(s, run)
        jobs = self.lease(s, run, who, 2)
        if len(jobs) == 2:
            a, b = jobs
            forged = [Result(job_id=a.job_id, fitness=1e308, steps=a.spec.steps, token=a.token),
                      Result(job_id=a.job_id, fitness=1.0, steps=a.spec.steps + 1,
                             token=a.token),
                      Result(job_id=b.job_id, fitness=1.0, steps=1, token=a.token)]
            for r in forged:
                self.answers[self.submit(s, run, who, [r])] += 1
            if len(self.replays) < 5:  # an honest result, to replay for ever after
                from ens3.worker.job import run_jobs

                results = run_jobs([(b.job_id, b.spec)])
                honest = [results[0].model_copy(update={"token": b.token})]
                self.answers["honest: " + self.submit(s, run, who, honest)] += 1
                self.replays.append((who, encode(SubmitRequest(worker_id=who, results=honest)),
                                     submit_header(honest)))
            else:
                err = Result(job_id=b.job_id, error="boom", token=b.token)  # lease-then-error
                self.answers[self.submit(s, run, who, [err])] += 1
        for name, old, header in self.replays:
            self.answers["replay: " + self.ask(s, keys.submit(run, name), old, header)] += 1

    def insiders(self, s: zenoh.Session, run: str) -> None:
        """Peers with working credentials: a liar, a framer, a hoarder, a flooder."""
        n = self.sent // 100
        liar = f"liar-{n}"  # caught and quarantined at its generation's end: a new one
        if jobs := self.lease(s, run, liar, 2):
            lies = [Result(job_id=j.job_id, fitness=1.99 * j.spec.steps, steps=j.spec.steps,
                           token=j.token) for j in jobs]
            self.answers["liar: " + self.submit(s, run, liar, lies)] += 1
        victim = "worker.victim"  # the framer writes another identity's name
        self.answers[f"framer lease: {len(self.lease(s, run, 'framer', 4, name=victim))} jobs"] += 1
        frame = Result(job_id=1, error="boom", token="ab" * 16)
        self.answers["framer error: " + self.submit(s, run, "framer", [frame], name=victim)] += 1
        if self.sent % 1000 < 25:  # a hoarder: asks for 1,024 jobs as a robot-worker
            hoarder = f"hoarder-{self.sent // 1000}"
            token = s.liveliness().declare_token(keys.worker_token(hoarder, "0"))
            time.sleep(0.3)
            got = self.lease(s, run, hoarder, 1024, kind="robot")
            self.answers[f"hoarder: {len(got)} jobs, targets "
                         f"{sorted({j.target for j in got})}"] += 1
            self.hoarders.append((time.monotonic() + self.hold_s, token))
        while self.hoarders and self.hoarders[0][0] < time.monotonic():
            self.hoarders.pop(0)[1].undeclare()  # it vanishes: its leases go back
        if self.sent % 500 < 25:  # a flooder: 7 MB submits as fast as they go
            big = b'{"schema":1,"worker_id":"flooder","results":[{"job_id":1,"error":"' \
                  + b"x" * 7_000_000 + b'"}]}'
            for _ in range(self.flood):
                self.sent += 1
                with contextlib.suppress(zenoh.ZError):
                    s.get(keys.submit(run, "flooder"), payload=big, attachment=b"1:ab",
                          timeout=0.5)
            self.answers["flood: 7 MB submits sent"] += self.flood


class Attacker(threading.Thread):
    """One attack on time (see the module doc), by a peer with working credentials."""

    def __init__(self, kind: str, endpoint: str, db: Path, stop: threading.Event):
        super().__init__(daemon=True)
        self.kind, self.endpoint, self.db, self.stop = kind, endpoint, db, stop
        self.answers: Counter[str] = Counter()
        self.periods: list[float] = []  # lease periods it was given, s
        self.same_job = self.leases = 0  # leases of the very job it had just given back
        self.identity = f"worker.{kind}"
        self.caught = 0

    def run(self) -> None:
        s = open_session(make_config(connect=[self.endpoint]))
        self.token = s.liveliness().declare_token(keys.worker_token(self.identity, "0"))
        last: int | None = None
        try:
            while not self.stop.is_set():
                run = run_key(self.db)
                jobs = self.lease(s, run, 1) if run else []
                if not jobs:
                    self.stop.wait(0.05)
                    continue
                job = jobs[0]
                self.leases += 1
                self.same_job += job.job_id == last
                last = job.job_id
                self.periods.append(job.deadline - time.time())
                assert run is not None
                getattr(self, self.kind)(s, run, job)
        finally:
            s.close()

    def lease(self, s: zenoh.Session, run: str, n: int) -> list[LeasedJob]:
        req = LeaseRequest(worker_id=self.identity, max_jobs=n, sim_version=limits.sim_version())
        try:
            for reply in s.get(keys.lease(run, self.identity), timeout=2.0, payload=encode(req)):
                if reply.ok is not None:
                    return decode(LeaseReply, bytes(reply.ok.payload.to_bytes())).jobs
                why = bytes(reply.err.payload.to_bytes()).decode()
                self.answers["lease refused: " + why[:60]] += 1
                if "quarantined" in why and self.kind == "bumper":  # caught: a new certificate
                    self.caught += 1
                    self.identity = f"worker.bumper{self.caught}"
        except zenoh.ZError:
            pass
        return []

    def send(self, s: zenoh.Session, run: str, results: list[Result],
             header: bytes | None = None) -> str:
        body = encode(SubmitRequest(worker_id=self.identity, results=results))
        try:
            for reply in s.get(keys.submit(run, self.identity), payload=body, timeout=2.0,
                               attachment=header or submit_header(results)):
                if reply.ok is None:
                    return "refused: " + bytes(reply.err.payload.to_bytes()).decode()[:50]
                return ",".join(sorted(set(decode(SubmitReply, bytes(
                    reply.ok.payload.to_bytes())).outcomes)))
        except zenoh.ZError:
            pass
        return "no reply"

    def vanisher(self, s: zenoh.Session, run: str, job: LeasedJob) -> None:
        self.stop.wait(max(0.0, job.deadline - time.time() - 0.3))
        self.token.undeclare()  # just before the deadline: gone, and back at once
        self.token = s.liveliness().declare_token(
            keys.worker_token(self.identity, str(self.leases)))

    def slowloris(self, s: zenoh.Session, run: str, job: LeasedJob) -> None:
        from ens3.worker.job import run_jobs

        late = time.time() + 0.9 * (job.deadline - time.time())
        result = run_jobs([(job.job_id, job.spec)])[0].model_copy(update={"token": job.token})
        self.stop.wait(max(0.0, late - time.time()))
        self.answers["true result 0.9 x late: " + self.send(s, run, [result])] += 1

    def replayer(self, s: zenoh.Session, run: str, job: LeasedJob) -> None:
        from ens3.worker.job import run_jobs

        result = run_jobs([(job.job_id, job.spec)])[0].model_copy(update={"token": job.token})
        self.answers["honest: " + self.send(s, run, [result])] += 1
        copies = [result] * 1024
        header = b",".join([f"{job.job_id}:{job.token}".encode()] * 1024)
        until = time.monotonic() + 2.0
        while time.monotonic() < until and not self.stop.is_set():
            self.answers["1,024 copies: " + self.send(s, run, copies, header)] += 1
            self.answers["1,024 copies, one header pair: "
                          + self.send(s, run, copies, submit_header([result]))] += 1
            self.stop.wait(0.02)  # with two sends a round: ~100 submits a second

    def bumper(self, s: zenoh.Session, run: str, job: LeasedJob) -> None:
        from ens3.worker.job import run_jobs

        r = run_jobs([(job.job_id, job.spec)])[0]
        lie = r.model_copy(update={"token": job.token, "bumped": not r.bumped})
        self.answers["bumped flipped: " + self.send(s, run, [lie])] += 1


def timed_run(t: Path, generations: int, attacks: list[str]) -> dict[str, Any]:
    """One run of TINY with two honest workers and the ``attacks``: its figures."""
    name = "-".join(attacks) or "honest"
    db, log = t / f"{name}.sqlite", t / f"{name}.log"
    endpoint = loopback_endpoint()
    coord = spawn(["coordinator", str(TINY), "--db", str(db), "--generations",
                   str(generations), "--listen", endpoint], log)
    workers = [spawn(["worker", "--connect", endpoint], log) for _ in range(2)]
    stop = threading.Event()
    attackers = [Attacker(kind, endpoint, db, stop) for kind in attacks]
    for a in attackers:
        a.start()
    try:
        coord.wait(900)
    finally:
        stop.set()
        for p in (*workers, coord):
            kill(p)
        for a in attackers:
            a.join(30)
    if not finished(db):
        raise SystemExit(f"the {name} run did not finish; its log:\n{log.read_text()[-3000:]}")
    t0 = query(db, "SELECT MIN(created_at) FROM evaluations")[0][0]
    times = [t0] + [c for (c,) in query(db, "SELECT completed_at FROM generations "
                                            "ORDER BY generation")]
    return {"name": name, "db": db, "serving_s": times[-1] - t0,
            "open_s": max(b - a for a, b in itertools.pairwise(times)),
            "attackers": attackers,
            "from_attackers": query(db, "SELECT count(*) FROM evaluations WHERE worker_id IN "
                                        "('worker.vanisher', 'worker.slowloris', "
                                        "'worker.replayer') OR worker_id LIKE 'worker.bumper%'"
                                    )[0][0],
            "log": log.read_text(errors="replace")}


def timing(ref: Path, t: Path, generations: int, attacks: list[list[str]]) -> None:
    """The attacks on time, each against the honest run: printed."""
    honest = timed_run(t, generations, [])
    print(f"\nattacks on time: {generations} generations of tiny.toml, two honest workers; "
          f"honest run: {honest['serving_s']:.1f} s serving, longest generation open "
          f"{honest['open_s']:.1f} s, lineage "
          f"{'IDENTICAL to' if lineage_hash(honest['db']) == lineage_hash(ref) else 'DIFFERENT from'}"
          " --inline")
    for kinds in attacks:
        m = timed_run(t, generations, kinds)
        same = lineage_hash(m["db"]) == lineage_hash(ref)
        print(f"{m['name']:>20}: serving {m['serving_s']:.1f} s = "
              f"{m['serving_s'] / honest['serving_s']:.2f}x the honest run; longest generation "
              f"open {m['open_s']:.1f} s ({m['open_s'] / honest['open_s']:.2f}x); lineage "
              f"{'IDENTICAL to' if same else 'DIFFERENT from'} --inline; "
              f"{m['from_attackers']} results of the attackers in the lineage")
        for a in m["attackers"]:
            periods = sorted(a.periods)
            period = periods[len(periods) // 2] if periods else 0.0
            print(f"{'':>22}{a.kind}: {a.leases} leases (median period {period:.1f} s, first "
                  f"{a.periods[0] if a.periods else 0:.1f} s), {a.same_job} of them the job it "
                  "had just given back")
            for what, n in a.answers.most_common(6):
                print(f"{'':>24}{n:>6}  {what}")
        backups = re.findall(r"backups leased (\d+), won (\d+)", m["log"])
        if backups:
            print(f"{'':>22}backup leases {sum(int(x) for x, _ in backups)}, first in "
                  f"{sum(int(y) for _, y in backups)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--generations", type=int, default=240)
    ap.add_argument("--worker-kills", type=int, default=20)
    ap.add_argument("--coordinator-kills", type=int, default=10)
    ap.add_argument("--hostile", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--timed-generations", type=int, default=12,
                    help="generations of each attack-on-time run")
    ap.add_argument("--attacks", default="vanisher,slowloris,replayer,bumper",
                    help="attacks on time, comma-separated, each in a run of its own ('' none)")
    ap.add_argument("--smoke", action="store_true",
                    help="a tiny size for the suite: 6 generations, 2 worker kills, 1 "
                         "coordinator kill, 400 hostile messages, short hoards and floods")
    ap.add_argument("--status-flood", action="store_true",
                    help="instead: the status flooder of bench/flood.py (the share of operator "
                         "queries answered within 1 s)")
    args = ap.parse_args()
    if args.status_flood:  # a module of its own (bench/flood.py), run as a script
        sys.exit(subprocess.call([sys.executable, str(Path(__file__).with_name("flood.py")),
                                  *(["--smoke"] if args.smoke else [])]))
    attacks = [[a] for a in args.attacks.split(",") if a]
    if args.smoke:
        args.generations, args.worker_kills, args.coordinator_kills = 6, 2, 1
        args.hostile, args.timed_generations = 400, 2
        attacks = [["vanisher", "slowloris"]]  # one run with both: the code runs, in seconds
    WANTED.update(worker=args.worker_kills, coordinator=args.coordinator_kills)
    rng = random.Random(args.seed)
    gens = str(args.generations)
    with tempfile.TemporaryDirectory(prefix="ens3-chaos-") as tmp:
        t = Path(tmp)
        ref = t / "ref.sqlite"
        started = time.monotonic()
        subprocess.run([*ENS3, "run", str(TINY), "--inline", "--db", str(ref),
                        "--generations", gens], env=env(), check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        undisturbed_s = time.monotonic() - started
        db, log = t / "chaos.sqlite", t / "chaos.log"
        endpoint = loopback_endpoint()
        listen = ["--listen", endpoint]
        started = time.monotonic()
        coord = spawn(["coordinator", str(TINY), "--db", str(db), "--generations", gens,
                       *listen], log)
        workers = [spawn(["worker", "--connect", endpoint], log) for _ in range(2)]
        stop = threading.Event()
        hostile = Hostile(endpoint, db, args.hostile, stop)
        if args.smoke:
            hostile.hold_s, hostile.flood = 1.0, 5
        hostile.start()
        kills = Counter[str]()
        peak = 0
        next_worker = time.monotonic() + rng.uniform(1.5, 3.0)
        next_coord = time.monotonic() + rng.uniform(3.0, 6.0)
        deadline = time.monotonic() + 900
        try:
            while True:
                peak = max(peak, peak_kb(coord.pid))
                now = time.monotonic()
                if coord.poll() is not None:
                    if finished(db):
                        break
                    if now > deadline:
                        raise SystemExit("the chaos run did not finish in 15 minutes; its log:\n"
                                         + log.read_text()[-3000:])
                    coord = spawn(["coordinator", "--resume", str(db), *listen], log)
                if now >= next_worker:
                    i = rng.randrange(len(workers))
                    kill(workers[i])
                    kills["worker"] += 1
                    workers[i] = spawn(["worker", "--connect", endpoint], log)
                    next_worker = now + rng.uniform(1.5, 3.0)
                if now >= next_coord and coord.poll() is None and started_run(db):
                    peak = max(peak, peak_kb(coord.pid))
                    kill(coord)
                    kills["coordinator"] += 1
                    if kills["coordinator"] < args.coordinator_kills:
                        next_coord = now + rng.uniform(3.0, 6.0)
                    else:
                        next_coord = float("inf")
                time.sleep(0.05)
        finally:
            stop.set()
            for p in (*workers, coord):
                kill(p)
            hostile.join(30)
            verified = verifications(log)
        chaos_s = time.monotonic() - started
        if not finished(db):
            raise SystemExit(f"the chaos run did not finish; its log:\n{log.read_text()[-3000:]}")
        report(ref, db, kills, hostile, peak, undisturbed_s, chaos_s, verified)
        if attacks:
            short = t / "short.sqlite"  # the reference at the attack runs' length
            subprocess.run([*ENS3, "run", str(TINY), "--inline", "--db", str(short),
                            "--generations", str(args.timed_generations)], env=env(),
                           check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            timing(short, t, args.timed_generations, attacks)


def verifications(log: Path) -> tuple[int, int, int]:
    """(liars caught, results re-computed, results accepted) over the coordinators' lives,
    from their logs (a SIGKILLed life's figures are lost)."""
    text = log.read_text(errors="replace")
    found = re.findall(r"verification re-computed (\d+) of (\d+) accepted", text)
    return (text.count("quarantined: result of"), sum(int(a) for a, _ in found),
            sum(int(b) for _, b in found))


def report(ref: Path, db: Path, kills: Counter[str], hostile: Hostile, peak_kb: int,
           undisturbed_s: float, chaos_s: float, verified: tuple[int, int, int]) -> None:
    expected = query(ref, "SELECT count(*) FROM evaluations")[0][0]
    got, distinct = query(db, "SELECT count(*), count(DISTINCT job_id) FROM evaluations")[0]
    slots = query(db, "SELECT count(*) FROM (SELECT DISTINCT generation, number, episode "
                      "FROM evaluations)")[0][0]
    evil = query(db, "SELECT count(*) FROM evaluations WHERE worker_id LIKE 'evil-%'")[0][0]
    insiders = query(db, "SELECT count(*) FROM evaluations WHERE worker_id LIKE 'liar-%' "
                         "OR worker_id LIKE 'hoarder-%' OR worker_id IN ('framer', "
                         "'worker.victim', 'flooder')")[0][0]
    quarantined = query(db, "SELECT count(*) FROM jobs WHERE state = 'quarantined'")[0][0]
    same = lineage_hash(ref) == lineage_hash(db)
    if kills["worker"] < WANTED["worker"] or kills["coordinator"] < WANTED["coordinator"]:
        print(f"note: the run ended after {dict(kills)} kills, fewer than asked "
              f"({WANTED}): give more --generations")
    print(f"{'':28}{'undisturbed':>14}{'chaos':>14}")
    print(f"{'lineage hash':28}{lineage_hash(ref):>14}{lineage_hash(db):>14}"
          f"   {'IDENTICAL' if same else 'DIFFERENT'}")
    print(f"{'evaluations':28}{expected:>14}{got:>14}")
    print(f"{'wall time, s':28}{undisturbed_s:>14.1f}{chaos_s:>14.1f}")
    print(f"worker SIGKILLs {kills['worker']}, coordinator SIGKILLs + --resume "
          f"{kills['coordinator']}, hostile messages {hostile.sent}")
    print(f"evaluations lost {expected - slots}, duplicated {got - distinct}, "
          f"quarantined jobs {quarantined}, accepted from the hostile peer {evil} "
          f"(its honest results only), from the liar/framer/hoarder/flooder {insiders}")
    caught, recomputed, accepted = verified
    print(f"liars caught by re-computation and quarantined: {caught}; re-computed "
          f"{recomputed} of {accepted} accepted results ({100 * recomputed / max(1, accepted):.1f} %"
          f", the lives that ended normally)")
    print("hostile messages answered:")
    for what, n in hostile.answers.most_common():
        print(f"  {n:>7}  {what}")
    print(f"coordinator peak memory (VmHWM, largest of its lives): {peak_kb / 1024:.0f} MiB")


if __name__ == "__main__":
    main()
