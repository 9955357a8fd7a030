"""The coordinator's door for results: lease tokens, fitness ranges, who is to blame, and how
long a lease may last (docs/design.md §5, *Leases*).

Pure bookkeeping, no zenoh and no SQL (the dispatcher asks, the store records). A *worker*
here is an identity (``ens3.common.keys``): with ``ens3 deploy`` credentials, a certificate's
common name, taken from the key a request came on, never from the message.

* Every lease gets a random token (128 bits). A result is taken only with the token of a
  lease of the job from this coordinator process, *to the identity that submits it*: a peer
  that never leased the job, a result for another run's job, a replay after the job was leased
  again, another identity's token, or no token at all is refused. A job may be out on several
  leases at once — its first lease and *backups* (``backups``) to other identities at a
  generation's tail —; each holder's token works until the job's result is in. Then every
  token of the job is *retired*: a replay of an accepted result is refused from its header,
  before its body is read, and counts as no work. A restarted coordinator gives every lease
  back (``Store.release_run``), so tokens need not outlive the process.
* A result must be one the job could produce: finite, no more steps than the job has, and a
  fitness within the task's real range (``limits.fitness_range``).
* An error result counts against the *identity*, not the job: a job is quarantined only once as
  many distinct identities as could run it (up to ``max_attempts``) have failed it. An identity
  that reported an error for a job another identity then evaluated fine gets a strike;
  ``max_strikes`` strikes and it is quarantined (its lease requests are refused).
* A lease that expires or whose holder vanishes is no failure of the job (it goes back to
  pending, however often), but it costs its identity: after a lapse — or a second vanish
  within ``VANISH_WINDOW_S`` — it may hold no job for one lease period, then one, and twice as
  many after each accepted result; after a first vanish, one. An identity that gave a job back
  (lapsed, vanished, errored, abandoned) is not given that job again in the generation while
  another identity could run it (``given_back``): a staller cannot re-lease what it stalls.
* A lease lasts what its jobs should take (``period``): ``FACTOR`` times the identity's own
  recent seconds per step (the coordinator's clock, from lease to result) times the batch's
  steps, plus ``SLACK_S``, within the dispatcher's bounds; an identity without history gets
  the median of the others', or the upper bound.
"""

from __future__ import annotations

import math
import os
import secrets
import statistics
from collections import Counter, OrderedDict, deque
from dataclasses import dataclass, field
from typing import Any

from ens3.common import limits

DONE_KEPT = 100_000  # jobs whose result is in, kept to tell a retired token from a forgery
FACTOR = 4.0  # a lease lasts this many times what its jobs should take …
SLACK_S = 2.0  # … plus this (a reply's round trip, a scheduler's hiccup)
SAMPLES = 16  # recent seconds-per-step samples kept per identity
VANISH_WINDOW_S = 600.0  # a second vanish with leases within this is benched like a lapse
COPIES = 2  # at most this many held leases of one job at once (its first and one backup)


@dataclass
class _Lease:
    token: str
    worker: str
    steps: int
    per_step: tuple[float, float]  # the task's per-step fitness range (limits.step_range)
    trace: bool = False
    deadline: float = math.inf
    held: bool = True  # counted in its worker's in-flight jobs (no longer, once it lapsed)
    issued: float = 0.0  # monotonic time of the lease
    batch_steps: int = 0  # steps of all the jobs leased with it (one lockstep batch)
    backup: bool = False
    info: Any = None  # the store's LeasedJobInfo: what a backup lease of the job replies
    target: str = "sim"


@dataclass
class LeaseBook:
    max_attempts: int = 3
    max_strikes: int = 3
    _leases: dict[int, dict[str, _Lease]] = field(default_factory=dict)  # job → worker → lease
    _failures: dict[int, list[str]] = field(default_factory=dict)  # job → workers that failed it
    # job whose result is in → the identities that held a lease of it then (their tokens retired)
    _done: OrderedDict[int, frozenset[str]] = field(default_factory=OrderedDict)
    strikes: Counter[str] = field(default_factory=Counter)
    quarantined: set[str] = field(default_factory=set)
    seen: dict[str, set[str]] = field(default_factory=dict)  # target → workers that leased
    held: Counter[str] = field(default_factory=Counter)  # worker → jobs it holds now
    traces: Counter[str] = field(default_factory=Counter)  # worker → trace jobs it holds now
    _cap: dict[str, int] = field(default_factory=dict)  # worker → in-flight bound after a lapse
    _benched: dict[str, float] = field(default_factory=dict)  # worker → no jobs before this
    _vanished_at: dict[str, float] = field(default_factory=dict)  # worker → its last vanish
    _gave_back: dict[int, set[str]] = field(default_factory=dict)  # job → who gave it back
    _rates: dict[str, deque[float]] = field(default_factory=dict)  # worker → s per step
    _all_rates: deque[float] = field(default_factory=lambda: deque(maxlen=4 * SAMPLES))
    retired: int = 0  # results refused because their job's result was in already

    def issue(self, job_id: int, worker: str, payload: dict[str, Any],
              target: str = "sim", deadline: float = math.inf,
              per_step: tuple[float, float] | None = None, *, now: float = 0.0,
              batch_steps: int = 0, backup: bool = False, info: Any = None) -> str:
        """A new lease of ``job_id``: its token. A first lease (not ``backup``) ends the job's
        earlier first leases (their tokens stop working); backups are kept. The payload's
        ``task`` is read now; later changes to that dict are not seen. ``per_step``: the task's
        ``limits.step_range`` when the caller has it already (the dispatcher keeps it per task
        text), else worked out from the payload's task."""
        self.seen.setdefault(target, set()).add(worker)
        leases = self._leases.setdefault(job_id, {})
        for w in [w for w, lease in leases.items() if w == worker or not (backup or lease.backup)]:
            self._uncount(leases.pop(w))
        token = os.urandom(16).hex()  # 128 bits from the OS's CSPRNG, as secrets.token_hex
        steps = int(payload.get("steps", 0))
        trace = bool(payload.get("trace", False))
        if per_step is None:
            per_step = limits.step_range(payload.get("task") or {})
        leases[worker] = _Lease(token, worker, steps, per_step, trace, deadline, True, now,
                                batch_steps or steps, backup, info, target)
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
        """True if ``token`` is ``worker``'s lease of the job and the job's result is not in."""
        lease = self._leases.get(job_id, {}).get(worker)
        return lease is not None and secrets.compare_digest(lease.token, token)

    def wants_trace(self, job_id: int) -> bool:
        return any(lease.trace for lease in self._leases.get(job_id, {}).values())

    def refuse(self, job_id: int, token: str, fitness: float, steps: int,
               error: str | None, worker: str | None = None) -> str | None:
        """Why this result is not taken (None: it may go to the store)."""
        if not token:
            return "no lease token"
        leases = self._leases.get(job_id, {})
        lease = leases.get(worker) if worker is not None else next(
            (x for x in leases.values() if secrets.compare_digest(x.token, token)), None)
        if lease is None or not secrets.compare_digest(lease.token, token):
            if self.retired_for(job_id, worker):
                self.retired += 1
                return "a retired token: the job's result is in"
            if any(secrets.compare_digest(x.token, token) for x in leases.values()):
                return "the token of another identity's lease"
            return "not the token of a current lease of this run"
        if error is not None:
            return None
        return limits.check_result(fitness, steps, lease.steps, lease.per_step)

    def accepted(self, job_id: int, worker: str, now: float | None = None) -> list[str]:
        """The job's result is in: every lease of it ends (its tokens retire; a backup's
        holder learns from its submit), the winner's time is noted (``period``); workers that
        failed it got it wrong, and are struck; the workers quarantined by this."""
        leases = self._leases.pop(job_id, {})
        win = leases.get(worker)
        if win is not None and now is not None and win.batch_steps > 0 and now >= win.issued:
            rate = (now - win.issued) / win.batch_steps
            self._rates.setdefault(worker, deque(maxlen=SAMPLES)).append(rate)
            self._all_rates.append(rate)
        for lease in leases.values():
            self._uncount(lease)
        self._done[job_id] = frozenset(leases) | {worker}
        while len(self._done) > DONE_KEPT:
            self._done.popitem(last=False)
        self._gave_back.pop(job_id, None)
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

    def is_backup(self, job_id: int, worker: str) -> bool:
        lease = self._leases.get(job_id, {}).get(worker)
        return lease is not None and lease.backup

    def retired_for(self, job_id: int, worker: str | None) -> bool:
        """Whether the job's result is in and ``worker`` held a lease of it (None: anyone)."""
        holders = self._done.get(job_id)
        return holders is not None and (worker is None or worker in holders)

    def failed(self, job_id: int, worker: str, able: int, target: str = "sim") -> bool:
        """``worker`` reported an error for the job; True if the job should be quarantined:
        as many distinct identities as could run it (up to ``max_attempts``) have failed it.
        ``able``: how many identities alive now could run the job. Identities that have leased
        ``target`` jobs from us count too, so a liar cannot quarantine jobs in the moments
        when the honest workers are restarting."""
        lease = self._leases.get(job_id, {}).pop(worker, None)
        if lease is not None:
            self._uncount(lease)
        self._gave_back.setdefault(job_id, set()).add(worker)
        failures = self._failures.setdefault(job_id, [])
        failures.append(worker)
        distinct = len(set(failures))
        able = max(able, len(self.seen.get(target, ())))
        return len(failures) >= self.max_attempts and distinct >= min(self.max_attempts,
                                                                      max(1, able))

    def lapsed(self, now: float, bench_s: float) -> list[tuple[int, str]]:
        """Leases past their deadline: (job, worker) each; each such worker is benched for
        ``bench_s`` (or its lease's period, if shorter) and may then hold one job (``room``), and is not given the job again
        (``given_back``). The token keeps working until the job's first lease goes to
        another identity: a late result is still the first valid one."""
        gone = [(j, w) for j, leases in self._leases.items() for w, lease in leases.items()
                if lease.held and lease.deadline < now]
        for job_id, worker in gone:
            lease = self._leases[job_id][worker]
            self._release(job_id, worker)
            # benched for the lease's own period at most: an honest worker slowed down by a
            # busy host sits out a short lease, not the longest
            self._benched[worker] = now + min(bench_s, lease.deadline - lease.issued)
            self._cap[worker] = 1
        return gone

    def vanished(self, worker: str, now: float = 0.0, bench_s: float = 0.0) -> list[int]:
        """The identity's last liveliness token went (the store gives its leases back). If it
        held any it may hold one job at a time until results come in (a link cut is no
        crime); a second such vanish within ``VANISH_WINDOW_S`` benches it like a lapse
        (lease-and-vanish must not pay)."""
        jobs = [j for j, leases in self._leases.items()
                if (lease := leases.get(worker)) is not None and lease.held]
        for job_id in jobs:
            self._release(job_id, worker)
        if jobs:
            self._cap[worker] = 1
            last = self._vanished_at.get(worker)
            if last is not None and now - last < VANISH_WINDOW_S:
                self._benched[worker] = now + bench_s
            self._vanished_at[worker] = now
            if len(self._vanished_at) > 100_000:  # bounded: forget the oldest
                self._vanished_at.pop(next(iter(self._vanished_at)))
        return jobs

    def abandon(self, worker: str, job_ids: list[int]) -> list[int]:
        """``worker`` says it never got the reply that leased these jobs: those it still
        holds go back (no bench: it gave them back itself, and is not given them again)."""
        back = [j for j in job_ids if (lease := self._leases.get(j, {}).get(worker)) is not None
                and lease.held]
        for job_id in back:
            self._release(job_id, worker)
            self._uncount_drop(job_id, worker)
        return back

    def given_back(self, worker: str, alive: set[str]) -> list[int]:
        """Jobs ``worker`` gave back that it must not lease again now: those some other alive
        identity (of ``alive``) has not given back too (else a lone worker would stall)."""
        return [j for j, who in self._gave_back.items()
                if worker in who and any(w not in who for w in alive)]

    def new_generation(self) -> None:
        """A generation's jobs are settled: who gave what back starts afresh."""
        self._gave_back.clear()

    def backups(self, worker: str, target: str, n: int, now: float, after_s: float,
                rate: float = 0.0) -> list[tuple[int, Any]]:
        """Up to ``n`` outstanding jobs to lease again to ``worker`` (an idle identity at a
        generation's tail): the oldest held leases of ``target`` jobs out for over
        ``after_s`` and over twice what their batch should take at ``rate`` s a step (a
        backup of a job about to come in is wasted work), held by others, not already backed
        up, never given back by ``worker``."""
        out: list[tuple[float, int, Any]] = []
        for job_id, leases in self._leases.items():
            if worker in leases or worker in self._gave_back.get(job_id, ()):
                continue
            live = [x for x in leases.values() if x.held]
            if not live or len(live) >= COPIES:
                continue
            first = min(live, key=lambda x: x.issued)
            due = max(after_s, 2 * rate * first.batch_steps)
            if first.target == target and first.info is not None and now - first.issued > due:
                out.append((first.issued, job_id, first.info))
        out.sort(key=lambda x: (x[0], x[1]))
        return [(j, info) for _, j, info in out[:n]]

    def describe(self, now: float) -> list[str]:
        """What the book holds of each job still out, oldest lease first (a stall's report):
        ``job J: W (backup) 12.0 s ago, deadline in 3.0 s, lapsed; given back by X, Y``."""
        rows = []
        for job_id, leases in self._leases.items():
            parts = [f"{x.worker}{' (backup)' if x.backup else ''} {now - x.issued:.1f} s ago, "
                     f"deadline in {x.deadline - now:.1f} s{'' if x.held else ', let go'}"
                     for x in sorted(leases.values(), key=lambda x: x.issued)]
            back = sorted(self._gave_back.get(job_id, ()))
            rows.append((min((x.issued for x in leases.values()), default=now),
                         f"job {job_id}: {', '.join(parts)}"
                         + (f"; given back by {', '.join(back)}" if back else "")))
        rows.sort(key=lambda r: r[0])
        return [text for _, text in rows]

    def period(self, worker: str, steps: int, low: float, high: float) -> float:
        """How long a lease of ``steps`` steps to ``worker`` lasts (see the module doc)."""
        rate = self.rate(worker)
        if rate is None:
            return high
        return min(high, max(low, FACTOR * rate * steps + SLACK_S))

    def rate(self, worker: str | None = None) -> float | None:
        """Median seconds per step of ``worker``'s recent results (None: of everyone's)."""
        own = self._rates.get(worker) if worker is not None else None
        samples = own or self._all_rates
        return statistics.median(samples) if samples else None

    def forget(self, job_id: int) -> None:
        """The job is settled (quarantined, or done elsewhere): drop what we kept for it."""
        for lease in self._leases.pop(job_id, {}).values():
            self._uncount(lease)
        self._failures.pop(job_id, None)
        self._gave_back.pop(job_id, None)

    def _release(self, job_id: int, worker: str) -> None:
        """The lease no longer counts as held (its job is pending again, or backed up); its
        token stays; ``worker`` is not given the job again."""
        lease = self._leases[job_id][worker]
        self._uncount(lease)
        lease.held = False
        self._gave_back.setdefault(job_id, set()).add(worker)

    def _uncount_drop(self, job_id: int, worker: str) -> None:
        leases = self._leases.get(job_id, {})
        leases.pop(worker, None)
        if not leases:
            self._leases.pop(job_id, None)

    def _uncount(self, lease: _Lease) -> None:
        if lease.held:
            lease.held = False
            self.held[lease.worker] -= 1
            self.traces[lease.worker] -= lease.trace
            if self.held[lease.worker] <= 0:
                del self.held[lease.worker]
            if self.traces[lease.worker] <= 0:
                del self.traces[lease.worker]
