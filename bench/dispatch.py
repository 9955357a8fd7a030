"""Dispatch benchmark: coordinator + zenoh + SQLite end to end, and the scaling of a real run.

1. No-op throughput: K worker processes that return a result at once, against the real
   dispatcher and store (evaluations/s). Baseline in the same run: the store alone, leasing and
   submitting in one process with no transport — the ratio is what zenoh and the processes cost.
2. Scaling: the default run (experiments/obstacle_avoidance.toml, 6 generations) with 1 and with
   2 workers; efficiency = T1 / (2 · T2) from the generations' evaluation times (generation 0
   excluded: it includes worker start-up).

    python bench/dispatch.py [--jobs 20000] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import sqlite3
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from contextlib import closing
from pathlib import Path

from ens3.common.messages import LeasedJob, Result
from ens3.common.network import Genome
from ens3.coordinator.dispatch.dispatcher import DispatchSettings, ZenohDispatcher
from ens3.coordinator.store.records import EvaluationResult, NewIndividual, NewJob, NewMember
from ens3.coordinator.store.sqlite import Store

ROOT = Path(__file__).resolve().parents[1]


def noop(job: LeasedJob) -> Result:
    return Result(job_id=job.job_id, fitness=1.0, steps=1)


def fill(store: Store, run_id: int, n_jobs: int, per_individual: int = 100) -> int:
    genome = Genome.empty(8, 2).model_dump()
    payload = {"genome": genome, "world": {"name": "x"}, "robot": {}, "task": {}, "seed": 0,
               "steps": 1, "start": None, "trace": False}
    n_ind = max(1, n_jobs // per_individual)
    inds = [NewIndividual(i, genome, None, 0, [], 0, 0) for i in range(n_ind)]
    jobs = [NewJob(run_id, 0, i, e, 0, "sim", "selection", payload)
            for i in range(n_ind) for e in range(per_individual)]
    store.start_generation(run_id, 0, 0, "x", inds, [NewMember(i, "initial") for i in range(n_ind)],
                           jobs)
    return len(jobs)


def store_only(n_jobs: int, batch: int) -> float:
    with tempfile.TemporaryDirectory() as d, Store.open(Path(d) / "b.sqlite") as store:
        n = fill(store, store.create_run("bench", {}, 1, "bench", {}), n_jobs)
        t = time.perf_counter()
        while jobs := store.lease("w", {"sim"}, batch, 60.0, time.time()):
            store.submit_many([(j.id, "w", EvaluationResult(1.0, 1, False, 0.0)) for j in jobs],
                              time.time())
        return n / (time.perf_counter() - t)


def end_to_end(n_jobs: int, workers: int, batch: int) -> float:
    from ens3.deployment.zenoh_config import make_config, open_session
    from ens3.worker.pool import loopback_endpoint, stop_workers
    from ens3.worker.sim_worker import WorkerSettings, worker_main

    endpoint = loopback_endpoint()
    with tempfile.TemporaryDirectory() as d, Store.open(Path(d) / "b.sqlite") as store:
        session = open_session(make_config(listen=[endpoint]))
        ctx = multiprocessing.get_context("spawn")
        procs = [ctx.Process(target=worker_main, args=([endpoint], None,
                                                        WorkerSettings(batch=batch), noop))
                 for _ in range(workers)]
        run_id = store.create_run("bench", {}, 1, "bench", {})
        # the workers' results are made up (noop): nothing to verify, only the transport timed
        settings = DispatchSettings(verify=False)
        with ZenohDispatcher(session, store, run_id, "bench", settings) as dispatcher:
            for p in procs:
                p.start()
            while len(dispatcher.workers) < workers:  # all connected before the clock starts
                dispatcher.serve(0.1)
            n = fill(store, run_id, n_jobs)
            t = time.perf_counter()
            dispatcher.wait(run_id, 0)
            rate = n / (time.perf_counter() - t)
        stop_workers(procs)
        session.close()
        return rate


def scaling() -> tuple[float, float]:
    exp = ROOT / "experiments" / "obstacle_avoidance.toml"  # the default run, first 6 generations
    times = []
    for n in (1, 2):
        with tempfile.TemporaryDirectory() as d:
            db = Path(d) / "s.sqlite"
            subprocess.run([sys.executable, "-m", "ens3", "run", str(exp), "--workers", str(n),
                            "--db", str(db), "--generations", "6"], check=True, capture_output=True, cwd=ROOT)
            with closing(sqlite3.connect(db)) as con:
                rows = con.execute("SELECT timings FROM generations WHERE generation BETWEEN 1 "
                                   "AND 5").fetchall()
            times.append(sum(json.loads(t)["evaluate_s"] for (t,) in rows))
    return times[0], times[1]


def _episodes(k: int) -> float:
    """Steps/s of 8 simulator episodes in this process: the bare work of a worker."""
    from ens3.common.robot import RobotConfig
    from ens3.common.task import TaskConfig
    from ens3.common.world import load_world
    from ens3.worker.evaluate import evaluate_episode

    genome = Genome.model_validate_json((ROOT / "experiments" / "braitenberg.json").read_text())
    world, robot, task = load_world("challenging"), RobotConfig(), TaskConfig()
    t, steps = time.perf_counter(), 0
    for s in range(8):
        steps += evaluate_episode(genome, world, robot, task, 100 * k + s).steps
    return steps / (time.perf_counter() - t)


def hardware_scaling() -> float:
    """The same simulator work in 1 and in 2 bare processes, no coordinator: what 2 cores give."""
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(2, mp_context=ctx) as pool:
        list(pool.map(_episodes, [0, 1]))  # warm up both processes
        one = next(iter(pool.map(_episodes, [0])))
        two = sum(pool.map(_episodes, [0, 1]))
    return two / (2 * one)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=20_000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--no-scaling", action="store_true")
    a = ap.parse_args()
    base = store_only(a.jobs, a.batch)
    e2e = end_to_end(a.jobs, a.workers, a.batch)
    print(f"no-op evaluations/s, store alone (baseline): {base:10.0f}")
    print(f"no-op evaluations/s, zenoh + {a.workers} workers:      {e2e:10.0f}"
          f"   ratio {e2e / base:.2f} of the store alone")
    if not a.no_scaling:
        hw = hardware_scaling()
        t1, t2 = scaling()
        print(f"bare simulator in 2 processes (baseline): scaling efficiency {hw:.0%}")
        print(f"real run, evaluation time of gens 1-5: 1 worker {t1:.2f} s, 2 workers {t2:.2f} s"
              f"   scaling efficiency {t1 / (2 * t2):.0%}, {t1 / (2 * t2) / hw:.2f} of the baseline")


if __name__ == "__main__":
    main()
