"""A real dispatcher on a real zenoh session over loopback and a real SQLite store, serving one
generation of tiny real jobs, and peers that lease and submit as workers do (or as attackers
do). The dispatcher serves on a thread of its own, as the coordinator's one serving thread."""

from __future__ import annotations

import sqlite3
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh

from ens3.common import keys
from ens3.common.messages import (
    JobSpec,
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
from ens3.common.network import Genome
from ens3.common.robot import RobotConfig
from ens3.common.task import TaskConfig
from ens3.common.world import load_world
from ens3.coordinator.dispatch.dispatcher import DispatchSettings, ZenohDispatcher
from ens3.coordinator.dispatch.verify import Evaluator
from ens3.coordinator.store.records import NewIndividual, NewJob, NewMember
from ens3.coordinator.store.sqlite import Store
from ens3.deployment.zenoh_config import make_config, open_session
from ens3.worker.pool import free_loopback_port

RUN_KEY = "tailtest"
STEPS = 20


def spec(seed: int) -> dict[str, Any]:
    return JobSpec.model_validate({
        "genome": Genome.empty(8, 2).model_dump(), "world": load_world("open_arena").model_dump(),
        "robot": RobotConfig().model_dump(mode="json"), "task": TaskConfig().model_dump(),
        "seed": seed, "steps": STEPS}).model_dump(mode="json")


def start_run(store: Store, size: int) -> int:
    run = store.create_run("tail", {}, 1, "v0", {})
    inds = [NewIndividual(n, {"n": n}, None, 0, [], n, 2 * n) for n in range(size)]
    jobs = [NewJob(run, 0, n, 0, n + 1, "sim", "selection", spec(n + 1)) for n in range(size)]
    assert store.start_generation(run, 0, 0, "open_arena", inds,
                                  [NewMember(n, "initial") for n in range(size)], jobs)
    return run


@dataclass
class Peer:
    """A worker's side of the protocol, by hand."""

    session: zenoh.Session
    identity: str
    tokens: list[Any] = field(default_factory=list)

    def appear(self) -> None:
        self.tokens.append(self.session.liveliness().declare_token(
            keys.worker_token(self.identity, f"t{len(self.tokens)}")))

    def vanish(self) -> None:
        for token in self.tokens:
            token.undeclare()
        self.tokens.clear()

    def lease(self, max_jobs: int = 64, request: str = "",
              abandoned: Sequence[str] = ()) -> list[LeasedJob]:
        req = LeaseRequest(worker_id=self.identity, max_jobs=max_jobs, request=request,
                           abandoned=list(abandoned), sim_version=_sim_version())
        ok, body = ask(self.session, keys.lease(RUN_KEY, self.identity), encode(req))
        assert ok, body
        return decode(LeaseReply, body).jobs

    def lease_refusal(self) -> str:
        """The coordinator's error reply to a lease request (the test expects a refusal)."""
        req = LeaseRequest(worker_id=self.identity, sim_version=_sim_version())
        ok, body = ask(self.session, keys.lease(RUN_KEY, self.identity), encode(req))
        assert not ok, body
        return body.decode()

    def submit(self, results: list[Result], header: bytes | None = None,
               body: bytes | None = None) -> str | list[str]:
        """The outcomes, or 'refused: …' when the whole submit is refused."""
        payload = body if body is not None else encode(
            SubmitRequest(worker_id=self.identity, results=results))
        ok, reply = ask(self.session, keys.submit(RUN_KEY, self.identity), payload,
                        header if header is not None else submit_header(results))
        return decode(SubmitReply, reply).outcomes if ok else f"refused: {reply.decode()}"


def _sim_version() -> str:
    from ens3.common import limits

    return limits.sim_version()


def ask(session: zenoh.Session, key: str, payload: bytes,
        attachment: bytes | None = None) -> tuple[bool, bytes]:
    for reply in session.get(key, payload=payload, attachment=attachment, timeout=10.0):
        if reply.ok is not None:
            return True, bytes(reply.ok.payload.to_bytes())
        return False, bytes(reply.err.payload.to_bytes())
    raise AssertionError(f"no reply on {key}")


def result(job: LeasedJob, fitness: float = 1.0, bumped: bool = False) -> Result:
    return Result(job_id=job.job_id, fitness=fitness, steps=STEPS, bumped=bumped, token=job.token)


@dataclass
class Served:
    store: Store
    run: int
    dispatcher: ZenohDispatcher
    client: zenoh.Session
    closed: threading.Event  # set once wait() returned: the generation is done (and verified)

    def peer(self, identity: str) -> Peer:
        p = Peer(self.client, identity)
        p.appear()
        wait_for(lambda: identity in self.dispatcher.workers)
        return p


def wait_for(predicate: Any, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, f"timed out waiting for {predicate}"
        time.sleep(0.02)


def _end_generation(db: Path) -> None:
    con = sqlite3.connect(db, timeout=30)
    try:
        with con:
            con.execute("UPDATE jobs SET state = 'quarantined' WHERE state IN ('pending', 'leased')")
    finally:
        con.close()


@contextmanager
def served(db: Path, size: int = 4, settings: DispatchSettings | None = None,
           evaluate: Evaluator | None = None) -> Iterator[Served]:
    """A generation of ``size`` jobs served until the block ends."""
    settings = settings or DispatchSettings(verify=evaluate is not None)
    store = Store.open(db)
    run = start_run(store, size)
    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    server = open_session(make_config(listen=[endpoint]))
    client = open_session(make_config(listen=[f"tcp/127.0.0.1:{free_loopback_port()}"],
                                      connect=[endpoint]))
    stop, closed = threading.Event(), threading.Event()
    dispatcher = ZenohDispatcher(server, store, run, RUN_KEY, settings, evaluate=evaluate)
    failure: list[BaseException] = []

    def serve() -> None:
        try:
            dispatcher.wait(run, 0)
            closed.set()
            while not stop.is_set():
                dispatcher.serve(0.05)
        except BaseException as exc:  # shown by the test, not lost in the thread
            failure.append(exc)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield Served(store, run, dispatcher, client, closed)
        assert not failure, failure
    finally:
        if not closed.is_set():  # a test that left the generation open: end it by hand
            _end_generation(db)
        stop.set()
        thread.join(30)
        dispatcher.close()
        client.close()
        server.close()
        store.close()
