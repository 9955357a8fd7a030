"""What SQLite itself costs per evaluation: the store's own lease and submit statements, row by
row, beside a baseline in the same run (docs/scale.md, *The floor of one row per job*).

On a copy of a real store file (the schema, indexes and pragmas of ``ens3.coordinator.store``)
filled with ``--jobs`` no-op jobs, each statement runs over every job in batches of 64, one
transaction (one commit) per batch, as a burst of the dispatcher would:

* baseline: an UPDATE of one unindexed column by primary key (what a row write costs when no
  index follows it);
* the lease (``jobqueue._LEASE``: state, owner, deadline, attempts; RETURNING the payload and
  what the lease book reads of it), the mark-done of a result (``jobqueue._MARK_DONE``) and the
  evaluation row (``jobqueue._INSERT_EVALUATION``);

with ``synchronous=FULL`` (the store's: every commit is on disk) and ``OFF`` (no fsync), so the
share of the fsync shows. The floor is the three together: what one evaluation costs SQLite
before any Python, and the rate that one fully busy core could reach at best.

    python bench/store_rows.py [--jobs 20000] [--smoke]
"""

from __future__ import annotations

import argparse
import shutil
import sqlite3
import tempfile
import time
from collections.abc import Callable
from contextlib import closing
from pathlib import Path

from dispatch import fill  # the dispatch bench's own no-op jobs (bench/ is on sys.path)

from ens3.coordinator.store import jobqueue
from ens3.coordinator.store.sqlite import Store

BATCH = 64

Statement = Callable[[sqlite3.Connection, list[int], int], object]


def _baseline(db: sqlite3.Connection, ids: list[int], run: int) -> object:
    return db.executemany("UPDATE jobs SET last_error = ? WHERE id = ?", [("x", j) for j in ids])


def _lease(db: sqlite3.Connection, ids: list[int], run: int) -> object:
    sql = jobqueue._LEASE.format(marks=", ".join("?" * len(ids)))
    return db.execute(sql, ("w", 1e12, *ids)).fetchall()


def _done(db: sqlite3.Connection, ids: list[int], run: int) -> object:
    return db.executemany(jobqueue._MARK_DONE, [(1.0, "w", j) for j in ids])


def _evaluation(db: sqlite3.Connection, ids: list[int], run: int) -> object:
    rows = [(j, run, 0, j // 100, j % 100, 1.0, 1, False, "w", "sim", 0.0, 1.0) for j in ids]
    return db.executemany(jobqueue._INSERT_EVALUATION, rows)


STATEMENTS: dict[str, Statement] = {
    "baseline: one unindexed column": _baseline,
    "lease (UPDATE … RETURNING)": _lease,
    "result: mark the job done": _done,
    "result: insert the evaluation": _evaluation,
}


def per_row(db: sqlite3.Connection, ids: list[int], run: int, statement: Statement) -> float:
    """µs per row of ``statement`` over ``ids``, a transaction per batch."""
    t = time.perf_counter()
    for k in range(0, len(ids), BATCH):
        db.execute("BEGIN IMMEDIATE")
        statement(db, ids[k:k + BATCH], run)
        db.execute("COMMIT")
    return 1e6 * (time.perf_counter() - t) / len(ids)


def measure(template: Path, synchronous: str) -> dict[str, float]:
    """Every statement in order on a fresh copy of the filled file (a job is leased, then done,
    then gets its evaluation, as in a run)."""
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "rows.sqlite"
        shutil.copy(template, path)
        with closing(sqlite3.connect(path, isolation_level=None)) as db:
            db.execute("PRAGMA journal_mode=WAL")
            db.execute(f"PRAGMA synchronous={synchronous}")
            db.execute("PRAGMA foreign_keys=ON")
            run = db.execute("SELECT id FROM runs").fetchone()[0]
            ids = [i for (i,) in db.execute("SELECT id FROM jobs ORDER BY id")]
            return {name: per_row(db, ids, run, st) for name, st in STATEMENTS.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=20_000)
    ap.add_argument("--smoke", action="store_true", help="tiny: 640 jobs")
    a = ap.parse_args()
    if a.smoke:
        a.jobs = 640
    if not BATCH <= a.jobs <= 1_000_000:
        ap.error(f"--jobs must be {BATCH} to 1000000")
    with tempfile.TemporaryDirectory() as d:
        template = Path(d) / "template.sqlite"
        with Store.open(template) as store:
            fill(store, store.create_run("rows", {}, 1, "bench", {}), a.jobs)
        full, off = measure(template, "FULL"), measure(template, "OFF")
    base = full["baseline: one unindexed column"]
    print(f"{a.jobs} jobs, batches of {BATCH}, a commit per batch; µs per row "
          "(synchronous=FULL, the store's / OFF, no fsync)")
    for name in STATEMENTS:
        print(f"  {name:34s} {full[name]:7.1f} / {off[name]:6.1f}   {full[name] / base:5.2f}x "
              "the baseline")
    for how, t in (("a commit per 64 jobs", full), ("no fsync: the rows alone", off)):
        floor = sum(t[n] for n in list(STATEMENTS)[1:])
        print(f"  one evaluation (lease + done + evaluation), {how}: {floor:.1f} µs of SQLite, "
              f"{floor / t['baseline: one unindexed column']:.1f}x the baseline: at most "
              f"{1e6 / floor:,.0f} evaluations/s on a core doing nothing else")


if __name__ == "__main__":
    main()
