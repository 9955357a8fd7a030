"""Dispatch benchmark: coordinator + zenoh + SQLite end to end, with 2 to 64 no-op workers.

1. No-op throughput: K worker processes that answer every leased job at once, against the
   real dispatcher and store (evaluations/s), directly or through a zenoh router process
   (``--router``), or through a mesh of two router processes in network namespaces with
   workers behind each (``--mesh``, root only). Baselines measured in the same run: the store
   alone (lease + submit in one process, no transport); the same path with 2 workers —
   ``ratio_to_2_workers`` says how flat the rate stays as workers are added; and the same
   workers on the same path against a null coordinator that answers without storing or
   checking anything (``NullCoordinator``) — ``ceiling_per_s`` is the most any coordinator
   could get from these workers on these cores. Printed beside it: Jain's fairness index over the
   workers' identities, lease round trip p50/p99 as the workers saw it, the coordinator's CPU
   per evaluation and RSS, bytes on the wire and in SQLite per evaluation, the workers table.
2. Scaling (unless ``--no-scaling``): the default run (experiments/obstacle_avoidance.toml,
   6 generations) with 1 and with 2 real workers; efficiency = T1 / (2 · T2).

A no-op worker (``--worker lean``, the default) speaks the real protocol — its liveliness
token, LeaseRequest, SubmitRequest with the lease tokens, waiting for the ack — but only
reads the job ids and tokens out of a lease reply: the coordinator is what is measured.
``--worker real`` runs the sim worker's own loop (``ens3.worker.sim_worker.Worker``: it
validates every job it gets, ``ens3.worker.guard``) around a no-op evaluator; ``--worker mix``
makes half the workers real sim workers — that loop with the simulator itself, running
each job's ``--steps``-step episode in pymunk — beside lean no-op ones (Jain's index is then
given per kind: a simulating worker does less by design).

    python bench/dispatch.py [--jobs 20000] [--workers 2] [--router | --mesh]
                             [--worker lean|real|mix] [--steps 1] [--json] [--smoke]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import queue
import resource
import signal
import sqlite3
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from contextlib import closing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ens3.common import keys, limits
from ens3.common.messages import (
    LeasedJob,
    LeaseRequest,
    Result,
    SubmitReply,
    SubmitRequest,
    encode,
    submit_header,
)
from ens3.common.network import Genome
from ens3.coordinator.dispatch.dispatcher import DispatchSettings, ZenohDispatcher, lease_reply
from ens3.coordinator.store.records import (
    EvaluationResult,
    LeasedJobInfo,
    NewIndividual,
    NewJob,
    NewMember,
)
from ens3.coordinator.store.sqlite import Store

ROOT = Path(__file__).resolve().parents[1]
RUN_KEY = "bench"
# A job the real worker's guard accepts (so --worker real works), and small: the transport
# and the store are measured, not JSON of worlds (docs/scale.md gives the real payload's size).
WORLD = {"name": "noop", "arena": {"width": 1000, "height": 1000}, "starts": [{"pose": [500, 500, 0]}]}


def noop(jobs: list[LeasedJob]) -> list[Result]:
    """The real worker's evaluator, doing nothing (the worker's guard adds the tokens)."""
    return [Result(job_id=j.job_id, fitness=1.0, steps=1) for j in jobs]


def payload(steps: int = 1) -> dict[str, Any]:
    return {"genome": Genome.empty(8, 2).model_dump(mode="json"), "world": WORLD, "robot": {},
            "task": {}, "seed": 0, "steps": steps, "start": None, "trace": False}


def fill(store: Store, run_id: int, n_jobs: int, per_individual: int = 100,
         steps: int = 1) -> int:
    spec = payload(steps)
    n_ind = max(1, n_jobs // per_individual)
    inds = [NewIndividual(i, spec["genome"], None, 0, [], 0, 0) for i in range(n_ind)]
    jobs = [NewJob(run_id, 0, i, e, 0, "sim", "selection", spec)
            for i in range(n_ind) for e in range(per_individual)]
    store.start_generation(run_id, 0, 0, "x", inds, [NewMember(i, "initial") for i in range(n_ind)],
                           jobs)
    return len(jobs)


def store_only(n_jobs: int, batch: int) -> float:
    """Evaluations/s of the store alone: lease and submit batches in one process, one
    transaction (one commit) per lease and its submit."""
    with tempfile.TemporaryDirectory() as d, Store.open(Path(d) / "b.sqlite") as store:
        run = store.create_run("bench", {}, 1, "bench", {})
        n = fill(store, run, n_jobs)
        t = time.perf_counter()
        while True:
            with store.batch():  # one lease and its submit per transaction, as a burst of two
                jobs = store.lease("w", {"sim"}, batch, 60.0, time.time(), run)
                store.submit_many([(j.id, "w", EvaluationResult(1.0, 1, False, 0.0))
                                   for j in jobs], time.time())
            if not jobs:
                break
        return n / (time.perf_counter() - t)


# ---- processes: a router, no-op workers ----------------------------------------------------


def router_main(listen: str, connect: list[str] | None = None) -> None:
    """A zenoh router: a Python session in router mode (no zenohd needed), until SIGTERM."""
    from ens3.deployment.zenoh_config import make_config, open_session

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    config = make_config(listen=[listen], connect=connect)
    config.insert_json5("mode", '"router"')
    session = open_session(config)
    stop.wait()
    session.close()


def _open_client(endpoint: str, router: bool) -> Any:
    """A session connected to ``endpoint``; through a router as a zenoh client (it talks
    through its router only, never peer to peer), which needs the router up: retried."""
    from ens3.common.errors import Ens3Error
    from ens3.deployment.zenoh_config import make_config, open_session

    deadline = time.monotonic() + 60
    while True:
        config = make_config(connect=[endpoint], config_file=None)
        if router:
            config.insert_json5("mode", '"client"')
        try:
            return open_session(config)
        except Ens3Error:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


def lean_worker(endpoint: str, router: bool, wid: str, batch: int, out: str) -> None:
    """A no-op worker: lease, answer every job at once, submit until acked; on SIGTERM write
    its lease round trips and bytes to ``out``."""
    import zenoh

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    session = _open_client(endpoint, router)
    token = session.liveliness().declare_token(keys.worker_token(wid, "0"))
    wake = threading.Event()
    sub = session.declare_subscriber(keys.announce(RUN_KEY), lambda _s: wake.set())
    ask = encode(LeaseRequest(worker_id=wid, host="bench", max_jobs=batch,
                              sim_version=limits.sim_version()))
    rtts: list[float] = []
    wire = [0, 0]  # bytes, evaluations

    def query(key: str, body: bytes, header: bytes | None = None) -> bytes | None:
        try:
            for reply in session.get(key, payload=body, attachment=header, timeout=10.0):
                if reply.ok is not None:
                    return bytes(reply.ok.payload.to_bytes())
        except zenoh.ZError:
            pass
        return None

    while not stop.is_set():
        t = time.perf_counter()
        reply = query(keys.lease(RUN_KEY, wid), ask)
        jobs = json.loads(reply)["jobs"] if reply else []
        if not jobs:
            wake.wait(0.05)
            wake.clear()
            continue
        rtts.append(time.perf_counter() - t)
        results = [Result(job_id=j["job_id"], fitness=1.0, steps=1, token=j["token"]) for j in jobs]
        body = encode(SubmitRequest(worker_id=wid, results=results))
        header = submit_header(results)  # the tokens, checked before the body is parsed
        while query(keys.submit(RUN_KEY, wid), body, header) is None and not stop.is_set():
            time.sleep(0.05)
        wire[0] += len(ask) + len(reply or b"") + len(body)
        wire[1] += len(jobs)
    Path(out).write_text(json.dumps({"rtt": rtts, "bytes": wire[0], "evals": wire[1]}))
    sub.undeclare()
    token.undeclare()
    session.close()


def real_worker(endpoint: str, router: bool, wid: str, batch: int, out: str,
                simulate: bool = False) -> None:
    """The sim worker's own loop (its guard validates every job) with a no-op evaluator, or
    (``simulate``) with its real one: every episode run in the simulator."""
    from ens3.worker.sim_worker import (
        Worker,
        WorkerSettings,
        evaluate_in_sim,
        install_stop_handlers,
    )

    if simulate:  # compile the simulator's kernels before the token shows: the clock starts
        from ens3.common.messages import JobSpec  # when every worker is there, warm
        from ens3.worker.job import run_jobs

        run_jobs([(0, JobSpec.model_validate(payload(5)))])
    stop = threading.Event()
    install_stop_handlers(stop)
    session = _open_client(endpoint, router)
    worker = Worker(session, WorkerSettings(batch=batch, worker_id=wid),
                    evaluate_in_sim if simulate else noop, stop)
    worker.run()
    worker.close()
    Path(out).write_text(json.dumps({"rtt": [], "bytes": 0, "evals": 0}))
    session.close()


def _setns(path: str) -> None:
    """Move this thread into the network namespace at ``path`` (before it opens a session:
    zenoh's threads are made by the thread that opens the first one, and inherit it)."""
    import ctypes

    fd = os.open(path, os.O_RDONLY)
    try:
        if ctypes.CDLL(None, use_errno=True).setns(fd, 0x40000000) != 0:  # CLONE_NEWNET
            raise OSError(ctypes.get_errno(), f"setns {path}")
    finally:
        os.close(fd)


def in_netns(ns: str | None, target: Any, *args: Any) -> None:
    """``target(*args)`` in the network namespace ``ns`` (None: where the parent is)."""
    if ns is not None:
        _setns(f"/run/netns/{ns}")
    target(*args)


class Mesh:
    """Two zenoh routers in network namespaces (tests/deploy/netns.py's Lab): router A beside
    the coordinator, router B on another subnet behind a routing namespace, dialing A; the
    no-op workers alternate between a namespace beside A and one beside B. Plain TCP."""

    def __init__(self) -> None:
        sys.path.insert(0, str(ROOT))
        from tests.deploy.netns import Lab, why_not

        if reason := why_not():
            print(f"dispatch.py: error: --mesh needs network namespaces: {reason}",
                  file=sys.stderr)
            sys.exit(2)
        self.lab = Lab({"coord": 1, "ra": 2, "wa": 3}, far={"rb": 2, "wb": 3})
        self.a, self.b = (f"tcp/{self.lab.addr[r]}:7447" for r in ("ra", "rb"))
        self.entry = self.a  # the coordinator's session dials router A
        self.routers = [(self.lab.ns["ra"], self.a, []), (self.lab.ns["rb"], self.b, [self.a])]
        self._home = os.open("/proc/self/ns/net", os.O_RDONLY)
        _setns(f"/run/netns/{self.lab.ns['coord']}")  # this process is the coordinator's host

    def spot(self, k: int) -> tuple[str, str]:
        """Worker k's namespace and the router it dials: A for even k, B for odd."""
        return (self.lab.ns["wa"], self.a) if k % 2 == 0 else (self.lab.ns["wb"], self.b)

    def close(self) -> None:
        _setns(f"/proc/self/fd/{self._home}")  # back home first: Lab.close kills whatever
        os.close(self._home)                    # is still inside its namespaces
        self.lab.close()


# ---- the transport ceiling: a coordinator that does nothing ---------------------------------


class NullCoordinator:
    """The ceiling's baseline: answers every lease with as many made-up jobs as a worker of the
    bench asks (``--batch``), in the real reply's bytes (``lease_reply``, the bench's job spec,
    a fresh token each), and every submit with an ack of its header's jobs; stores, checks and
    decodes nothing. What the workers and zenoh leave for any coordinator on these cores."""

    def __init__(self, session: Any, n_jobs: int, batch: int) -> None:
        self.n_jobs, self.batch, self.issued, self.acked = n_jobs, batch, 0, 0
        self.spec = json.dumps(payload())
        self.workers: set[str] = set()
        self._inbox: queue.SimpleQueue[tuple[str, Any]] = queue.SimpleQueue()
        self._entities = [
            session.declare_queryable(keys.leases(RUN_KEY), lambda q: self._inbox.put(("l", q))),
            session.declare_queryable(keys.submits(RUN_KEY), lambda q: self._inbox.put(("s", q))),
            session.liveliness().declare_subscriber(
                keys.WORKERS, lambda t: self.workers.add(str(t.key_expr)), history=True)]

    def wait_for(self, workers: int) -> None:
        while len(self.workers) < workers:
            time.sleep(0.1)

    def serve(self) -> None:
        """Until every one of the ``n_jobs`` made-up jobs is acked."""
        while self.acked < self.n_jobs:
            kind, q = self._inbox.get()
            if kind == "l":
                n = min(self.batch, self.n_jobs - self.issued)
                jobs = [LeasedJobInfo(self.issued + i + 1, 1, self.spec, 1.0) for i in range(n)]
                self.issued += n
                q.reply(str(q.key_expr), lease_reply(RUN_KEY, jobs, [os.urandom(16).hex()
                                                                     for _ in jobs]))
            else:
                header = q.attachment.to_bytes() if q.attachment is not None else b""
                done = header.count(b",") + 1 if header else 0
                self.acked += done
                q.reply(str(q.key_expr), encode(SubmitReply(outcomes=["accepted"] * done)))
            q.drop()

    def close(self) -> None:
        """Undeclare, and drop what is still queued: each asker hears at once that no reply
        comes, rather than waiting out its query's timeout."""
        for e in self._entities:
            e.undeclare()
        while True:
            try:
                self._inbox.get_nowait()[1].drop()
            except queue.Empty:
                return


# ---- one end-to-end measurement ------------------------------------------------------------


@dataclass
class Measured:
    workers: int
    evals_per_s: float
    jain: float
    rtt_ms: tuple[float, float]  # p50, p99
    cpu_us_per_eval: float
    rss_mb: float
    wire_bytes_per_eval: float
    sqlite_bytes_per_eval: float
    table: list[Any] = field(default_factory=list)
    by_kind: dict[str, tuple[int, float]] = field(default_factory=dict)  # jobs, Jain per kind


def jain(xs: list[float]) -> float:
    """Jain's fairness index: 1 when every identity got the same share, 1/n when one got all."""
    return sum(xs) ** 2 / (len(xs) * sum(x * x for x in xs)) if xs and any(xs) else 0.0


def _rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return 0.0


def simulating(kind: str, k: int) -> bool:
    """Whether worker k runs real episodes: half of a ``mix`` (k = 1, 2, 5, 6, …: with
    ``--mesh``, which puts even k behind router A and odd k behind B, both kinds are behind
    both routers; with 2 workers, one of each)."""
    return kind == "mix" and k % 4 in (1, 2)


def end_to_end(n_jobs: int, workers: int, batch: int, router: bool, kind: str,
               mesh: Mesh | None = None, steps: int = 1, null: bool = False) -> Measured:
    """One run of ``n_jobs`` through ``workers`` worker processes, against the real
    dispatcher and store, or (``null``) against ``NullCoordinator``."""
    from ens3.deployment.zenoh_config import make_config, open_session
    from ens3.worker.pool import loopback_endpoint, stop_workers

    ctx = multiprocessing.get_context("spawn")
    endpoint = loopback_endpoint()
    with tempfile.TemporaryDirectory() as d:
        db = Path(d) / "b.sqlite"
        hub = ctx.Process(target=router_main, args=(endpoint,), daemon=True) if router else None
        hubs = [ctx.Process(target=in_netns, args=(ns, router_main, listen, up), daemon=True)
                for ns, listen, up in (mesh.routers if mesh else [])]
        if mesh is not None:
            for h in hubs:
                h.start()
            session = _open_client(mesh.entry, True)
        elif hub is not None:
            hub.start()
            session = _open_client(endpoint, True)
        else:
            session = open_session(make_config(listen=[endpoint]))
        spots = [mesh.spot(k) if mesh else (None, endpoint) for k in range(workers)]
        procs: list[Any] = [
            ctx.Process(target=in_netns, args=(
                ns, real_worker if kind == "real" or simulating(kind, k) else lean_worker, at, router or mesh is not None, f"worker.bench-{k:02d}", batch,
                f"{d}/w{k}.json", *([True] if simulating(kind, k) else [])), daemon=True)
            for k, (ns, at) in enumerate(spots)]
        if null:
            coordinator = NullCoordinator(session, n_jobs, batch)
            for p in procs:
                p.start()
            coordinator.wait_for(workers)
            cpu0, t = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
            coordinator.serve()
            took, cpu1 = time.perf_counter() - t, resource.getrusage(resource.RUSAGE_SELF)
            rss, n, table = _rss_mb(), n_jobs, []
            coordinator.close()
        else:
            with Store.open(db) as store:
                run_id = store.create_run("bench", {}, 1, "bench", {})
                # Verification off: the no-op results are made up, and re-computing them is not
                # what is measured here (docs/scale.md gives its cost apart).
                with ZenohDispatcher(session, store, run_id, RUN_KEY,
                                     DispatchSettings(verify=False)) as dispatcher:
                    for p in procs:
                        p.start()
                    while len(dispatcher.workers) < workers:  # all there before the clock starts
                        dispatcher.serve(0.1)
                    n = fill(store, run_id, n_jobs, steps=steps)
                    cpu0, t = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
                    dispatcher.wait(run_id, 0)
                    took, cpu1 = time.perf_counter() - t, resource.getrusage(resource.RUSAGE_SELF)
                    rss = _rss_mb()
                table = [w for w in store.workers() if w.jobs_done]
        stop_workers(procs)
        session.close()
        if hub is not None:
            stop_workers([hub])
        stop_workers(hubs)
        stats_by_k = {k: json.loads(Path(f"{d}/w{k}.json").read_text()) for k in range(workers)
                      if Path(f"{d}/w{k}.json").exists()}
        stats = list(stats_by_k.values())
        sqlite_bytes = db.stat().st_size if db.exists() else 0
    cpu = (cpu1.ru_utime + cpu1.ru_stime) - (cpu0.ru_utime + cpu0.ru_stime)
    rtts = sorted(r for s in stats for r in s["rtt"])
    pct = (lambda q: 1e3 * rtts[min(len(rtts) - 1, int(q * len(rtts)))]) if rtts else (lambda q: 0.0)
    evals = sum(s["evals"] for s in stats)
    done = ({w.id: float(w.jobs_done) for w in table} if not null else
            {f"worker.bench-{k:02d}": float(s["evals"]) for k, s in stats_by_k.items()})
    share = {name: [done.get(f"worker.bench-{k:02d}", 0.0) for k in range(workers)
                    if simulating(kind, k) == (name == "sim")] for name in ("lean", "sim")}
    return Measured(
        workers, n / took, jain([done.get(f"worker.bench-{k:02d}", 0.0) for k in range(workers)]),
        (pct(0.5), pct(0.99)), 1e6 * cpu / n, rss,
        sum(s["bytes"] for s in stats) / evals if evals else 0.0, sqlite_bytes / n, table,
        {name: (int(sum(xs)), jain(xs)) for name, xs in share.items() if xs} if kind == "mix"
        else {})


# ---- the real run's scaling (unchanged from the first version of this bench) ---------------


def scaling() -> tuple[float, float]:
    exp = ROOT / "experiments" / "obstacle_avoidance.toml"  # the default run, first 6 generations
    times = []
    for n in (1, 2):
        with tempfile.TemporaryDirectory() as d:
            db = Path(d) / "s.sqlite"
            subprocess.run([sys.executable, "-m", "ens3", "run", str(exp), "--workers", str(n),
                            "--db", str(db), "--generations", "6"], check=True, capture_output=True, cwd=ROOT)
            with closing(sqlite3.connect(db)) as con:
                rows = con.execute("SELECT timings FROM generations WHERE generation BETWEEN 1 "
                                   "AND 5").fetchall()
            times.append(sum(json.loads(t)["evaluate_s"] for (t,) in rows))
    return times[0], times[1]


def _episodes(k: int) -> float:
    """Steps/s of 8 simulator episodes in this process: the bare work of a worker."""
    from ens3.common.robot import RobotConfig
    from ens3.common.task import TaskConfig
    from ens3.common.world import load_world
    from ens3.worker.evaluate import evaluate_episode

    genome = Genome.model_validate_json((ROOT / "experiments" / "braitenberg.json").read_text())
    world, robot, task = load_world("challenging"), RobotConfig(), TaskConfig()
    t, steps = time.perf_counter(), 0
    for s in range(8):
        steps += evaluate_episode(genome, world, robot, task, 100 * k + s).steps
    return steps / (time.perf_counter() - t)


def hardware_scaling() -> float:
    """The same simulator work in 1 and in 2 bare processes, no coordinator: what 2 cores give."""
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(2, mp_context=ctx) as pool:
        list(pool.map(_episodes, [0, 1]))  # warm up both processes
        one = next(iter(pool.map(_episodes, [0])))
        two = sum(pool.map(_episodes, [0, 1]))
    return two / (2 * one)


# ---- the report ----------------------------------------------------------------------------


def _show(m: Measured, base: float, table: bool) -> None:
    print(f"no-op evaluations/s, zenoh + {m.workers:2d} workers: {m.evals_per_s:10.0f}"
          f"   {m.evals_per_s / base:.2f} of the store alone")
    print(f"   fairness (Jain, {m.workers} identities) {m.jain:.3f}; lease round trip p50 "
          f"{m.rtt_ms[0]:.1f} ms, p99 {m.rtt_ms[1]:.1f} ms; coordinator {m.cpu_us_per_eval:.1f} "
          f"us CPU/evaluation, RSS {m.rss_mb:.0f} MB; {m.wire_bytes_per_eval:.0f} B/evaluation "
          f"on the wire, {m.sqlite_bytes_per_eval:.0f} B in SQLite")
    for name, (jobs, fair) in m.by_kind.items():
        print(f"   {name} workers: {jobs} jobs, Jain {fair:.3f} among them")
    if table:
        print("   workers table (id: jobs done):", ", ".join(f"{w.id}: {w.jobs_done}"
                                                          for w in m.table))


def _via(m: Measured, side: int) -> int:
    """Jobs done by the workers a Mesh put behind router A (side 0: even k) or B (side 1)."""
    return sum(w.jobs_done for w in m.table if int(w.id.rsplit("-", 1)[1]) % 2 == side)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=20_000)
    ap.add_argument("--workers", type=int, default=2, help="no-op worker processes (2 to 64)")
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--router", action="store_true", help="through a zenoh router process")
    ap.add_argument("--mesh", action="store_true", help="through two routers in network "
                    "namespaces, workers behind each (root and ip netns)")
    ap.add_argument("--worker", choices=("lean", "real", "mix"), default="lean",
                    help="mix: half the workers simulate their jobs' episodes (--steps)")
    ap.add_argument("--steps", type=int, default=1, help="steps of each job's episode")
    ap.add_argument("--no-scaling", action="store_true", help="skip the real run's scaling")
    ap.add_argument("--json", action="store_true", help="last line: the figures as one object")
    ap.add_argument("--smoke", action="store_true", help="tiny: 2 workers, 600 jobs, seconds")
    a = ap.parse_args()
    if a.smoke:
        a.jobs, a.workers, a.no_scaling = 600, 2, True
    if (not 1 <= a.workers <= 64 or a.jobs < 1 or not 1 <= a.batch <= 1024
            or not 1 <= a.steps <= 10_000):
        ap.error("--workers must be 1 to 64, --jobs at least 1, --batch 1 to 1024, --steps 1 "
                 "to 10000")
    if a.mesh and a.router:
        ap.error("--router and --mesh are two paths: give one")
    mesh = Mesh() if a.mesh else None  # first: without namespaces, fail before measuring
    load = os.getloadavg()
    try:
        base = store_only(a.jobs, a.batch)
        main_run = end_to_end(a.jobs, a.workers, a.batch, a.router, a.worker, mesh, a.steps)
        two = main_run if a.workers == 2 else end_to_end(a.jobs, 2, a.batch, a.router, a.worker,
                                                         mesh, a.steps)
        ceiling = end_to_end(a.jobs, a.workers, a.batch, a.router, a.worker, mesh, a.steps,
                             null=True)
    finally:
        if mesh is not None:
            mesh.close()
    path = ("through router B -> router A in network namespaces, workers behind each"
            if a.mesh else "through a zenoh router" if a.router else "direct")
    print(f"load average {load[0]:.1f} before, {os.getloadavg()[0]:.1f} after; {a.jobs} jobs, "
          f"{a.steps}-step episodes, batches of {a.batch}, "
          f"{'lean and simulating' if a.worker == 'mix' else a.worker + ' no-op'} workers, {path}")
    print(f"no-op evaluations/s, store alone (baseline): {base:10.0f}")
    _show(main_run, base, True)
    if mesh is not None:
        print(f"   jobs done by the workers behind router A: {_via(main_run, 0)}, behind "
              f"router B: {_via(main_run, 1)}")
    if two is not main_run:
        _show(two, base, False)
        print(f"{a.workers} workers give {main_run.evals_per_s / two.evals_per_s:.2f}x the rate "
              "of 2 workers")
    print(f"no-op evaluations/s, null coordinator, {a.workers} workers (the transport's "
          f"ceiling): {ceiling.evals_per_s:.0f}; the real coordinator reaches "
          f"{main_run.evals_per_s / ceiling.evals_per_s:.2f} of it")
    print(f"   fairness (Jain) {ceiling.jain:.3f}; lease round trip p50 {ceiling.rtt_ms[0]:.1f} "
          f"ms, p99 {ceiling.rtt_ms[1]:.1f} ms; null coordinator {ceiling.cpu_us_per_eval:.1f} us "
          "CPU/evaluation")
    if not a.no_scaling:
        hw = hardware_scaling()
        t1, t2 = scaling()
        print(f"bare simulator in 2 processes (baseline): scaling efficiency {hw:.0%}")
        print(f"real run, evaluation time of gens 1-5: 1 worker {t1:.2f} s, 2 workers {t2:.2f} s"
              f"   scaling efficiency {t1 / (2 * t2):.0%}, {t1 / (2 * t2) / hw:.2f} of the baseline")
    if a.json:
        print(json.dumps({
            "workers": a.workers, "evals_per_s": round(main_run.evals_per_s),
            "store_alone_per_s": round(base), "evals_per_s_2_workers": round(two.evals_per_s),
            "ratio_to_2_workers": round(main_run.evals_per_s / two.evals_per_s, 3),
            "ceiling_per_s": round(ceiling.evals_per_s),
            "ratio_to_ceiling": round(main_run.evals_per_s / ceiling.evals_per_s, 3),
            "router": a.router, "mesh": a.mesh, "worker": a.worker, "steps": a.steps,
            **({"jobs_by_kind": {k: v[0] for k, v in main_run.by_kind.items()},
                "jain_by_kind": {k: round(v[1], 4) for k, v in main_run.by_kind.items()}}
               if main_run.by_kind else {}),
            **({"jobs_via_router_a": _via(main_run, 0), "jobs_via_router_b": _via(main_run, 1)}
               if a.mesh else {}), "jobs": a.jobs, "batch": a.batch,
            "jain": round(main_run.jain, 4), "lease_rtt_ms_p50": round(main_run.rtt_ms[0], 2),
            "lease_rtt_ms_p99": round(main_run.rtt_ms[1], 2),
            "coordinator_cpu_us_per_eval": round(main_run.cpu_us_per_eval, 1),
            "coordinator_rss_mb": round(main_run.rss_mb, 1),
            "wire_bytes_per_eval": round(main_run.wire_bytes_per_eval),
            "sqlite_bytes_per_eval": round(main_run.sqlite_bytes_per_eval),
            "loadavg": [round(x, 2) for x in (load[0], os.getloadavg()[0])],
        }))


if __name__ == "__main__":
    main()
