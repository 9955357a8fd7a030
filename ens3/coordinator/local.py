"""The worker's part a coordinator process runs itself, bound here for the rooms below.

Orchestration is the one room that may reach into the worker, and only for these two entry
points (docs/design.md §1, tests/test_imports.py): the evaluator of inline runs
(``worker.job.run_jobs``) and local worker processes (``worker.pool``). Dispatch takes them as
arguments (``dispatch.transport.LocalWork``). Both load lazily: the simulator compiles its
kernels on first use, and a zenoh run without local workers never needs it here.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ens3.common.messages import JobSpec, Result
from ens3.coordinator.dispatch.transport import LocalWork


def run_jobs(jobs: Sequence[tuple[int, JobSpec]]) -> list[Result]:
    """``ens3.worker.job.run_jobs``: job specs in, results out, in lockstep batches."""
    from ens3.worker.job import run_jobs as run

    return run(jobs)


def spawn_workers(endpoints: list[str], zenoh_config: Path | None, n: int, batch: int) -> Any:
    """``ens3.worker.pool.spawn_workers``: ``n`` local sim worker processes."""
    from ens3.worker.pool import spawn_workers as spawn

    return spawn(endpoints, zenoh_config, n, batch)


def stop_workers(procs: Any, grace_s: float) -> None:
    """``ens3.worker.pool.stop_workers``."""
    from ens3.worker.pool import stop_workers as stop

    stop(procs, grace_s)


LOCAL_WORK = LocalWork(run_jobs, spawn_workers, stop_workers)
