"""The open jobs of a run held in memory: the store's fast path for leasing (docs/design.md §6).

A job is *open* while it is pending or leased. The writing ``Store`` keeps the open jobs of
every run it has touched here — which are pending (a heap of ids per run and target: oldest
first, as the SQL lease picked them), which are leased and to whom, the payload as the JSON
text a lease reply carries, and how many selection jobs of each generation are still open —
so a lease needs no SELECT and no JSON decoding, a submit reads the database only for jobs
that are no longer open, and ``generation_done``/``pending`` are dictionary look-ups.

The database stays the truth. A run's open jobs are loaded from it (one range of the
``(run_id, state)`` index) the first time the store touches the run, so a resumed coordinator
rebuilds them from the generation it finds; every change here is made inside the write
transaction that makes it in the file, and when a transaction rolls back the store drops this
whole cache (``Store._write``): it is rebuilt from the file on the next call. One writer per
file is the rule (``ens3.coordinator.store.database.exclusive_use``); a second process writing
the same file behind the store's back is not seen here.
"""

from __future__ import annotations

import heapq
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any


@dataclass(slots=True)
class OpenJob:
    id: int
    run_id: int
    generation: int | None
    number: int
    episode: int
    target: str
    purpose: str
    spec: dict[str, Any]  # the payload, decoded (for the lease book: steps, task)
    spec_json: str  # the payload as stored: spliced into lease replies as it is
    state: str  # 'pending' | 'leased'
    lease_owner: str | None = None


class OpenJobs:
    """The open jobs of the runs loaded so far (see the module doc)."""

    def __init__(self) -> None:
        self.jobs: dict[int, OpenJob] = {}
        self.loaded: set[int] = set()
        self.everything = False  # every run loaded (a lease for any run)
        self._pending: dict[tuple[int, str], list[int]] = {}  # heaps; stale ids skipped on pop
        self._pending_count: Counter[int] = Counter()
        self._open_selection: Counter[tuple[int, int | None]] = Counter()

    # ---- filling ------------------------------------------------------------------------------

    def add(self, job: OpenJob) -> None:
        """A job that is open in the file (loaded, or inserted by this transaction)."""
        self.jobs[job.id] = job
        if job.purpose == "selection":
            self._open_selection[job.run_id, job.generation] += 1
        if job.state == "pending":
            self._push(job)

    def _push(self, job: OpenJob) -> None:
        heapq.heappush(self._pending.setdefault((job.run_id, job.target), []), job.id)
        self._pending_count[job.run_id] += 1

    # ---- queries ------------------------------------------------------------------------------

    def pending(self, run_id: int) -> int:
        return self._pending_count[run_id]

    def generation_done(self, run_id: int, generation: int) -> bool:
        return self._open_selection[run_id, generation] == 0

    # ---- changes ------------------------------------------------------------------------------

    def take(self, run_id: int | None, targets: Iterable[str], n: int, owner: str) -> list[OpenJob]:
        """Up to ``n`` of the oldest pending jobs for ``targets`` (of one run, or of any),
        marked leased to ``owner``; oldest first."""
        heaps = [(key, h) for key, h in self._pending.items()
                 if key[1] in set(targets) and (run_id is None or key[0] == run_id)]
        taken: list[OpenJob] = []
        while len(taken) < n:
            live = [(h[0], h) for _, h in heaps if self._clean(h)]
            if not live:
                break
            _, heap = min(live, key=lambda x: x[0])
            job = self.jobs[heapq.heappop(heap)]
            job.state, job.lease_owner = "leased", owner
            self._pending_count[job.run_id] -= 1
            taken.append(job)
        return taken

    def _clean(self, heap: list[int]) -> bool:
        """Drop ids at the top of ``heap`` that are no longer pending; True if one is left."""
        while heap:
            job = self.jobs.get(heap[0])
            if job is not None and job.state == "pending":
                return True
            heapq.heappop(heap)
        return False

    def close(self, job_id: int) -> None:
        """The job is done or quarantined: no longer open."""
        job = self.jobs.pop(job_id, None)
        if job is None:
            return
        if job.state == "pending":
            self._pending_count[job.run_id] -= 1  # its heap entry goes stale
        if job.purpose == "selection":
            self._open_selection[job.run_id, job.generation] -= 1

    def reopen(self, job_id: int) -> None:
        """A leased job went back to pending (failed, released, expired)."""
        job = self.jobs.get(job_id)
        if job is not None and job.state == "leased":
            job.state, job.lease_owner = "pending", None
            self._push(job)
