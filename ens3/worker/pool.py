"""Local sim workers: N spawned processes serving a coordinator on this host (``ens3 run``,
``ens3 worker -n N``)."""

from __future__ import annotations

import multiprocessing
import random
import socket
import time
from pathlib import Path

from ens3.common.messages import DEFAULT_BATCH
from ens3.worker.sim_worker import WorkerSettings, worker_main

Process = multiprocessing.process.BaseProcess


EPHEMERAL = Path("/proc/sys/net/ipv4/ip_local_port_range")


def _ephemeral_range() -> tuple[int, int]:
    """The ports the kernel hands out for outgoing connections and binds to port 0."""
    try:
        low, high = (int(x) for x in EPHEMERAL.read_text().split())
        return low, high
    except (OSError, ValueError):
        return 32768, 60999  # Linux's default


def free_loopback_port(attempts: int = 100) -> int:
    """A port free on 127.0.0.1 now, picked at random *outside* the ephemeral range.

    The port is released before the zenoh session binds it. A port from bind(0) sits in the
    ephemeral range, where any outgoing connection or other bind(0) on the host may take it in
    that gap; outside it, only another listener asking for that very port can."""
    low, high = _ephemeral_range()
    spans = [span for span in ((10000, low), (high + 1, 65536)) if span[1] - span[0] >= 1000]
    rng = random.SystemRandom()
    for _ in range(attempts if spans else 0):
        port = rng.randrange(*rng.choice(spans))
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            return port
    with socket.socket() as s:  # no room outside the range: the kernel's pick
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def loopback_endpoint(port: int = 0) -> str:
    """A zenoh TCP endpoint on 127.0.0.1 at ``port`` (0: a free port, picked now)."""
    return f"tcp/127.0.0.1:{port or free_loopback_port()}"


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
