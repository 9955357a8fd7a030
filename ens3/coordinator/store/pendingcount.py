"""Pending jobs per run, kept by the writing store, so that a lease needs no COUNT (docs/design.md §6).

The dispatcher asks how many jobs of its run are pending on every lease (the fair share) and
twice a second (the announcement). A COUNT scans the pending jobs' index: milliseconds at tens
of thousands of jobs, the largest single cost of a lease. The store knows every change it makes:
a lease takes jobs off, an accepted late result takes one off; new jobs, and whatever puts jobs
back (a release, a reap, a failure, a discard), make the count unknown until it is counted
again. A count made inside a transaction that then rolls back is forgotten with the rest, and
an epoch keeps a COUNT that raced a forget from being kept.
"""

from __future__ import annotations

import threading
from collections.abc import Callable


class PendingCounts:
    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._counts: dict[int, int] = {}
        self._epoch = 0

    def get(self, run_id: int, count: Callable[[], int]) -> int:
        """The run's pending jobs: kept, or ``count()`` (then kept, unless forgotten since)."""
        with self._lock:
            if run_id in self._counts:
                return self._counts[run_id]
            epoch = self._epoch
        n = count()
        with self._lock:
            if self._epoch == epoch:
                self._counts[run_id] = n
        return n

    def take(self, run_id: int, n: int) -> None:
        """``n`` pending jobs of the run are pending no more."""
        with self._lock:
            if run_id in self._counts:
                self._counts[run_id] -= n

    def forget(self, run_id: int | None = None) -> None:
        """The run's count (every count, for None) is unknown until counted again."""
        with self._lock:
            self._epoch += 1
            if run_id is None:
                self._counts.clear()
            else:
                self._counts.pop(run_id, None)
