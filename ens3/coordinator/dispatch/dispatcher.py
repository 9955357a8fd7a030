"""The zenoh adapter of the coordinator: leases, submissions, status, control, presence.

zenoh callbacks only admit what arrived (``admission.Door``: bounded per identity and in all)
and put it on a queue; one thread (the caller of ``wait``) takes items off it and talks to
the store, so the store has a single writer and no callback ever blocks (docs/design.md §5
pitfalls). That thread takes every request waiting (up to ``BURST``) at once and answers the
burst in one store transaction (one commit, one fsync), replying only after the commit. Bodies
are parsed on that thread, after the submit's tokens (its header) have been checked: decoding
in the callbacks would parse a flooder's bodies before anything is known of them. At-least-once delivery: a lease has a deadline, expired leases go back to pending,
and the first valid result for a job wins.

Trust (docs/deploy.md, "Trust model"): who sent a lease or a submit is the identity of the key
it came on (``keys.identity_of``; with ``ens3 deploy`` credentials the access control lets a
certificate use only its own key), and a ``worker_id`` in the payload that disagrees is
refused. The identity's role decides which jobs it gets (sim workers sim jobs, robot-workers
robot jobs, operators none) and for how long. A result is taken only with its lease's token,
checked from the submit's header before the body is parsed, and only if the task could have
produced it (``ens3.coordinator.dispatch.leases``). No message can stop the coordinator: each
is handled inside a catch-all that answers with an error and counts it — except a storage
fault (full disk, read-only file), which stops the run with one line and leaves it resumable.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import queue
import sys
import time
from collections import Counter, OrderedDict
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, TypeVar

import zenoh

from ens3.common import keys, limits
from ens3.common.errors import Ens3Error
from ens3.common.messages import (
    PROTOCOL,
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
    protocol_problem,
    read_header,
)
from ens3.coordinator.dispatch.admission import Door, Inbox, door_identity
from ens3.coordinator.dispatch.leases import LeaseBook
from ens3.coordinator.dispatch.verify import Evaluator, Lie, Verifier
from ens3.coordinator.store.database import StorageFault
from ens3.coordinator.store.records import (
    EvaluationResult,
    LeasedJobInfo,
    RunStore,
    SubmitOutcome,
)
from ens3.deployment.revocation import Revocations

BURST = 256  # requests answered in one store transaction at most
# What one result may take of a submit's body (an error string of limits.MAX_TEXT, escaped):
# a body is bounded by the leases its header holds, not by the largest submit allowed.
RESULT_BYTES = 2 * limits.MAX_TEXT + 1024
STALL_S = 10.0  # a generation waiting this long says what holds it (``_say_stalled``)
REQUESTS_KEPT = 100_000  # lease requests remembered (identity, request) → jobs, to give back
_T = TypeVar("_T")


class Refusal(Ens3Error):
    """A request refused for what it is (a replay, a repeat), not for being malformed: counted
    under its own name only."""


@dataclass(frozen=True)
class DispatchSettings:
    # A sim lease lasts what its jobs should take (``LeaseBook.period``), within these bounds;
    # an identity nobody has timed yet gets ``lease_s``. Not submitted by then: back to pending.
    lease_s: float = 30.0
    min_lease_s: float = 3.0
    # Backup leases at a generation's tail (``LeaseBook.backups``): an idle identity asking
    # when nothing is pending gets the oldest outstanding job again, once out this long.
    backups: bool = True
    backup_after_s: float = 0.5
    # A robot episode runs in real time (2000 steps = 200 s) after an operator's prompt; a
    # robot-worker that dies is noticed at once by its liveliness token, not by this deadline.
    robot_lease_s: float = 1800.0
    max_attempts: int = 3  # distinct identities failing a job, then it is quarantined
    max_strikes: int = 3  # errors on jobs others then did fine: the identity is quarantined
    announce_every_s: float = 0.5
    reap_every_s: float = 1.0
    tokens_per_identity: int = 1024  # liveliness tokens one identity may hold that we track
    verify: bool = True  # re-compute the top and a random share of results (dispatch/verify.py)
    # A lease request that waited this long for the serving thread leases nothing: the asker
    # (a worker waits 5 s for a reply) has likely given up, and jobs leased to it would sit
    # out their lease (``ZenohDispatcher._lease``).
    stale_lease_s: float = 3.0


def _payload(item: Any) -> bytes:
    return item.payload.to_bytes() if item.payload is not None else b""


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
        held: Counter[str] | None = None,
        revoked: Revocations | None = None,
        evaluate: Evaluator | None = None,
    ):
        self.session, self.store, self.run_id, self.key = session, store, run_id, run_key
        self.settings, self.status, self.control, self.on_tick = settings, status, control, on_tick
        self.counters: Counter[str] = Counter()
        self._wave = 0  # most jobs pending at once since the queue was last empty (_share)
        self._wave_leased: set[str] = set()  # identities that had their first lease of the wave
        self.workers: dict[str, str] = {}  # alive identity -> the jobs it runs ('sim', 'robot')
        self._tokens: dict[str, set[str]] = {}  # alive identity -> its liveliness token keys
        self.book = LeaseBook(settings.max_attempts, settings.max_strikes)
        self.door = Door()
        self.sim_version = limits.sim_version()
        # ``held``: confirmed results per identity, shared with the process's other dispatchers
        # (``dispatch.transport.ZenohLink``), so an identity serves its probation once, not once a run.
        # ``evaluate``: what re-computes episodes (the runner passes the workers' code in).
        if settings.verify and evaluate is None:
            raise ValueError("verification needs an evaluator (evaluate=...)")
        self.verifier = (Verifier(evaluate, held=Counter() if held is None else held)
                         if settings.verify and evaluate is not None else None)
        self._verifying: ThreadPoolExecutor | None = None  # started at the first verification
        self._quarantined: dict[str, str] = {}  # identity → why, when not for its errors
        self._requests: OrderedDict[tuple[str, str], list[int]] = OrderedDict()
        self._job_steps = 0  # steps of the last job leased (a stage's jobs share them)
        self._load_trust()
        self._refused_once: set[str] = set()  # identities told of once (_say_refused)
        # revoked identities (``ens3 deploy revoke``): refused at the door, their leases back
        self.revoked, self._given_back = revoked or Revocations(None), frozenset[str]()
        self._inbox = Inbox()  # operators' requests first (admission.Inbox)
        self._status_json: bytes | None = None
        self._next_reap = self._next_announce = 0.0
        # True while a thread serves (``wait``, ``serve``); between them the run's thread is
        # breeding its next generation or done, and a lease request is answered at once from
        # the callback: no job (``_arrive``).
        self._serving = False
        self._arrived: dict[int, float] = {}  # id of a queued lease query → when it came
        self._entities: list[Any] = [
            session.declare_queryable(keys.leases(run_key), lambda q: self._arrive("lease", q)),
            session.declare_queryable(keys.submits(run_key), lambda q: self._arrive("submit", q)),
            session.declare_queryable(keys.status(run_key), lambda q: self._arrive("status", q)),
            session.declare_queryable(keys.control(run_key),
                                      lambda q: self._arrive("control", q)),
            # each asker's own door (admission.door_identity): ``status/<identity>``
            session.declare_queryable(keys.status(run_key, "*"),
                                      lambda q: self._arrive("status", q)),
            session.declare_queryable(keys.control(run_key, "*"),
                                      lambda q: self._arrive("control", q)),
            session.liveliness().declare_subscriber(
                keys.WORKERS, lambda s: self._inbox.put(
                    ("presence", "", 0, (str(s.key_expr), s.kind))), history=True),
        ]

    def __enter__(self) -> ZenohDispatcher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _load_trust(self) -> None:
        """What earlier coordinators learnt (``Store.trust``): identities they quarantined
        stay refused, probations already served count."""
        for identity, t in self.store.trust().items():
            if self.verifier is not None:
                self.verifier.held[identity] = max(self.verifier.held[identity], t.held)
            if t.quarantined is not None:
                self.book.quarantined.add(identity)
                self._quarantined[identity] = t.quarantined + " (ens3 trust clear lifts it)"

    def close(self) -> None:
        if self._verifying is not None:
            self._verifying.shutdown(wait=False, cancel_futures=True)
            self._verifying = None
        for entity in self._entities:
            entity.undeclare()
        self._drop_waiting()
        if self._entities and self.counters["verified"]:
            c = self.counters
            share = 100 * c["verified"] / max(1, c["accepted"])
            print(f"coordinator: verification re-computed {c['verified']} of "
                  f"{c['accepted']} accepted results ({share:.1f} %), caught {c['lies']} lies",
                  file=sys.stderr, flush=True)
        if self._entities and self.counters["backup_leased"]:
            c = self.counters
            print(f"coordinator: backups leased {c['backup_leased']}, won {c['backup_won']}; "
                  f"results refused as retired {c['rejected_retired']}", file=sys.stderr,
                  flush=True)
        self._entities.clear()

    def _drop_waiting(self) -> None:
        """Answer nothing to what is still queued: each asker hears at once that no reply
        comes, instead of waiting out its query's timeout (a worker polling for work when
        the run ended)."""
        while True:
            try:
                kind, identity, size, item = self._inbox.get_nowait()
            except queue.Empty:
                return
            if kind != "presence":
                self.door.done(identity, size)
                item.drop()

    def _arrive(self, kind: str, q: Any) -> None:
        """A zenoh callback: admit the query to the inbox or drop it unanswered (a flood, a
        key naming no identity, a body too big for what its identity holds)."""
        identity = door_identity(kind, str(q.key_expr))
        size = len(q.payload) if q.payload is not None else 0
        why = None
        if identity is None:
            why = "no_identity"
        elif identity in self.revoked.names:
            why = "revoked"
        elif (kind == "submit" and size > limits.MAX_SUBMIT_BYTES
              and not self.book.traces.get(identity)):
            why = "oversized"  # only a holder of a trace job's lease may send a large body
        elif (why := self.door.admit(identity, size)) is None:
            if kind == "lease" and not self._serving:
                self._nothing_now(identity, size, q)
                return
            if kind == "lease":
                if len(self._arrived) > 4 * REQUESTS_KEPT:  # queries lost in a failed burst
                    self._arrived.clear()
                self._arrived[id(q)] = time.monotonic()
            self._inbox.put((kind, identity, size, q))
            return
        self.counters[f"dropped_{why}"] += 1
        q.drop()

    def _nothing_now(self, identity: str, size: int, q: Any) -> None:
        """A lease request while no thread serves this run (it is breeding its next generation,
        or done): no job, answered at once from the callback. Left in the inbox, it waited
        for the next ``wait``: every worker asking every run in turn lost its query's timeout
        (5 s) on each run between generations — with 40 runs, minutes a pass, while a run
        with pending jobs waited for the pass to come round — and what it was leased late
        sat out its lease with an asker long gone."""
        self.counters["lease_idle"] += 1
        try:
            q.reply(keys.lease(self.key, identity), lease_reply(self.key, [], []))
        except zenoh.ZError:
            self.counters["reply_failed"] += 1
        finally:
            self.door.done(identity, size)
            q.drop()

    # -- the Dispatcher seam ------------------------------------------------------------------

    def wait(self, run_id: int, generation: int) -> None:
        """Serve requests until every selection job of the generation is in and its results
        hold up to verification (``verify.Verifier``): a liar's results are discarded and
        run again by others."""
        self._serving = True
        try:
            self._wait(run_id, generation)
        finally:
            self._serving = False

    def _wait(self, run_id: int, generation: int) -> None:
        self._next_announce = 0.0
        began, stall_at = time.monotonic(), time.monotonic() + STALL_S
        while True:
            # Only a result can close the generation: asked after a burst that held a submit,
            # and once a second besides (40 runs of a campaign asking ten times a second each
            # kept the process's one interpreter busy).
            done, recheck = self.store.generation_done(run_id, generation), 0.0
            while not done:
                if self._serve(0.1) or time.monotonic() >= recheck:
                    done = self.store.generation_done(run_id, generation)
                    recheck = time.monotonic() + 1.0
                if not done and time.monotonic() >= stall_at:
                    self._say_stalled(generation, time.monotonic() - began)
                    stall_at = time.monotonic() + 6 * STALL_S
            if self.verifier is None or not self._liars(run_id, generation):
                self.book.new_generation()
                return

    def _say_stalled(self, generation: int, waited: float) -> None:
        """One line when a generation has waited ``STALL_S`` (then every 6 × that): what is
        still out (each job's holders, how long ago leased, seconds to its deadline, who gave
        it back), what is pending, and how this run's lease requests fared meanwhile — so a
        stall names its job, its lease and why that job was not leased again."""
        c, mono = self.counters, time.monotonic()
        out = "; ".join(self.book.describe(mono)[:4]) or "none in the lease book"
        print(f"coordinator: {self.key} generation {generation} waiting {waited:.0f} s: "
              f"{self.store.pending(self.run_id)} pending; out: {out}; alive "
              f"{len(self.workers)}; lease asks {c['lease_asks']} (empty {c['lease_empty']}, "
              f"no room {c['lease_no_room']}, stale {c['lease_stale']}), answered idle "
              f"{c['lease_idle']}, expired {c['expired']}, abandoned "
              f"{c['abandoned']}, replies failed {c['reply_failed']}", file=sys.stderr,
              flush=True)

    def _liars(self, run_id: int, generation: int) -> set[str]:
        """Verify the generation's results — re-computed on a thread of their own while this
        one keeps serving —; quarantine each identity caught lying (in the store too: a
        restart keeps it) and send all its results of the generation back to pending. The
        liars."""
        assert self.verifier is not None
        chosen = self.verifier.choose(self.store.done_jobs(run_id, generation))
        if not chosen:
            return set()
        lies = self.verifier.judge(chosen, self._off_thread(self.verifier.recompute, chosen))
        self.counters["verified"] += len(chosen)
        self._keep_ledger({d.worker_id for d in chosen})
        return self._quarantine_liars(run_id, generation, lies)

    def _off_thread(self, work: Callable[[Any], _T], arg: Any) -> _T:
        """``work(arg)`` on the verification thread; requests are served meanwhile."""
        if self._verifying is None:
            self._verifying = ThreadPoolExecutor(1, thread_name_prefix="ens3-verify")
        future = self._verifying.submit(work, arg)
        while not future.done():
            self._serve(0.05)
        return future.result()

    def _keep_ledger(self, workers: set[str]) -> None:
        """Store the probation counts of these identities while they serve it (after it, a
        count changes nothing and is not written)."""
        assert self.verifier is not None
        held = self.verifier.held
        due = sorted(w for w in workers if 0 < held[w] <= self.verifier.probation)
        if due:
            with self.store.batch():
                for w in due:
                    self.store.record_trust(w, held=held[w])

    def _quarantine_liars(self, run_id: int, generation: int, lies: list[Lie]) -> set[str]:
        liars = {lie.worker for lie in lies}
        for worker in sorted(liars):
            lie = next(x for x in lies if x.worker == worker)
            self.book.quarantined.add(worker)
            self._quarantined[worker] = "its results disagreed with re-computation"
            self.counters["workers_quarantined"] += 1
            self.counters["lies"] += sum(x.worker == worker for x in lies)
            why = (f"result of {worker} discarded: job {lie.job_id} claimed fitness "
                   f"{lie.claimed[0]:.6g} in {lie.claimed[1]} steps (bumped "
                   f"{lie.claimed[2]}), re-computed {lie.found[0]:.6g} in {lie.found[1]} "
                   f"(bumped {lie.found[2]})")
            self.store.record_trust(worker, quarantined=why)
            self.counters["discarded"] += self.store.discard(run_id, generation, worker, why)
            self.store.release_worker(worker)
            print(f"coordinator: worker {worker} quarantined: {why}", file=sys.stderr,
                  flush=True)
        if liars:
            self._next_announce = 0.0
        return liars

    def serve(self, seconds: float) -> None:
        """Handle what arrives for up to ``seconds`` or until a submission (which may end the
        generation); reap and announce on schedule."""
        self._serving = True
        try:
            self._serve(seconds)
        finally:
            self._serving = False

    def _serve(self, seconds: float) -> bool:
        """``serve``; True if a submission was handled."""
        deadline = time.monotonic() + seconds
        submitted = False
        while not submitted and (left := deadline - time.monotonic()) > 0:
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
            submitted = any(kind == "submit" for kind, *_ in burst)
        self._housekeeping()
        return submitted

    # -- handlers -----------------------------------------------------------------------------

    def _handle(self, burst: list[tuple[str, str, int, Any]]) -> None:
        """Answer a burst of admitted requests in one store transaction (``Store.batch``: one
        commit, one fsync) and reply only once it is committed: a result acknowledged is a
        result on disk."""
        answers: list[tuple[str, str, Any, bool, bytes]] = []
        self._status_json = None  # one status a burst, however many ask it
        try:
            with self.store.batch():
                for kind, identity, size, item in burst:
                    if kind == "presence":
                        self._presence(*item)
                        continue
                    try:
                        answers.append((kind, identity, item, *self._answer(kind, identity, item)))
                    finally:
                        self.door.done(identity, size)
        except BaseException:
            for _, _, item, _, _ in answers:
                item.drop()  # nothing of the burst is stored: no one is told it is
            raise
        for kind, identity, item, ok, reply in answers:
            self._reply(kind, identity, item, ok, reply)

    def _answer(self, kind: str, identity: str, item: Any) -> tuple[bool, bytes]:
        """(ok, reply) for one request; a refused one changes nothing in the store."""
        try:
            if identity in self.revoked.names:  # revoked since it was admitted
                raise Ens3Error(f"{identity} is revoked")
            if kind == "lease":
                came = self._arrived.pop(id(item), None)
                stale = came is not None and time.monotonic() - came > self.settings.stale_lease_s
                return True, self._lease(identity, _payload(item), stale)
            if kind == "submit":
                attachment = item.attachment.to_bytes() if item.attachment else None
                return True, self._submit(identity, _payload(item), attachment)
            if kind == "status":
                return True, self._status(_payload(item))
            return True, self._control(_payload(item))
        except StorageFault:
            raise  # the run stops with one line; nothing half-written, resumable
        except Refusal as exc:  # counted where it was refused, under its own name
            return False, str(exc).encode()
        except Ens3Error as exc:
            self.counters["malformed"] += 1
            return False, str(exc).encode()
        except Exception as exc:  # a message must never kill the coordinator
            self.counters["internal_error"] += 1
            print(f"ens3: coordinator: {kind} request failed: {type(exc).__name__}: "
                  f"{str(exc)[:200]}", file=sys.stderr, flush=True)
            return False, f"internal error: {type(exc).__name__}".encode()

    def _reply(self, kind: str, identity: str, item: Any, ok: bool, reply: bytes) -> None:
        try:
            if ok:
                # the concrete key, not the query's: a client asking ens3/*/status learns the run
                item.reply(self._reply_key(kind, identity), reply)
            else:
                item.reply_err(reply)
        except zenoh.ZError:
            self.counters["reply_failed"] += 1  # the asker is gone: nothing to tell
        finally:
            item.drop()

    def _reply_key(self, kind: str, identity: str) -> str:
        if kind == "lease":
            return keys.lease(self.key, identity)
        if kind == "submit":
            return keys.submit(self.key, identity)
        asker = None if identity.startswith("~") else identity  # the shared door: bare key
        return keys.status(self.key, asker) if kind == "status" else keys.control(self.key, asker)

    def _lease(self, identity: str, payload: bytes, stale: bool = False) -> bytes:
        req = decode(LeaseRequest, payload)
        _same_identity(req.worker_id, identity, self.counters)
        target = keys.target_of(identity)
        if target is None:
            self.counters["lease_refused"] += 1
            raise Ens3Error(f"{identity} is an operator: operators lease no jobs")
        if identity in self.book.quarantined:
            self.counters["lease_refused"] += 1
            raise Ens3Error(f"worker {identity} is quarantined: " + self._quarantined.get(
                identity, f"it reported errors for {self.settings.max_strikes} jobs that "
                          "other workers evaluated"))
        if problem := protocol_problem(req.protocol, f"worker {identity}", "this coordinator"):
            self.counters["version_refused"] += 1
            raise Ens3Error(problem)
        if target == "sim" and req.sim_version != self.sim_version:
            self.counters["version_refused"] += 1
            raise Ens3Error(f"simulator version {req.sim_version or '(none)'!r} is not the "
                            f"coordinator's ({self.sim_version}): its episodes would not give "
                            "the same lineage")
        now, mono = time.time(), time.monotonic()
        self.store.touch_worker(identity, target, req.host, now)  # at most every few s
        if req.abandoned:
            self._abandon(identity, req.abandoned)
        n = self.book.room(identity, mono, self._share(req.max_jobs, identity, target))
        if stale:  # its asker has likely stopped waiting: nothing it would not collect
            self.counters["lease_stale"] += 1
            n = 0
        # The lease length follows the job's target (an identity runs one target only), and
        # for sim jobs what the batch should take this identity (``LeaseBook.period``).
        lease_s = (self.settings.robot_lease_s if target == "robot" else
                   self._period(identity, n * self._job_steps))
        jobs: list[LeasedJobInfo] = []
        if n > 0:
            alive = {w for w, t in self.workers.items() if t == target}
            jobs = self.store.lease(identity, {target}, n, lease_s, now, self.run_id,
                                    exclude=self.book.given_back(identity, alive))
        self.counters["leased"] += len(jobs)
        self.counters["lease_asks"] += 1
        self.counters["lease_no_room"] += n <= 0
        batch_steps = sum(j.steps for j in jobs)
        self._job_steps = jobs[-1].steps if jobs else self._job_steps
        tokens = [self.book.issue(j.id, identity, {"steps": j.steps, "trace": j.trace},
                                  j.target, mono + lease_s, _per_step(j.task_json), now=mono,
                                  batch_steps=batch_steps, info=j)
                  for j in jobs]
        if not jobs and n > 0 and self.settings.backups and not self.book.held.get(identity):
            jobs, tokens = self._backups(identity, target, now, mono)
        self.counters["lease_empty"] += not jobs
        if req.request and jobs:
            self._requests[(identity, req.request)] = [j.id for j in jobs]
            while len(self._requests) > REQUESTS_KEPT:
                self._requests.popitem(last=False)
        return lease_reply(self.key, jobs, tokens)

    def _period(self, identity: str, steps: int) -> float:
        s = self.settings
        return self.book.period(identity, steps, s.min_lease_s, s.lease_s) if steps else s.lease_s

    def _backups(self, identity: str, target: str, now: float,
                 mono: float) -> tuple[list[LeasedJobInfo], list[str]]:
        """An idle identity at the generation's tail (nothing pending) gets the oldest
        outstanding job again (MapReduce's backup tasks): the first valid result wins, the
        other holder's submit is refused as retired. Nothing changes in the store: the job
        stays leased to its first holder until one of them submits."""
        if target != "sim" or self.store.pending(self.run_id):
            return [], []
        found = self.book.backups(identity, target, 1, mono, self.settings.backup_after_s,
                                  self.book.rate() or 0.0)
        jobs, tokens = [], []
        for job_id, info in found:
            period = self._period(identity, info.steps)
            tokens.append(self.book.issue(job_id, identity, {"steps": info.steps,
                                                             "trace": info.trace},
                                          target, mono + period, _per_step(info.task_json),
                                          now=mono, backup=True, info=info))
            jobs.append(dataclasses.replace(info, deadline=now + period))
        self.counters["backup_leased"] += len(jobs)
        return jobs, tokens

    def _abandon(self, identity: str, requests: list[str]) -> None:
        """The identity stopped waiting for the replies of these lease requests: what they
        leased goes back at once (not at the lease's deadline), no bench."""
        ids = [j for r in requests for j in self._requests.pop((identity, r), [])]
        back = self.book.abandon(identity, ids) if ids else []
        if back:
            self.counters["abandoned"] += self.store.release_jobs(identity, back)
            self._next_announce = 0.0

    def _share(self, asked: int, identity: str, target: str) -> int:
        """At most a fair share, so no worker sits on the generation's tail while the others
        idle. A worker's first lease of a wave of jobs (since the queue was last empty) gets its
        share of the whole wave — 30 jobs, 2 workers: 15 each, one lockstep batch each —;
        later leases a share of what is still pending (15, 8, 4, …: small batches are slow,
        but a worker that is away does not hold up the wave). Workers are counted by identity:
        extra liveliness tokens of one identity change nothing."""
        alive = max(1, sum(1 for t in self.workers.values() if t == target))
        pending = self.store.pending(self.run_id)
        if not pending:
            self._wave, self._wave_leased = 0, set()
            return 1
        self._wave = max(self._wave, pending)
        if identity in self._wave_leased:
            return max(1, min(asked, -(-pending // alive)))
        self._wave_leased.add(identity)
        return max(1, min(asked, -(-self._wave // alive)))

    def _submit(self, identity: str, payload: bytes, attachment: bytes | None) -> bytes:
        if identity in self.book.quarantined:  # its late results, too, are not taken
            self.counters["rejected_quarantined"] += 1
            raise Ens3Error(f"worker {identity} is quarantined: no result of it is taken")
        header = read_header(attachment)
        if attachment is not None and len(header) != attachment.count(b",") + 1:
            self.counters["rejected_repeated"] += 1
            raise Refusal("a job id appears twice in this submit's header: none is taken")
        # The tokens first: a body is parsed only if it carries a lease of this identity, and
        # is bounded by how many it carries (a replay of retired tokens costs a lookup each).
        valid = sum(self.book.holds_token(j, t, identity) for j, t in header.items())
        if not valid:
            retired = any(self.book.retired_for(j, identity) for j in header)
            self.counters["rejected_retired" if retired else "rejected_token"] += 1
            if retired:
                raise Refusal("every job of this submit has its result in already (its token "
                              "is retired)")
            raise Ens3Error(f"no result in this submit carries the token of a lease of "
                            f"{identity}")
        bound = (limits.MAX_SUBMIT_BYTES if any(self.book.wants_trace(j) for j in header)
                 else min(limits.MAX_SUBMIT_BYTES, valid * RESULT_BYTES))
        if len(payload) > bound:
            self.counters["oversized"] += 1
            raise Ens3Error(f"submit of {len(payload)} bytes for {valid} current leases "
                            f"(at most {bound})")
        req = decode(SubmitRequest, payload)
        _same_identity(req.worker_id, identity, self.counters)
        if len({r.job_id for r in req.results}) != len(req.results):
            self.counters["rejected_repeated"] += 1
            raise Refusal("a job id appears twice in this submit: none is taken")
        now = time.time()
        outcomes = ["rejected"] * len(req.results)
        good: list[tuple[int, Result]] = []
        for i, r in enumerate(req.results):
            why = ("not the token of the header" if header.get(r.job_id) != r.token else
                   self.book.refuse(r.job_id, r.token, r.fitness, r.steps, r.error, identity))
            if why is not None:
                self.counters["rejected"] += 1
                if "retired" in why:
                    self.counters["rejected_retired"] += 1
                elif "token" in why:
                    self.counters["rejected_token"] += 1
                else:
                    self.counters["rejected_result"] += 1
                    self._say_refused(identity, r.job_id, why)
            elif r.error is not None:
                outcomes[i] = self._fail(r, identity, now)
            else:
                if r.trace is not None and not self.book.wants_trace(r.job_id):
                    self.counters["trace_dropped"] += 1  # stored only for jobs that asked
                    r = r.model_copy(update={"trace": None})
                good.append((i, r))
        items = [(r.job_id, identity, _evaluation(r)) for _, r in good]
        backups = {r.job_id for _, r in good if self.book.is_backup(r.job_id, identity)}
        for (i, r), outcome in zip(good, self.store.submit_many(items, now), strict=True):
            outcomes[i] = outcome.value
            self.counters[outcome.value] += 1
            if outcome is SubmitOutcome.ACCEPTED:
                self.counters["backup_won"] += r.job_id in backups
                for w in self.book.accepted(r.job_id, identity, time.monotonic()):
                    self.counters["workers_quarantined"] += 1
                    self.store.release_worker(w)
                    self.store.record_trust(w, quarantined=(
                        f"it reported errors for {self.settings.max_strikes} jobs that "
                        "other workers evaluated"))
                    print(f"coordinator: worker {w} quarantined: it reported errors for "
                          f"{self.settings.max_strikes} jobs other workers then evaluated",
                          file=sys.stderr, flush=True)
        return encode(SubmitReply(outcomes=outcomes))

    def _say_refused(self, identity: str, job_id: int, why: str) -> None:
        """One line the first time an identity's result is refused for what it reports (not
        for its token): a run whose every result is refused would otherwise stall in silence."""
        if identity in self._refused_once or len(self._refused_once) >= 64:
            return
        self._refused_once.add(identity)
        print(f"coordinator: refused a result of job {job_id} from {identity}: {why} (later "
              "refusals are counted in `ens3 status`)", file=sys.stderr, flush=True)

    def _fail(self, r: Result, identity: str, now: float) -> str:
        """An error result, counted against the identity (``LeaseBook.failed``)."""
        target = keys.target_of(identity) or r.target
        able = sum(1 for t in self.workers.values() if t == target)
        quarantine = self.book.failed(r.job_id, identity, able, target)
        # The store quarantines when attempts reach the bound it is given: 1 (always) or never.
        state = self.store.fail(r.job_id, identity, r.error or "", now,
                                1 if quarantine else limits.MAX_ID)
        if state == "quarantined":
            self.book.forget(r.job_id)
        self.counters["failed"] += 1
        return state

    def _status(self, payload: bytes) -> bytes:
        """The run's status, worked out once per burst: a burst of 64 status queries (a
        flooder's queue) costs one, and the operator's query behind it waits for none."""
        if self._status_json is None:
            self._status_json = json.dumps(self.status()).encode()
        return self._status_json

    def _control(self, payload: bytes) -> bytes:
        req = decode(ControlRequest, payload)
        if self.control is None:
            raise Ens3Error("this coordinator takes no parameter changes")
        reply = self.control(req)
        self.counters["control_ok" if reply.ok else "control_rejected"] += 1
        return encode(reply)

    def _presence(self, key: str, kind: zenoh.SampleKind) -> None:
        """Liveliness tokens, counted per identity: an identity is alive while it holds one."""
        identity = keys.token_identity(key)
        target = keys.target_of(identity) if identity else None
        if identity is None or target is None or identity in self.revoked.names:
            return
        tokens = self._tokens.setdefault(identity, set())
        if kind == zenoh.SampleKind.DELETE:
            tokens.discard(key)
            if tokens:
                return
            del self._tokens[identity]
            self.workers.pop(identity, None)
            # A vanished lease is no failure of its job: back to pending, no attempt used.
            self.book.vanished(identity, time.monotonic(), self.settings.lease_s)
            released = self.store.release_worker(identity, None)
            self.counters["released"] += released
            if released:
                self._next_announce = 0.0  # tell the others at once
        elif len(tokens) < self.settings.tokens_per_identity:
            tokens.add(key)
            if identity not in self.workers:
                self.workers[identity] = target
                self.store.touch_worker(identity, target, "", time.time())

    def _revocations(self) -> None:
        """Identities newly on the revocation list: forgotten as workers, their leases back
        to pending at once (as if their last token went: ``LeaseBook.vanished``)."""
        names = self.revoked.refresh()
        if names is self._given_back:  # the same list (replaced whole when it changes)
            return
        for identity in sorted(names - self._given_back):
            self._tokens.pop(identity, None)
            self.workers.pop(identity, None)
            self.book.vanished(identity)
            released = self.store.release_worker(identity, None)
            self.counters["revoked_released"] += released
            if released:
                self._next_announce = 0.0
                print(f"coordinator: {identity} revoked: {released} leased job(s) back to "
                      "pending", file=sys.stderr, flush=True)
        self._given_back = names

    def _housekeeping(self) -> None:
        self._revocations()
        now = time.monotonic()
        if now >= self._next_reap:
            # Expired leases go back to pending, never to quarantine (a hoarder must not
            # quarantine jobs); the book benches their identities (``LeaseBook.lapsed``).
            self.book.lapsed(now, self.settings.lease_s)
            self.counters["expired"] += self.store.reap_expired(time.time(), limits.MAX_ID)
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
    # whose repr is its JSON.
    parts = [f'{{"job_id": {j.id}, "deadline": {float(j.deadline)!r}, "target": "{j.target}", '
             f'"spec": {j.payload_json}, "token": {_quoted(t)}}}'
             for j, t in zip(jobs, tokens, strict=True)]
    return (f'{{"schema": {SCHEMA}, "run": {json.dumps(run)}, "jobs": [{", ".join(parts)}], '
            f'"protocol": {PROTOCOL}}}'.encode())


@functools.lru_cache(maxsize=64)
def _per_step(task_json: str) -> tuple[float, float]:
    """A job's task's per-step fitness range (``limits.step_range``), worked out once per
    distinct task text (a run has one task per stage), not for every result."""
    return limits.step_range(dict(json.loads(task_json) or {}))


def _quoted(token: str) -> str:
    return f'"{token}"' if token.isalnum() else json.dumps(token)


def _same_identity(worker_id: str, identity: str, counters: Counter[str]) -> None:
    """A payload naming another identity than its key is refused (framing)."""
    if worker_id != identity:
        counters["impersonation"] += 1
        raise Ens3Error(f"worker_id {worker_id!r} is not the identity of the key it came on "
                        f"({identity})")


def _evaluation(r: Result) -> EvaluationResult:
    return EvaluationResult(r.fitness, r.steps, r.bumped, r.duration_s, r.target, r.trace)
