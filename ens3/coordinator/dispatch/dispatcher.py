"""The zenoh adapter of the coordinator: leases, submissions, status, control, presence.

zenoh callbacks decode what arrived (the message models: CPU only, off the store thread) and put
it on a queue; one thread (the caller of ``wait``) takes items off it and talks to the store, so
the store has a single writer and no callback ever blocks or calls zenoh (docs/design.md §5
pitfalls). That thread takes every request waiting (up to ``BURST``) at once and answers the
burst in one store transaction (``Store.batch``: one commit, one fsync), replying only after the
commit — a result acknowledged is a result on disk. At-least-once delivery: a lease has a
deadline, expired leases go back to pending, and the first valid result for a job wins.

Trust (``ens3.coordinator.dispatch.leases``): a result is taken only with its lease's token and only if the
task could have produced it; an error result counts against the worker that sent it. No message
can stop the coordinator: each is handled inside a catch-all that answers with an error and
counts it — except a storage fault (full disk, read-only file), which stops the run with one
line and leaves it resumable.
"""

from __future__ import annotations

import json
import queue
import sys
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Any

import zenoh

from ens3.common import keys, limits
from ens3.common.errors import Ens3Error
from ens3.common.messages import (
    SCHEMA,
    Announce,
    ControlReply,
    ControlRequest,
    LeaseRequest,
    Result,
    SubmitReply,
    SubmitRequest,
    decode,
    encode,
)
from ens3.coordinator.dispatch.leases import LeaseBook
from ens3.coordinator.store.database import StorageFault
from ens3.coordinator.store.records import (
    EvaluationResult,
    LeasedJobInfo,
    RunStore,
    SubmitOutcome,
)

BURST = 256  # requests answered in one store transaction at most
_MODELS: dict[str, type[Any]] = {"lease": LeaseRequest, "submit": SubmitRequest,
                                 "control": ControlRequest}


@dataclass(frozen=True)
class DispatchSettings:
    lease_s: float = 30.0  # a leased job not submitted by then goes back to pending
    # A robot episode runs in real time (2000 steps = 200 s) after an operator's prompt; a
    # robot-worker that dies is noticed at once by its liveliness token, not by this deadline.
    robot_lease_s: float = 1800.0
    max_attempts: int = 3  # then the job is quarantined with its last error
    max_strikes: int = 3  # errors on jobs others then did fine: the worker is quarantined
    announce_every_s: float = 0.5
    reap_every_s: float = 1.0


class ZenohDispatcher:
    """Serves one run's jobs from the store over zenoh. Use as a context manager."""

    def __init__(
        self,
        session: zenoh.Session,
        store: RunStore,
        run_id: int,
        run_key: str,
        settings: DispatchSettings = DispatchSettings(),
        status: Callable[[], dict[str, Any]] = dict,
        control: Callable[[ControlRequest], ControlReply] | None = None,
        on_tick: Callable[[], None] | None = None,
    ):
        self.session, self.store, self.run_id, self.key = session, store, run_id, run_key
        self.settings, self.status, self.control, self.on_tick = settings, status, control, on_tick
        self.counters: Counter[str] = Counter()
        self._wave = 0  # most jobs pending at once since the queue was last empty (_share)
        self._wave_leased: set[str] = set()  # workers that had their first lease of the wave
        self.workers: dict[str, str] = {}  # alive worker id -> kind
        self.book = LeaseBook(settings.max_attempts, settings.max_strikes)
        self._inbox: queue.SimpleQueue[tuple[str, Any, Any]] = queue.SimpleQueue()
        self._next_reap = self._next_announce = 0.0
        self._reply_key = {"lease": keys.lease(run_key), "submit": keys.submit(run_key),
                           "status": keys.status(run_key), "control": keys.control(run_key)}
        put = self._inbox.put
        self._entities: list[Any] = [
            *(session.declare_queryable(self._reply_key[kind], partial(self._arrived, kind))
              for kind in ("lease", "submit", "status", "control")),
            session.liveliness().declare_subscriber(
                keys.WORKERS, lambda s: put(("presence", (str(s.key_expr), s.kind), None)),
                history=True),
        ]

    def __enter__(self) -> ZenohDispatcher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        for entity in self._entities:
            entity.undeclare()
        self._entities.clear()

    # -- the Dispatcher seam ------------------------------------------------------------------

    def wait(self, run_id: int, generation: int) -> None:
        """Serve requests until every selection job of the generation is in."""
        self._next_announce = 0.0
        while not self.store.generation_done(run_id, generation):
            self.serve(0.1)

    def serve(self, seconds: float) -> None:
        """Handle what arrives for up to ``seconds`` or until a submission (which may end the
        generation); reap and announce on schedule."""
        deadline = time.monotonic() + seconds
        while (left := deadline - time.monotonic()) > 0:
            try:
                burst = [self._inbox.get(timeout=left)]
            except queue.Empty:
                break
            while len(burst) < BURST:
                try:
                    burst.append(self._inbox.get_nowait())
                except queue.Empty:
                    break
            self._handle(burst)
            if any(kind == "submit" for kind, *_ in burst):
                break
        self._housekeeping()

    # -- handlers -----------------------------------------------------------------------------

    def _arrived(self, kind: str, query: Any) -> None:
        """A zenoh callback: decode here, on zenoh's thread, and queue the message (or why it
        could not be decoded) for the store thread."""
        payload = query.payload.to_bytes() if query.payload is not None else b""
        message: Any = payload
        if kind in _MODELS:
            try:
                message = decode(_MODELS[kind], payload)
            except Ens3Error as exc:
                message = exc
        self._inbox.put((kind, query, message))

    def _handle(self, burst: list[tuple[str, Any, Any]]) -> None:
        """Answer a burst of requests in one store transaction; reply once it is committed."""
        answers = []
        try:
            with self.store.batch():
                for kind, item, message in burst:
                    if kind == "presence":
                        self._presence(*item)
                    else:
                        answers.append((kind, item, self._answer(kind, message)))
        except BaseException:
            for _, item, _ in answers:
                item.drop()  # nothing of the burst is stored: no one is told it is
            raise
        for kind, item, (ok, reply) in answers:
            self._reply(kind, item, ok, reply)

    def _answer(self, kind: str, message: Any) -> tuple[bool, bytes]:
        """(ok, reply) for one request; a failed one changes nothing in the store."""
        handler: dict[str, Callable[[Any], bytes]] = {
            "lease": self._lease, "submit": self._submit, "status": self._status,
            "control": self._control}
        try:
            if isinstance(message, Ens3Error):
                raise message
            return True, handler[kind](message)
        except StorageFault:
            raise  # the run stops with one line; nothing half-written, resumable
        except Ens3Error as exc:
            self.counters["malformed"] += 1
            return False, str(exc).encode()
        except Exception as exc:  # a message must never kill the coordinator
            self.counters["internal_error"] += 1
            print(f"ens3: coordinator: {kind} request failed: {type(exc).__name__}: "
                  f"{str(exc)[:200]}", file=sys.stderr, flush=True)
            return False, f"internal error: {type(exc).__name__}".encode()

    def _reply(self, kind: str, item: Any, ok: bool, reply: bytes) -> None:
        try:
            if ok:
                # the concrete key, not the query's: a client asking ens3/*/status learns the run
                item.reply(self._reply_key[kind], reply)
            else:
                item.reply_err(reply)
        except zenoh.ZError:
            self.counters["reply_failed"] += 1  # the asker is gone: nothing to tell
        finally:
            item.drop()

    def _lease(self, req: LeaseRequest) -> bytes:
        if req.worker_id in self.book.quarantined:
            self.counters["lease_refused"] += 1
            raise Ens3Error(f"worker {req.worker_id} is quarantined: it reported errors for "
                            f"{self.settings.max_strikes} jobs that other workers evaluated")
        now = time.time()
        self.store.touch_worker(req.worker_id, req.kind, req.host, now)
        lease_s = self.settings.robot_lease_s if req.kind == "robot" else self.settings.lease_s
        jobs = self.store.lease(req.worker_id, set(req.capabilities), self._share(req.max_jobs, req.worker_id),
                                lease_s, now, self.run_id)
        self.counters["leased"] += len(jobs)
        tokens = [self.book.issue(j.id, req.worker_id, j.payload, j.target) for j in jobs]
        return lease_reply(self.key, jobs, tokens)

    def _share(self, asked: int, worker_id: str) -> int:
        """At most a fair share, so no worker sits on the generation's tail while the others
        idle. A worker's first lease of a wave of jobs (since the queue was last empty) gets its
        share of the whole wave — 30 jobs, 2 workers: 15 each, one lockstep batch each —;
        later leases a share of what is still pending (15, 8, 4, …: small batches are slow,
        but a worker that is away does not hold up the wave)."""
        alive = max(1, len(self.workers))
        pending = self.store.pending(self.run_id)
        if not pending:
            self._wave, self._wave_leased = 0, set()
            return 1
        self._wave = max(self._wave, pending)
        if worker_id in self._wave_leased:
            return max(1, min(asked, -(-pending // alive)))
        self._wave_leased.add(worker_id)
        return max(1, min(asked, -(-self._wave // alive)))

    def _submit(self, req: SubmitRequest) -> bytes:
        now = time.time()
        outcomes = ["rejected"] * len(req.results)
        good: list[tuple[int, Result]] = []
        for i, r in enumerate(req.results):
            why = self.book.refuse(r.job_id, r.token, r.fitness, r.steps, r.error)
            if why is not None:
                self.counters["rejected"] += 1
                self.counters["rejected_token" if "token" in why else "rejected_result"] += 1
            elif r.error is not None:
                outcomes[i] = self._fail(r, req.worker_id, now)
            else:
                good.append((i, r))
        items = [(r.job_id, req.worker_id, _evaluation(r)) for _, r in good]
        for (i, r), outcome in zip(good, self.store.submit_many(items, now), strict=True):
            outcomes[i] = outcome.value
            self.counters[outcome.value] += 1
            if outcome is SubmitOutcome.ACCEPTED:
                for w in self.book.accepted(r.job_id, req.worker_id):
                    self.counters["workers_quarantined"] += 1
                    self.store.release_worker(w)
                    print(f"coordinator: worker {w} quarantined: it reported errors for "
                          f"{self.settings.max_strikes} jobs other workers then evaluated",
                          file=sys.stderr, flush=True)
        return encode(SubmitReply(outcomes=outcomes))

    def _fail(self, r: Result, worker_id: str, now: float) -> str:
        """An error result, counted against the worker (``LeaseBook.failed``)."""
        kind = self.workers.get(worker_id, r.target)
        able = sum(1 for k in self.workers.values() if k == kind)
        quarantine = self.book.failed(r.job_id, worker_id, able, r.target)
        # The store quarantines when attempts reach the bound it is given: 1 (always) or never.
        state = self.store.fail(r.job_id, worker_id, r.error or "", now,
                                1 if quarantine else limits.MAX_ID)
        if state == "quarantined":
            self.book.forget(r.job_id)
        self.counters["failed"] += 1
        return state

    def _status(self, payload: bytes) -> bytes:
        return json.dumps(self.status()).encode()

    def _control(self, req: ControlRequest) -> bytes:
        if self.control is None:
            raise Ens3Error("this coordinator takes no parameter changes")
        reply = self.control(req)
        self.counters["control_ok" if reply.ok else "control_rejected"] += 1
        return encode(reply)

    def _presence(self, key: str, kind: zenoh.SampleKind) -> None:
        parts = key.split("/")
        if len(parts) != 4:
            return
        worker_kind, worker_id = parts[2], parts[3]
        if kind == zenoh.SampleKind.DELETE:
            self.workers.pop(worker_id, None)
            # a genome that kills every worker running it still ends in quarantine
            released = self.store.release_worker(worker_id, self.settings.max_attempts)
            self.counters["released"] += released
            if released:
                self._next_announce = 0.0  # tell the others at once
        else:
            self.workers[worker_id] = worker_kind
            self.store.touch_worker(worker_id, worker_kind, "", time.time())

    def _housekeeping(self) -> None:
        now = time.monotonic()
        if now >= self._next_reap:
            self.counters["expired"] += self.store.reap_expired(time.time(),
                                                                self.settings.max_attempts)
            self._next_reap = now + self.settings.reap_every_s
        if now >= self._next_announce:
            pending = self.store.pending(self.run_id)
            if pending:
                self.session.put(keys.announce(self.key),
                                 encode(Announce(run=self.key, pending=pending)))
            self._next_announce = now + self.settings.announce_every_s
        if self.on_tick:
            self.on_tick()


def lease_reply(run: str, jobs: list[LeasedJobInfo], tokens: list[str]) -> bytes:
    """``encode(LeaseReply(...))`` of these jobs, with each job's spec spliced in as the JSON
    text the store holds: validating and dumping every spec again cost more than the rest of
    a lease (the worker validates what it receives: ``LeaseReply``, then its guard)."""
    # A token is hex and a target a word: neither needs escaping; a deadline is a finite float,
    # whose repr is its JSON. Dumping each per job cost more than the rest of the reply.
    parts = [f'{{"job_id": {j.id}, "deadline": {float(j.deadline)!r}, "target": "{j.target}", '
             f'"spec": {j.payload_json or json.dumps(j.payload)}, "token": {_quoted(t)}}}'
             for j, t in zip(jobs, tokens, strict=True)]
    return (f'{{"schema": {SCHEMA}, "run": {json.dumps(run)}, "jobs": [{", ".join(parts)}]}}'
            .encode())


def _quoted(token: str) -> str:
    return f'"{token}"' if token.isalnum() else json.dumps(token)


def _evaluation(r: Result) -> EvaluationResult:
    return EvaluationResult(r.fitness, r.steps, r.bumped, r.duration_s, r.target, r.trace)
