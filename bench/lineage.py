"""Lineage query speed on a big DB: 1,000,000 individuals, one line of descent 10,000 deep.

    .venv/bin/python bench/lineage.py [--individuals 1000000] [--generations 10000] [--keep DIR]

Builds the file through the real schema (``alembic upgrade head`` via ``upgrade_db``) in a temp
dir, filling it with stdlib ``executemany`` in large transactions (minutes, not hours: the
coordinator's per-generation transactions are not what is measured here). Each generation has
``individuals / generations`` new members, each the child of a random member of the
generation before — so every individual of the last generation has an ancestry as deep as the
run, and individual ``k·N`` (the first of each generation) is the child of ``(k-1)·N``. Genomes
are realistic ens3.network/1 documents (8 inputs, 2 outputs, 0–3 hidden, 4–30 synapses).

Then it times, through the same library functions the CLI uses (median of several calls):
ancestry of the deepest individual (CTE alone, and with rows), descendants, the ``ens3 lineage``
query with fitness, and best-of-generation — and prints the DB bytes per individual. Baselines,
as ratios: the same ancestry walked one SELECT per step from Python, and the lineage-with-
fitness query after dropping the ``members (run_id, number)`` index of revision 0002 (on a
line 20 deep: without the index every step scans all members of the run).
"""

from __future__ import annotations

import argparse
import json
import sqlite3
import statistics
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import closing
from pathlib import Path
from typing import Any

import numpy as np

from ens3.coordinator.store import lineage
from ens3.coordinator.store.database import upgrade_db
from ens3.coordinator.store.sqlite import Store

RUN_ID = 1
BATCH_GENERATIONS = 200
SHALLOW = 20  # depth of the line timed without index 0002 (the deepest would take minutes)


def _genomes(rng: np.random.Generator, count: int) -> list[tuple[str, int, int]]:
    """``count`` genome templates as (compact JSON, hidden, synapses)."""
    out = []
    for _ in range(count):
        hidden = int(rng.integers(0, 4))
        ids = list(range(8, 10 + hidden))
        n_syn = int(rng.integers(4, 31))
        pairs = {(int(rng.integers(0, 10 + hidden)), int(rng.choice(ids))) for _ in range(n_syn)}
        doc = {"format": "ens3.network/1", "inputs": 8, "outputs": 2,
               "neurons": [{"id": i, "bias": 0.0} for i in ids],
               "synapses": [{"source": s, "target": t, "weight": round(float(rng.normal()), 6)}
                            for s, t in sorted(pairs)]}
        out.append((json.dumps(doc, separators=(",", ":")), hidden, len(pairs)))
    return out


def build(path: Path, individuals: int, generations: int, seed: int = 7) -> None:
    """The synthetic DB at ``path`` (see the module docstring)."""
    upgrade_db(path)
    rng = np.random.default_rng(seed)
    per_gen = individuals // generations
    templates = _genomes(rng, 256)
    with closing(sqlite3.connect(path, isolation_level=None)) as con:
        con.execute("PRAGMA journal_mode=WAL")
        con.execute("PRAGMA synchronous=OFF")  # a throwaway file: build speed, not durability
        con.execute("INSERT INTO runs (id, name, experiment, seed, status, code_version, "
                    "created_at, finished_at, params) VALUES (?, 'bench', '{}', 7, 'finished', "
                    "'bench', 0, 0, '{}')", (RUN_ID,))
        for start in range(0, generations, BATCH_GENERATIONS):
            stop = min(start + BATCH_GENERATIONS, generations)
            con.execute("BEGIN")
            _fill_generations(con, rng, templates, range(start, stop), per_gen)
            con.execute("COMMIT")
        con.execute("PRAGMA wal_checkpoint(TRUNCATE)")


def _fill_generations(
    con: sqlite3.Connection, rng: np.random.Generator, templates: list[tuple[str, int, int]],
    gens: range, per_gen: int,
) -> None:
    con.executemany(
        "INSERT INTO generations (run_id, generation, stage, world, stats, created_at, "
        "completed_at, timings) VALUES (?, ?, 0, 'simple', ?, 0, 1, '{}')",
        [(RUN_ID, g, json.dumps({"best": 1.0, "mean": 0.5, "size": per_gen})) for g in gens])
    con.executemany(
        "INSERT INTO individuals (run_id, number, genome, parent_number, birth_generation, "
        "mutations, hidden, synapses) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
        _individual_rows(rng, templates, gens, per_gen))
    fitness = rng.random(len(gens) * per_gen) * 100
    con.executemany(
        "INSERT INTO members (run_id, generation, number, fitness, role) VALUES (?, ?, ?, ?, ?)",
        ((RUN_ID, g, g * per_gen + j, float(fitness[(g - gens.start) * per_gen + j]),
          "initial" if g == 0 else "child") for g in gens for j in range(per_gen)))


def _individual_rows(
    rng: np.random.Generator, templates: list[tuple[str, int, int]], gens: range, per_gen: int
) -> Iterator[tuple[Any, ...]]:
    mutations = json.dumps(["+synapse 3->9 w=0.52", "w 0->8 -0.21", "w 9->9 +0.08"])
    for g in gens:
        parents = rng.integers(0, per_gen, per_gen)
        parents[0] = 0  # the line of descent: first of each generation, child of the first
        picks = rng.integers(0, len(templates), per_gen)
        for j in range(per_gen):
            doc, hidden, syn = templates[picks[j]]
            parent = None if g == 0 else (g - 1) * per_gen + int(parents[j])
            yield (RUN_ID, g * per_gen + j, doc, parent, g, "[]" if g == 0 else mutations,
                   hidden, syn)


def timed(fn: Callable[[], Any], repeat: int = 7) -> tuple[float, float, Any]:
    """(best, median) wall time in ms over ``repeat`` calls after one warm-up, and the result.

    The best of several is the figure to compare on a shared machine: other processes only
    ever add time."""
    result = fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        times.append((time.perf_counter() - t0) * 1000)
    return min(times), statistics.median(times), result


def python_walk(path: Path, number: int) -> int:
    """Baseline: the ancestry by one indexed SELECT per step from Python."""
    with closing(sqlite3.connect(f"file:{path}?mode=ro", uri=True)) as con:
        steps = 0
        current: int | None = number
        while current is not None:
            row = con.execute("SELECT parent_number FROM individuals WHERE run_id = ? AND "
                              "number = ?", (RUN_ID, current)).fetchone()
            current = row[0]
            steps += 1
    return steps


def _query(con: sqlite3.Connection, clause: Any, number: int) -> Callable[[], int]:
    """The bare CTE of ``clause`` on a read-only connection of its own (no store around it)."""
    def run() -> int:
        return len(con.execute(str(clause), {"run_id": RUN_ID, "number": number}).fetchall())
    return run


Row = tuple[str, float, float, str]


def measure(path: Path, individuals: int, generations: int) -> dict[str, float]:
    """Time every query; print a table; the best times by key."""
    per_gen = individuals // generations
    deepest, mid = (generations - 1) * per_gen, generations // 2
    sub = (generations - 50) * per_gen
    shallow = SHALLOW * per_gen  # without index 0002 each step scans the run's members
    rows: list[Row] = []

    def add(key: str, name: str, fn: Callable[[], Any], note: Callable[[Any], str],
            repeat: int = 7) -> None:
        best, median, result = timed(fn, repeat)
        rows.append((name, best, median, note(result)))
        figures[key] = best

    figures: dict[str, float] = {}
    with (Store.open(path, readonly=True) as store,
          closing(sqlite3.connect(f"file:{path}?mode=ro", uri=True)) as con):
        add("numbers", "ancestry: the line (WITH RECURSIVE, numbers)",
            _query(con, lineage._ANCESTRY, deepest), lambda n: f"{n} individuals")
        add("light", "ancestry: + parent, birth, mutations, size",
            _query(con, lineage._ANCESTRY_LIGHT, deepest), lambda n: f"{n} individuals")
        add("lineage", "ens3 lineage: + fitness in every generation",
            lambda: store.lineage(RUN_ID, deepest), lambda r: f"{len(r)} steps")
        add("shallow", f"ens3 lineage of {shallow} ({SHALLOW} deep)",
            lambda: store.lineage(RUN_ID, shallow), lambda r: f"{len(r)} steps")
        add("genomes", "store.ancestry: + genomes decoded",
            lambda: store.ancestry(RUN_ID, deepest), lambda r: f"{len(r)} individuals", 3)
        add("down", f"descendants of {sub} (50 generations up)",
            lambda: store.descendants(RUN_ID, sub), lambda r: f"{len(r)} individuals")
        add("best", f"best 5 of generation {mid}",
            lambda: store.ranked(RUN_ID, mid, 5),
            lambda r: f"best: {r[0].number}", 21)
        add("members", "baseline: whole generation, max in Python",
            lambda: max(store.members(RUN_ID, mid), key=lambda m: m.fitness or 0),
            lambda r: f"best: {r.number}", 21)
    add("walk", "baseline: the line, one SELECT per step", lambda: python_walk(path, deepest),
        lambda n: f"{n} individuals", 3)
    _drop_index(path)
    with Store.open(path, readonly=True) as store:
        add("unindexed", f"baseline: ens3 lineage of {shallow}, without index 0002",
            lambda: store.lineage(RUN_ID, shallow), lambda r: f"{len(r)} steps", 1)
    _report(path, individuals, rows, figures)
    return figures


def _drop_index(path: Path) -> None:
    with closing(sqlite3.connect(path)) as con:
        con.execute("DROP INDEX ix_members_run_number")


def _report(path: Path, individuals: int, rows: list[Row], f: dict[str, float]) -> None:
    size = path.stat().st_size
    print(f"DB: {size / 1e6:.0f} MB, {size / individuals:.0f} bytes per individual "
          f"({individuals} individuals)")
    print(f"  {'query':52s} {'best ms':>9s} {'median':>9s}")
    for name, best, median, note in rows:
        print(f"  {name:52s} {best:9.2f} {median:9.2f}  {note}")
    print(f"ratios: WITH RECURSIVE {f['walk'] / f['numbers']:.1f}x faster than the per-step "
          f"walk; index 0002 makes ens3 lineage {f['unindexed'] / f['shallow']:.0f}x faster; "
          f"best-of-generation query {f['members'] / f['best']:.0f}x faster than loading it")
    for key, goal, what in (("numbers", 50, "ancestry of the deepest"),
                            ("light", 50, "ancestry of the deepest, with its rows"),
                            ("best", 10, "best of a generation")):
        verdict = "met" if f[key] < goal else "MISSED"
        print(f"goal: {what} < {goal} ms: {verdict} ({f[key]:.1f} ms)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--individuals", type=int, default=1_000_000)
    ap.add_argument("--generations", type=int, default=10_000)
    ap.add_argument("--keep", type=Path, help="build in this directory and keep the file")
    ap.add_argument("--smoke", action="store_true",
                    help="a tiny size (seconds): 20,000 individuals over 200 generations")
    args = ap.parse_args()
    if args.smoke:
        args.individuals, args.generations = 20_000, 200
    with tempfile.TemporaryDirectory() as tmp:
        path = (args.keep or Path(tmp)) / "lineage-bench.sqlite"
        path.unlink(missing_ok=True)
        t0 = time.perf_counter()
        build(path, args.individuals, args.generations)
        print(f"built in {time.perf_counter() - t0:.1f} s: {path}")
        measure(path, args.individuals, args.generations)


if __name__ == "__main__":
    main()
