"""Re-evaluate a run's stored episodes with today's loop and compare with what the DB recorded.

Every evaluation row's job payload (the full episode spec: genome, world, robot, task, seed,
steps) is run again through ``ens3.worker.job.run_jobs`` (lockstep batches of 64) and its
fitness, steps and bump compared with the stored ones. For a DB written before lockstep
batches this measures how far the new loop's numbers are from the old loop's.

    .venv/bin/python bench/reevaluate.py DB [--every N]
    .venv/bin/python bench/reevaluate.py --smoke   # a 1-generation inline run of a tiny experiment

The stored episodes are the baseline: a bit-identical count equal to the total is today's loop
reproducing them exactly.
"""

from __future__ import annotations

import argparse
import json
import sqlite3
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from ens3.common.messages import JobSpec
from ens3.worker.job import run_jobs

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "tests" / "integration" / "tiny.toml"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("db", nargs="?", help="a run's SQLite file (not with --smoke)")
    parser.add_argument("--every", type=int, default=1, help="only every N-th evaluation")
    parser.add_argument("--smoke", action="store_true",
                        help="a tiny size (seconds): re-run a fresh 1-generation tiny run")
    args = parser.parse_args()
    if args.smoke == (args.db is not None):
        parser.error("give a DB or --smoke")
    if not args.smoke:
        reevaluate(args.db, args.every)
        return
    with tempfile.TemporaryDirectory() as tmp:
        db = Path(tmp) / "smoke.sqlite"
        subprocess.run([sys.executable, "-m", "ens3", "run", str(TINY), "--inline",
                        "--generations", "1", "--db", str(db)],
                       check=True, capture_output=True, cwd=ROOT)
        reevaluate(str(db), args.every)


def reevaluate(db: str, every: int) -> None:
    """Re-run every ``every``-th stored episode of ``db``; print how far today's loop is."""
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    rows = con.execute("SELECT e.job_id, j.payload, e.fitness, e.steps, e.bumped FROM evaluations e "
                       "JOIN jobs j ON j.id = e.job_id ORDER BY e.job_id").fetchall()[:: every]
    specs = [(job_id, JobSpec.model_validate(json.loads(payload))) for job_id, payload, *_ in rows]
    results = []
    for i in range(0, len(specs), 64):
        results += run_jobs(specs[i:i + 64])
    old = np.array([r[2] for r in rows])
    new = np.array([r.fitness for r in results])
    delta = np.abs(new - old)
    same_steps = sum(r.steps == row[3] and r.bumped == bool(row[4]) for r, row in zip(results, rows, strict=True))
    rel = delta / np.maximum(np.abs(old), 1.0)
    print(f"{db}: {len(rows)} stored episodes re-run with the lockstep loop")
    print(f"  fitness bit-identical:        {int((delta == 0).sum()):6d}")
    print(f"  |Δ| ≤ 1e-9 · max(1, |F|):     {int((rel <= 1e-9).sum()):6d}")
    print(f"  |Δ| ≤ 1e-6 · max(1, |F|):     {int((rel <= 1e-6).sum()):6d}")
    print(f"  same steps and bump:          {same_steps:6d}")
    print(f"  median |Δ| {np.median(delta):.3g}, 99th percentile {np.percentile(delta, 99):.3g}, "
          f"max {delta.max():.3g} (fitness up to {np.abs(old).max():.0f})")


if __name__ == "__main__":
    main()
