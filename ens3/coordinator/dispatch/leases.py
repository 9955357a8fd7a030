"""The coordinator's door for results: lease tokens, fitness ranges, who is to blame.

Pure bookkeeping, no zenoh and no SQL (the dispatcher asks, the store records). A *worker*
here is an identity (``ens3.common.keys``): with ``ens3 deploy`` credentials, a certificate's
common name, taken from the key a request came on, never from the message.

* Every lease gets a random token (128 bits). A result is taken only with the token of the
  job's latest lease from this coordinator process, *to the identity that submits it*: a peer
  that never leased the job, a result for another run's job, a replay after the job was leased
  again, another identity's token, or no token at all is refused. A restarted coordinator gives
  every lease back (``Store.release_run``), so tokens need not outlive the process.
* A result must be one the job could produce: finite, no more steps than the job has, and a
  fitness within the task's real range (``limits.fitness_range``).
* An error result counts against the *identity*, not the job: a job is quarantined only once as
  many distinct identities as could run it (up to ``max_attempts``) have failed it. An identity
  that reported an error for a job another identity then evaluated fine gets a strike;
  ``max_strikes`` strikes and it is quarantined (its lease requests are refused). A lease that
  expires or whose holder vanishes is no failure of the job (it goes back to pending, however
  often), but it costs its identity: after a lapse it may hold no job for one lease period,
  then one, and twice as many after each accepted result; after vanishing, one (bounded
  in-flight jobs: a hoarder holds a generation up by one lease expiry, then by one job).
"""

from __future__ import annotations

import math
import os
import secrets
from collections import Counter, OrderedDict
from dataclasses import dataclass, field
from typing import Any

from ens3.common import limits

DONE_KEPT = 100_000  # tokens of accepted results kept to tell a resend ('duplicate') from a forgery


@dataclass
class _Lease:
    token: str
    worker: str
    steps: int
    per_step: tuple[float, float]  # the task's per-step fitness range (limits.step_range)
    trace: bool = False
    deadline: float = math.inf
    held: bool = True  # counted in its worker's in-flight jobs (no longer, once it lapsed)


@dataclass
class LeaseBook:
    max_attempts: int = 3
    max_strikes: int = 3
    _leases: dict[int, _Lease] = field(default_factory=dict)
    _failures: dict[int, list[str]] = field(default_factory=dict)  # job → workers that failed it
    # job → (token, worker) of its accepted result
    _done: OrderedDict[int, tuple[str, str]] = field(default_factory=OrderedDict)
    strikes: Counter[str] = field(default_factory=Counter)
    quarantined: set[str] = field(default_factory=set)
    seen: dict[str, set[str]] = field(default_factory=dict)  # target → workers that leased
    held: Counter[str] = field(default_factory=Counter)  # worker → jobs it holds now
    traces: Counter[str] = field(default_factory=Counter)  # worker → trace jobs it holds now
    _cap: dict[str, int] = field(default_factory=dict)  # worker → in-flight bound after a lapse
    _benched: dict[str, float] = field(default_factory=dict)  # worker → no jobs before this

    def issue(self, job_id: int, worker: str, payload: dict[str, Any],
              target: str = "sim", deadline: float = math.inf,
              per_step: tuple[float, float] | None = None) -> str:
        """A new lease of ``job_id``: its token (any older lease's token stops working). The
        payload's ``task`` is read now; later changes to that dict are not seen. ``per_step``:
        the task's ``limits.step_range`` when the caller has it already (the dispatcher keeps
        it per task text), else worked out from the payload's task."""
        self.seen.setdefault(target, set()).add(worker)
        self._drop(job_id)
        token = os.urandom(16).hex()  # 128 bits from the OS's CSPRNG, as secrets.token_hex
        steps = int(payload.get("steps", 0))
        trace = bool(payload.get("trace", False))
        if per_step is None:
            per_step = limits.step_range(payload.get("task") or {})
        self._leases[job_id] = _Lease(token, worker, steps, per_step, trace, deadline)
        self.held[worker] += 1
        self.traces[worker] += trace
        return token

    def room(self, worker: str, now: float, asked: int) -> int:
        """How many more jobs ``worker`` may hold now (``asked`` if it never let one lapse)."""
        if self._benched.get(worker, 0.0) > now:
            return 0
        cap = self._cap.get(worker)
        return asked if cap is None else max(0, min(asked, cap - self.held[worker]))

    def holds_token(self, job_id: int, token: str, worker: str) -> bool:
        """True if ``token`` is ``worker``'s current lease of the job, or its accepted one."""
        lease = self._leases.get(job_id)
        if lease is not None:
            return lease.worker == worker and secrets.compare_digest(lease.token, token)
        done = self._done.get(job_id)
        return done is not None and done[1] == worker and secrets.compare_digest(done[0], token)

    def wants_trace(self, job_id: int) -> bool:
        lease = self._leases.get(job_id)
        return lease is not None and lease.trace

    def refuse(self, job_id: int, token: str, fitness: float, steps: int,
               error: str | None, worker: str | None = None) -> str | None:
        """Why this result is not taken (None: it may go to the store)."""
        lease = self._leases.get(job_id)
        if not token:
            return "no lease token"
        done = self._done.get(job_id)
        if lease is None and done is not None and secrets.compare_digest(done[0], token):
            return None  # a resend of an accepted result: the store answers 'duplicate'
        if lease is None or not secrets.compare_digest(lease.token, token):
            return "not the token of a current lease of this run"
        if worker is not None and lease.worker != worker:
            return "the token of another identity's lease"
        if error is not None:
            return None
        return limits.check_result(fitness, steps, lease.steps, lease.per_step)

    def accepted(self, job_id: int, worker: str) -> list[str]:
        """The job's result is in: workers that failed it got it wrong, and are struck; the
        workers quarantined by this."""
        lease = self._leases.get(job_id)
        if lease is not None:
            self._done[job_id] = (lease.token, lease.worker)
            while len(self._done) > DONE_KEPT:
                self._done.popitem(last=False)
            self._drop(job_id)
        if worker in self._cap:  # a result in: trust grows back, doubling
            self._cap[worker] *= 2
            if self._cap[worker] > 1024:
                del self._cap[worker]
        failures = self._failures.pop(job_id, None)
        if not failures:  # the common case: nobody failed it
            return []
        newly = []
        for w in sorted(set(failures) - {worker}):
            self.strikes[w] += 1
            if self.strikes[w] >= self.max_strikes and w not in self.quarantined:
                self.quarantined.add(w)
                newly.append(w)
        return newly

    def failed(self, job_id: int, worker: str, able: int, target: str = "sim") -> bool:
        """``worker`` reported an error for the job; True if the job should be quarantined:
        as many distinct identities as could run it (up to ``max_attempts``) have failed it.
        ``able``: how many identities alive now could run the job. Identities that have leased
        ``target`` jobs from us count too, so a liar cannot quarantine jobs in the moments
        when the honest workers are restarting."""
        self._drop(job_id)
        failures = self._failures.setdefault(job_id, [])
        failures.append(worker)
        distinct = len(set(failures))
        able = max(able, len(self.seen.get(target, ())))
        return len(failures) >= self.max_attempts and distinct >= min(self.max_attempts,
                                                                      max(1, able))

    def lapsed(self, now: float, bench_s: float) -> list[tuple[int, str]]:
        """Leases past their deadline: (job, worker) each; each such worker is benched for
        ``bench_s`` and may then hold one job (``room``). The token keeps working until the
        job is leased again: a late result is still the first valid one."""
        gone = [(j, lease.worker) for j, lease in self._leases.items()
                if lease.held and lease.deadline < now]
        for job_id, worker in gone:
            self._release(job_id)
            self._benched[worker] = now + bench_s
            self._cap[worker] = 1
        return gone

    def vanished(self, worker: str) -> list[int]:
        """The identity's last liveliness token went (the store gives its leases back). If it
        held any it may hold one job at a time until results come in (a link cut is no crime,
        but lease-and-vanish must not pay)."""
        jobs = [j for j, lease in self._leases.items() if lease.worker == worker and lease.held]
        for job_id in jobs:
            self._release(job_id)
        if jobs:
            self._cap[worker] = 1
        return jobs

    def forget(self, job_id: int) -> None:
        """The job is settled (quarantined, or done elsewhere): drop what we kept for it."""
        self._drop(job_id)
        self._failures.pop(job_id, None)

    def _release(self, job_id: int) -> None:
        """The lease no longer counts as held (its job is pending again); its token stays."""
        lease = self._leases[job_id]
        self._uncount(lease)
        lease.held = False

    def _drop(self, job_id: int) -> None:
        lease = self._leases.pop(job_id, None)
        if lease is not None and lease.held:
            self._uncount(lease)

    def _uncount(self, lease: _Lease) -> None:
        if lease.held:
            self.held[lease.worker] -= 1
            self.traces[lease.worker] -= lease.trace
            if self.held[lease.worker] <= 0:
                del self.held[lease.worker]
            if self.traces[lease.worker] <= 0:
                del self.traces[lease.worker]
