"""docs/schema.md stays true: its sqlite3 queries run on a DB the store wrote, with the results
the page shows.

``build_example_db`` is also how the page's example output was made:
    .venv/bin/python -c "from tests.coordinator.test_schema_doc import build_example_db as b; \
b('/tmp/example.db')"
    sqlite3 -header -column /tmp/example.db < query.sql
"""

from __future__ import annotations

import re
import sqlite3
from contextlib import closing
from pathlib import Path

import pytest

from ens3.coordinator.store.records import (
    EvaluationResult,
    FinishedGeneration,
    NewIndividual,
    NewJob,
    NewMember,
)
from ens3.coordinator.store.sqlite import Store

DOC = Path(__file__).resolve().parents[3] / "docs" / "schema.md"
EPISODES = 2
T0 = 1_780_000_000.0  # the example's clock for job events (2026-05-28)
# generation → [(number, parent, role)]; children are new individuals born in that generation
ROSTERS = {
    0: [(0, None, "initial"), (1, None, "initial"), (2, None, "initial"), (3, None, "initial")],
    1: [(3, None, "elite"), (1, None, "survivor"), (4, 3, "child"), (5, 3, "child"),
        (6, 1, "child")],
    2: [(6, None, "elite"), (5, None, "survivor"), (7, 6, "child"), (8, 5, "child"),
        (9, 6, "child")],
}

WORKERS = [("sim-a", "sim", "lab-pc-1"), ("sim-b", "sim", "lab-pc-2"),
           ("khepera-1", "robot", "robot-bench")]


def _fitness(number: int, episode: int) -> float:
    """A made-up episode fitness: later individuals are better, episode 1 a bit worse."""
    return round(10.0 + 2.5 * number - 1.25 * episode + (number % 3), 2)


def _individual(number: int, parent: int | None, generation: int) -> NewIndividual:
    mutations = [] if parent is None else ["perturb_weight", "insert_synapse"][: 1 + number % 2]
    genome = {"format": "ens3.network/1", "inputs": 8, "outputs": 2,
              "neurons": [{"id": 8, "bias": 0.0}, {"id": 9, "bias": 0.0}], "synapses": []}
    return NewIndividual(number, genome, parent, generation, mutations, number % 2, number)


def _evaluate(store: Store, run: int, generation: int) -> dict[int, float]:
    """Lease and submit every job of the generation; the members' mean fitness."""
    totals: dict[int, list[float]] = {}
    while jobs := store.lease("sim-a" if generation % 2 else "sim-b", {"sim"}, 4, 30.0,
                              now=T0 + 60 * generation + 1, run_id=run):
        items = []
        for job in jobs:
            number, episode = job.payload["number"], job.payload["episode"]
            f = _fitness(number, episode)
            totals.setdefault(number, []).append(f)
            items.append((job.id, "sim-a" if job.id % 2 else "sim-b",
                          EvaluationResult(f, 2000 - 100 * episode, episode == 1, 1.5, "sim")))
        store.submit_many(items, now=T0 + 60 * generation + 2)
    return {n: sum(v) / len(v) for n, v in totals.items()}


def build_example_db(path: str | Path) -> Path:
    """Three generations of a small run, each closed by the next, plus two transfer tests
    on a robot (one quarantined after a serial error, one pending)."""
    path = Path(path)
    with Store.open(path) as store:
        run = store.create_run("example", {"name": "example"}, 7, "0.1.0",
                               {"selection": {"size": 4}})
        for worker, kind, host in WORKERS:
            store.touch_worker(worker, kind, host, now=T0)
        finish = None
        for g, roster in ROSTERS.items():
            new = [_individual(n, p, g) for n, p, role in roster if role in ("initial", "child")]
            members = [NewMember(n, role) for n, _, role in roster]
            jobs = [NewJob(run, g, n, e, 100 * n + e, "sim", "selection",
                           {"number": n, "episode": e})
                    for n, _, _ in roster for e in range(EPISODES)]
            store.start_generation(run, g, 0, "open_arena", new, members, jobs, finish)
            fitness = _evaluate(store, run, g)
            stats = {"best": max(fitness.values()), "size": len(roster),
                     "best_individual": max(fitness, key=lambda n: fitness[n])}
            finish = FinishedGeneration(g, stats, fitness, {"evaluate_s": 1.0})
        assert finish is not None
        store.finish_generation(run, finish.index, finish.stats, finish.fitness, finish.timings)
        store.set_params(run, {"selection": {"size": 5}}, [("selection.size", 4, 5)], 2)
        transfer = [NewJob(run, None, 9, e, e, "robot", "transfer", {"number": 9})
                    for e in range(2)]
        first, _ = store.create_jobs(transfer)
        store.lease("khepera-1", {"robot"}, 1, 600.0, now=T0 + 300, run_id=run)
        store.fail(first, "khepera-1", "serial timeout on /dev/ttyUSB0", T0 + 301, max_attempts=1)
        store.set_run_status(run, "finished")
    return path


def doc_queries() -> list[tuple[str, str]]:
    """(name, sql) of every ```sql block in docs/schema.md whose first line is `-- name`."""
    blocks = re.findall(r"```sql\n(.*?)```", DOC.read_text(), flags=re.S)
    return [(b.splitlines()[0].removeprefix("--").strip(), b) for b in blocks
            if b.startswith("--")]


@pytest.fixture(scope="module")
def example(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_example_db(tmp_path_factory.mktemp("doc") / "example.db")


def _run(db: Path, sql: str) -> list[tuple[object, ...]]:
    with closing(sqlite3.connect(db)) as conn:
        return conn.execute(sql).fetchall()


def test_the_doc_has_the_promised_queries() -> None:
    """The page shows the five promised queries (and they have names the tests can find)."""
    names = {name for name, _ in doc_queries()}
    assert {"best of each generation", "ancestry", "descendants", "fitness per episode",
            "jobs by state"} <= names


@pytest.mark.parametrize("name,sql", doc_queries(), ids=[n for n, _ in doc_queries()])
def test_every_doc_query_runs(example: Path, name: str, sql: str) -> None:
    """Each documented query runs on a store-written DB and returns rows."""
    assert _run(example, sql), name


def test_doc_query_results(example: Path) -> None:
    """The lineage and ranking queries give the answers the example run implies."""
    q = dict(doc_queries())
    best = _run(example, q["best of each generation"])
    assert [(g, n) for g, n, *_ in best] == [(0, 3), (1, 6), (2, 9)]
    assert [row[1] for row in _run(example, q["ancestry"])] == [9, 6, 1]
    assert sorted(row[0] for row in _run(example, q["descendants"])) == [4, 5, 8]
    states = {(g, p, s): n for g, p, s, n, _ in _run(example, q["jobs by state"])}
    assert states[(None, "transfer", "pending")] == 1
    assert states[(2, "selection", "done")] == 10
