"""The coordinator's door for results: lease tokens, fitness bounds, who is to blame for errors.

Pure bookkeeping, no zenoh and no SQL (the dispatcher asks, the store records):

* Every lease gets a random token (128 bits). A result is taken only with the token of the
  job's latest lease from this coordinator process: a peer that never leased the job, a result
  for another run's job, a replay after the job was leased again, or a result with no token at
  all is refused. A restarted coordinator gives every lease back (``Store.release_run``), so
  tokens need not outlive the process.
* A result must be one the job could produce: finite, no more steps than the job has, and
  ``|fitness|`` within the task's bound (``limits.fitness_bound``).
* An error result counts against the *worker*, not the job: a job is quarantined only once as
  many distinct workers as could run it (up to ``max_attempts``) have failed it, and it has
  failed ``max_attempts`` times in all. A worker that reported an error for a job that another
  worker then evaluated fine gets a strike; ``max_strikes`` strikes and it is quarantined (its
  lease requests are refused). So one peer cannot quarantine jobs, and a lone honest worker
  with a genuinely bad job still sees it quarantined after ``max_attempts`` tries.
"""

from __future__ import annotations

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
    task: dict[str, Any]


@dataclass
class LeaseBook:
    max_attempts: int = 3
    max_strikes: int = 3
    _leases: dict[int, _Lease] = field(default_factory=dict)
    _failures: dict[int, list[str]] = field(default_factory=dict)  # job → workers that failed it
    _done: OrderedDict[int, str] = field(default_factory=OrderedDict)  # job → accepted token
    strikes: Counter[str] = field(default_factory=Counter)
    quarantined: set[str] = field(default_factory=set)
    seen: dict[str, set[str]] = field(default_factory=dict)  # target → workers that leased

    def issue(self, job_id: int, worker: str, payload: dict[str, Any],
              target: str = "sim") -> str:
        """A new lease of ``job_id``: its token (any older lease's token stops working)."""
        self.seen.setdefault(target, set()).add(worker)
        token = secrets.token_hex(16)
        steps = int(payload.get("steps", 0))
        self._leases[job_id] = _Lease(token, worker, steps, dict(payload.get("task", {})))
        return token

    def refuse(self, job_id: int, token: str, fitness: float, steps: int,
               error: str | None) -> str | None:
        """Why this result is not taken (None: it may go to the store)."""
        lease = self._leases.get(job_id)
        if not token:
            return "no lease token"
        if lease is None and secrets.compare_digest(self._done.get(job_id, ""), token):
            return None  # a resend of an accepted result: the store answers 'duplicate'
        if lease is None or not secrets.compare_digest(lease.token, token):
            return "not the token of a current lease of this run"
        if error is not None:
            return None
        return limits.check_fitness(fitness, steps, lease.steps, lease.task)

    def accepted(self, job_id: int, worker: str) -> list[str]:
        """The job's result is in: workers that failed it got it wrong, and are struck; the
        workers quarantined by this."""
        lease = self._leases.pop(job_id, None)
        if lease is not None:
            self._done[job_id] = lease.token
            while len(self._done) > DONE_KEPT:
                self._done.popitem(last=False)
        newly = []
        for w in sorted(set(self._failures.pop(job_id, [])) - {worker}):
            self.strikes[w] += 1
            if self.strikes[w] >= self.max_strikes and w not in self.quarantined:
                self.quarantined.add(w)
                newly.append(w)
        return newly

    def failed(self, job_id: int, worker: str, able: int, target: str = "sim") -> bool:
        """``worker`` reported an error for the job; True if the job should be quarantined.
        ``able``: how many workers alive now could run the job. Workers that have leased
        ``target`` jobs from us count too, so a liar cannot quarantine jobs in the moments
        when the honest workers are restarting."""
        self._leases.pop(job_id, None)
        failures = self._failures.setdefault(job_id, [])
        failures.append(worker)
        distinct = len(set(failures))
        able = max(able, len(self.seen.get(target, ())))
        return len(failures) >= self.max_attempts and distinct >= min(self.max_attempts,
                                                                      max(1, able))

    def forget(self, job_id: int) -> None:
        """The job is settled (quarantined, or done elsewhere): drop what we kept for it."""
        self._leases.pop(job_id, None)
        self._failures.pop(job_id, None)
