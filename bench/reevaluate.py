"""Re-evaluate a run's stored episodes with today's loop and compare with what the DB recorded.

Every evaluation row's job payload (the full episode spec: genome, world, robot, task, seed,
steps) is run again through ``ens3.worker.job.run_jobs`` (lockstep batches of 64) and its
fitness, steps and bump compared with the stored ones. For a DB written before lockstep
batches this measures how far the new loop's numbers are from the old loop's.

    .venv/bin/python bench/reevaluate.py DB [--every N]
"""

from __future__ import annotations

import argparse
import json
import sqlite3

import numpy as np

from ens3.common.messages import JobSpec
from ens3.worker.job import run_jobs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("db")
    parser.add_argument("--every", type=int, default=1, help="only every N-th evaluation")
    args = parser.parse_args()
    con = sqlite3.connect(f"file:{args.db}?mode=ro", uri=True)
    rows = con.execute("SELECT e.job_id, j.payload, e.fitness, e.steps, e.bumped FROM evaluations e "
                       "JOIN jobs j ON j.id = e.job_id ORDER BY e.job_id").fetchall()[:: args.every]
    specs = [(job_id, JobSpec.model_validate(json.loads(payload))) for job_id, payload, *_ in rows]
    results = []
    for i in range(0, len(specs), 64):
        results += run_jobs(specs[i:i + 64])
    old = np.array([r[2] for r in rows])
    new = np.array([r.fitness for r in results])
    delta = np.abs(new - old)
    same_steps = sum(r.steps == row[3] and r.bumped == bool(row[4]) for r, row in zip(results, rows, strict=True))
    rel = delta / np.maximum(np.abs(old), 1.0)
    print(f"{args.db}: {len(rows)} stored episodes re-run with the lockstep loop")
    print(f"  fitness bit-identical:        {int((delta == 0).sum()):6d}")
    print(f"  |Δ| ≤ 1e-9 · max(1, |F|):     {int((rel <= 1e-9).sum()):6d}")
    print(f"  |Δ| ≤ 1e-6 · max(1, |F|):     {int((rel <= 1e-6).sum()):6d}")
    print(f"  same steps and bump:          {same_steps:6d}")
    print(f"  median |Δ| {np.median(delta):.3g}, 99th percentile {np.percentile(delta, 99):.3g}, "
          f"max {delta.max():.3g} (fitness up to {np.abs(old).max():.0f})")


if __name__ == "__main__":
    main()
