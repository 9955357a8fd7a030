"""The runs of one ``coordinate`` call, taken in order by ``concurrent`` drivers: one run, or a
campaign's many (``campaign``) several at a time.

Why threads: each run's ``Coordinator`` already is a complete serving loop; the work between
zenoh messages is small, SQLite serialises the writers, and a run's lineage depends on its
seed only, never on which runs share the process. The pool knows nothing of what driving a run
means: it is handed ``drive(run_id, check)``, which must call ``check()`` often (each job tick)
so that a stop asked of the pool reaches it.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence

from ens3.coordinator.runs import RunRef

Drive = Callable[[int, Callable[[], None]], None]


class Stopped(Exception):
    """Raised by ``check()`` inside a run's serving loop when the pool's runs are to stop."""


class RunPool:
    """Takes ``runs`` in order (creating those given as functions when their turn comes, so ids
    follow the order runs start in) and drives each, ``concurrent`` at a time (this thread
    alone when 1, where Ctrl-C arrives)."""

    def __init__(self, runs: Sequence[RunRef], concurrent: int, drive: Drive):
        self.drive = drive
        self.todo, self.concurrent = iter(runs), max(1, min(concurrent, len(runs)))
        self.started: list[int] = []
        self.stopping = threading.Event()
        self._lock = threading.Lock()
        self._errors: list[BaseException] = []

    def check(self) -> None:
        """Stopped, if the pool's runs are asked to stop (Ctrl-C, another run failed)."""
        if self.stopping.is_set():
            raise Stopped

    def run(self, stop_s: float) -> None:
        """Drive every run; Ctrl-C stops them all (concurrent ones at their next check, waited
        for up to ``stop_s``) and propagates; the first run that fails stops the others."""
        if self.concurrent == 1:
            self._take()
            return
        threads = [threading.Thread(target=self._take, daemon=True, name=f"run-{i}")
                   for i in range(self.concurrent)]
        for t in threads:
            t.start()
        try:
            for t in threads:
                while t.is_alive():
                    t.join(0.2)
        except KeyboardInterrupt:
            self.stopping.set()
            deadline = time.monotonic() + stop_s
            for t in threads:
                t.join(max(0.0, deadline - time.monotonic()))
            raise
        if self._errors:
            raise self._errors[0]

    def _take(self) -> None:
        while not self.stopping.is_set():
            with self._lock:  # runs are created in the order they are taken
                ref = next(self.todo, None)
                if ref is None or self.stopping.is_set():
                    return
                run_id = ref if isinstance(ref, int) else ref()
                self.started.append(run_id)
            try:
                self.drive(run_id, self.check)
            except Stopped:
                return
            except BaseException as exc:  # a failing run stops the others, loudly
                if self.concurrent == 1:
                    raise
                self._errors.append(exc)
                self.stopping.set()
                return
