"""Store job-queue throughput: lease + submit_many of N jobs in batches (prints jobs/s).

    .venv/bin/python bench/store_queue.py [--jobs 10000] [--batch 32] [--payload-kb 3] [--smoke]

A real SQLite file in a temp dir with the store's production settings (WAL, synchronous=FULL,
BEGIN IMMEDIATE per call), so every lease and every submit batch is one fsync'd commit. Each
round is what the zenoh dispatcher does per worker request: touch_worker, lease, submit_many.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from ens3.coordinator.store.records import EvaluationResult, NewIndividual, NewJob, NewMember
from ens3.coordinator.store.sqlite import Store


def _fill(store: Store, jobs: int, payload_kb: int) -> int:
    run = store.create_run("bench", {}, 1, "bench", {})
    size = 100
    inds = [NewIndividual(i, {"n": i}, None, 0, [], 0, 0) for i in range(size)]
    payload = {"genome": {"pad": "x" * (payload_kb * 1024)}, "seed": 1}
    specs = [NewJob(run, 0, k % size, k // size, k, "sim", "selection", payload)
             for k in range(jobs)]
    store.start_generation(run, 0, 0, "w", inds, [NewMember(i.number, "initial") for i in inds],
                           specs)
    return run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=10_000)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--payload-kb", type=int, default=3)
    ap.add_argument("--smoke", action="store_true", help="a tiny size (seconds): 320 jobs")
    a = ap.parse_args()
    if a.smoke:
        a.jobs = 320
    with tempfile.TemporaryDirectory() as tmp, Store.open(Path(tmp) / "bench.db") as store:
        _fill(store, a.jobs, a.payload_kb)
        started, cpu, done = time.perf_counter(), time.process_time(), 0
        while True:
            store.touch_worker("w1", "sim", "bench", time.time())  # as the dispatcher does
            leased = store.lease("w1", {"sim"}, a.batch, 30.0, time.time())
            if not leased:
                break
            result = EvaluationResult(1.0, 2000, False, 0.5, "sim")
            store.submit_many([(j.id, "w1", result) for j in leased], time.time())
            done += len(leased)
        took, cpu = time.perf_counter() - started, time.process_time() - cpu
    print(f"lease+submit {done} jobs in batches of {a.batch} ({a.payload_kb} KB payload): "
          f"{took:.2f} s wall, {done / took:,.0f} jobs/s; {cpu:.2f} s CPU, {done / cpu:,.0f} jobs/CPU-s")


if __name__ == "__main__":
    main()
