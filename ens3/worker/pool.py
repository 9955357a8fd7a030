"""Local sim workers: N spawned processes serving a coordinator on this host (``ens3 run``,
``ens3 worker -n N``)."""

from __future__ import annotations

import multiprocessing
import socket
import time
from pathlib import Path

from ens3.common.messages import DEFAULT_BATCH
from ens3.worker.sim_worker import WorkerSettings, worker_main

Process = multiprocessing.process.BaseProcess


def loopback_endpoint(port: int = 0) -> str:
    """A zenoh TCP endpoint on 127.0.0.1 at ``port`` (0: a free port, picked now)."""
    if not port:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = int(s.getsockname()[1])
    return f"tcp/127.0.0.1:{port}"


def spawn_workers(endpoints: list[str], zenoh_config: Path | None, n: int,
                  batch: int = DEFAULT_BATCH) -> list[Process]:
    """N worker processes; spawned, not forked: each opens its own zenoh session."""
    ctx = multiprocessing.get_context("spawn")
    procs: list[Process] = []
    config = str(zenoh_config) if zenoh_config else None
    for _ in range(n):
        settings = WorkerSettings(batch=batch)  # unnamed: each process names itself
        p = ctx.Process(target=worker_main, args=(endpoints, config, settings), daemon=True)
        p.start()
        procs.append(p)
    return procs


def stop_workers(procs: list[Process], grace_s: float = 10.0) -> None:
    """SIGTERM each (a worker ends after its episode and closes its session), then wait up to
    ``grace_s`` in all before killing what is left."""
    for p in procs:
        if p.is_alive():
            p.terminate()
    deadline = time.monotonic() + grace_s
    for p in procs:
        p.join(max(0.0, deadline - time.monotonic()))
        if p.is_alive():
            p.kill()
            p.join()
