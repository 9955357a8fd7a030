"""The stateless sim worker over zenoh: lease a batch, evaluate, submit until acked, repeat.

A sim worker leases up to ``--batch`` jobs and runs them as one lockstep batch
(``ens3/worker/job.py``). It serves whichever runs announce work, survives coordinator restarts
(zenoh reconnects; a lost submit is retried), and on SIGINT/SIGTERM finishes the batch at hand,
submits what it has, and closes its session — its liveliness token goes, so the coordinator
releases the rest of its leases at once.

Before its first lease a sim worker runs two tiny episodes (``warm_kernels``): compiling or
loading the simulator's kernels inside a lease once took longer than the lease. A lease
request whose reply it stopped waiting for is named in its next request (``abandoned``), and
the coordinator gives back what that reply leased.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import queue
import re
import signal
import socket
import sys
import time
import uuid
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from threading import Event

import zenoh

from ens3.common import keys, limits
from ens3.common.errors import Ens3Error
from ens3.common.messages import (
    DEFAULT_BATCH,
    PROTOCOL,
    Announce,
    LeasedJob,
    LeaseReply,
    LeaseRequest,
    Result,
    SubmitReply,
    SubmitRequest,
    Target,
    decode,
    encode,
    submit_header,
)
from ens3.worker.guard import checked_evaluate

Evaluate = Callable[[list[LeasedJob]], list[Result]]  # a result per job, in order
FORGET_RUN_S = 600.0


@dataclass
class WorkerSettings:
    batch: int = DEFAULT_BATCH
    kind: Target = "sim"
    capabilities: list[Target] = field(default_factory=lambda: ["sim"])
    query_timeout_s: float = 5.0
    idle_poll_s: float = 1.0  # pub/sub has no backlog: poll known runs this often when idle
    # The identity (``ens3.common.keys``). Empty: its certificate's common name when the zenoh
    # config has one (the only identity the coordinator's access control lets it use), else
    # ROLE.host-pid-random, one identity per process (a local run without certificates).
    worker_id: str = ""

    def named(self, certified: str | None = None) -> WorkerSettings:
        if certified:
            return dataclasses.replace(self, worker_id=certified)
        if self.worker_id:
            return self
        role = "robot-worker" if self.kind == "robot" else "worker"
        host = re.sub(r"[^A-Za-z0-9_-]", "-", socket.gethostname())[:48] or "host"
        wid = f"{role}.{host}-{os.getpid()}-{uuid.uuid4().hex[:4]}"
        return dataclasses.replace(self, worker_id=wid)


def evaluate_in_sim(jobs: list[LeasedJob]) -> list[Result]:
    """The leased jobs as lockstep batches; an unexpected failure is each job's error."""
    from ens3.worker.job import run_jobs  # the simulator loads only where it is used

    try:
        return run_jobs([(job.job_id, job.spec) for job in jobs])
    except Exception as exc:  # a worker outlives any batch: the error goes to the jobs' rows
        if len(jobs) > 1:  # one by one, so the failure lands on the job that caused it
            return [r for job in jobs for r in evaluate_in_sim([job])]
        return [Result(job_id=jobs[0].job_id, error=f"worker failed: {type(exc).__name__}: {exc}")]


def warm_kernels() -> None:
    """Compile (or load from numba's cache) the simulator's kernels with two 2-step episodes,
    an obstacle and a phototaxis one, so no lease pays for it."""
    from ens3.common.messages import JobSpec
    from ens3.common.network import Genome
    from ens3.common.robot import RobotConfig
    from ens3.common.task import TaskConfig
    from ens3.common.world import load_world
    from ens3.worker.job import run_jobs

    for kind, inputs, world in (("obstacle", 8, "open_arena"), ("phototaxis", 16, "light_open")):
        spec = JobSpec.model_validate({
            "genome": Genome.empty(inputs, 2).model_dump(), "world": load_world(world).model_dump(),
            "robot": RobotConfig().model_dump(mode="json"),
            "task": TaskConfig(kind=kind).model_dump(), "seed": 1, "steps": 2})
        with contextlib.suppress(Exception):  # a warm-up failing costs only its time
            run_jobs([(0, spec)])


def one_at_a_time(evaluate: Callable[[LeasedJob], Result], stop: Event) -> Evaluate:
    """A one-job evaluator (a real robot) as an :data:`Evaluate`; stops between jobs."""
    def run(jobs: list[LeasedJob]) -> list[Result]:
        results = []
        for job in jobs:
            if stop.is_set():
                break  # unstarted jobs: released when our token goes
            results.append(evaluate(job))
        return results
    return run


class Worker:
    """One worker process's loop. ``stop`` (an Event) ends it between episodes."""

    def __init__(self, session: zenoh.Session, settings: WorkerSettings,
                 evaluate: Evaluate = evaluate_in_sim, stop: Event | None = None):
        self.session, self.settings, self.evaluate = session, settings, evaluate
        self.stop = stop or Event()
        self.runs: dict[str, float] = {}  # run key -> last time it announced work
        self.done = 0
        self._inbox: queue.SimpleQueue[bytes] = queue.SimpleQueue()
        self._announces = session.declare_subscriber(
            keys.ALL_ANNOUNCE, lambda sample: self._inbox.put(sample.payload.to_bytes()))
        if not keys.valid_identity(settings.worker_id):
            raise Ens3Error(f"worker id {settings.worker_id!r}: letters, digits, '.', '-' "
                            "and '_' only, at most 128")
        self.sim_version = limits.sim_version() if settings.kind == "sim" else ""
        self._abandoned: deque[str] = deque(maxlen=16)  # lease requests never answered
        self._said: set[str] = set()  # refusals of lease replies already printed
        self._token = session.liveliness().declare_token(
            keys.worker_token(settings.worker_id, f"{os.getpid()}-{uuid.uuid4().hex[:6]}"))

    def close(self) -> None:
        self._token.undeclare()
        self._announces.undeclare()

    def run(self) -> None:
        while not self.stop.is_set():
            worked = False
            for run in self._known_runs():
                while not self.stop.is_set() and self._work_once(run):
                    worked = True
            if not worked:
                self._wait_for_announce(self.settings.idle_poll_s)

    def _known_runs(self) -> list[str]:
        """Runs heard from lately, the most recent first (a run silent for 10 min is dropped)."""
        self._drain()
        now = time.monotonic()
        self.runs = {r: t for r, t in self.runs.items() if now - t < FORGET_RUN_S}
        return sorted(self.runs, key=self.runs.__getitem__, reverse=True)

    def _wait_for_announce(self, wait_s: float) -> None:
        deadline = time.monotonic() + wait_s
        while not self.stop.is_set() and (left := deadline - time.monotonic()) > 0:
            try:
                self._note(self._inbox.get(timeout=min(left, 0.1)))
            except queue.Empty:
                continue
            return

    def _drain(self) -> None:
        while True:
            try:
                self._note(self._inbox.get_nowait())
            except queue.Empty:
                return

    def _note(self, payload: bytes) -> None:
        with contextlib.suppress(Ens3Error):  # a stranger's announce: ignore it
            self.runs[decode(Announce, payload).run] = time.monotonic()

    def _work_once(self, run: str) -> bool:
        """Lease a batch from a run and evaluate it; False when the run had nothing for us."""
        jobs = self._lease(run)
        if not jobs:
            return False
        results = checked_evaluate(self.evaluate, jobs)
        if results:
            self._submit(run, results)
        return True

    def _lease(self, run: str) -> list[LeasedJob]:
        s = self.settings
        request = uuid.uuid4().hex[:16]
        req = LeaseRequest(worker_id=s.worker_id, host=_printable(socket.gethostname()),
                           kind=s.kind, capabilities=s.capabilities, max_jobs=s.batch,
                           sim_version=self.sim_version, request=request,
                           abandoned=list(self._abandoned), protocol=PROTOCOL)
        reply = self._query(keys.lease(run, s.worker_id), encode(req))
        if reply is None:
            # The coordinator may have leased us jobs on a reply we never got: say so next time
            self._abandoned.append(request)
            return []
        self._abandoned.clear()  # heard: the coordinator has given those back
        try:
            return decode(LeaseReply, reply).jobs
        except Ens3Error as exc:  # e.g. a coordinator of another protocol: said once, not per poll
            if str(exc) not in self._said:
                self._said.add(str(exc))
                print(f"ens3 worker: run {run}: {exc}", file=sys.stderr, flush=True)
            return []

    def _submit(self, run: str, results: list[Result]) -> None:
        """Send until acked: the coordinator answers only after its commit."""
        payload = encode(SubmitRequest(worker_id=self.settings.worker_id, results=results))
        header = submit_header(results)  # the tokens, checked before the body is parsed
        delay, tries = 0.1, 0
        while True:
            reply = self._query(keys.submit(run, self.settings.worker_id), payload, header,
                                refusal=_REFUSED)
            if reply is _REFUSED:
                # The coordinator read this submit and refused it (e.g. a restarted coordinator
                # knows none of our tokens): sending it again cannot help, and the jobs come
                # back to pending by themselves; on to the next lease.
                return
            if reply is not None:
                with contextlib.suppress(Ens3Error):
                    decode(SubmitReply, reply)
                    self.done += len(results)
                    return
            tries += 1
            if self.stop.is_set() and tries >= 2:
                return  # stopping, and the coordinator is away: our leases go back anyway
            self.stop.wait(delay)
            delay = min(delay * 2, 5.0)

    def _query(self, key: str, payload: bytes, attachment: bytes | None = None,
               refusal: bytes | None = None) -> bytes | None:
        """The first good reply's payload; ``refusal`` if the coordinator answered with an
        error instead; None if nobody answered."""
        refused = None
        try:
            replies = self.session.get(key, payload=payload, attachment=attachment,
                                       timeout=self.settings.query_timeout_s)
            for reply in replies:
                if reply.ok is not None:
                    return bytes(reply.ok.payload.to_bytes())
                refused = refusal
        except zenoh.ZError:
            return None
        return refused


_REFUSED = b"\0refused"  # a sentinel: never a reply payload (a reply is JSON)


def _printable(text: str) -> str:
    return re.sub(r"[^ -~]", "?", text)[:200]


def install_stop_handlers(stop: Event) -> None:
    """SIGINT/SIGTERM set ``stop``; the loop ends after the current episode."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())


def worker_main(endpoints: list[str], zenoh_config: str | None, settings: WorkerSettings,
                evaluate: Evaluate = evaluate_in_sim) -> None:
    """Entry point of one worker process (spawned: the zenoh session opens here, after spawn)."""
    from ens3.deployment.pki import config_identity
    from ens3.deployment.zenoh_config import make_config, open_session

    stop = Event()
    install_stop_handlers(stop)
    config = make_config(connect=endpoints, config_file=zenoh_config)
    certified = config_identity(config)
    if settings.kind == "sim" and evaluate is evaluate_in_sim:
        warm_kernels()  # before the session: no lease is held, no token counted meanwhile
    session = open_session(config)
    try:
        worker = Worker(session, settings.named(certified), evaluate, stop)
        try:
            worker.run()
        finally:
            worker.close()
    finally:
        session.close()

