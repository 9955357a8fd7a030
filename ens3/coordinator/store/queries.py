"""The store's read model: the read-side SQL behind ``ens3 runs``, ``best``, ``plot run``,
``transfer-report``, ``ens3 compare`` and the workbench's pages (docs/design.md §6).

Each function runs inside a read transaction the store opened (a ``Session``) and returns plain
records or rows. ``ens3.coordinator.store.sqlite.Store`` exposes the common ones as methods
(``run_summaries``, ``ranked``, ``last_completed``, ``history``, ``transfer_counts``) and any of
them through ``Store.read(query, *args)``; nothing outside the store opens a session on its
engine or writes SQL. The workbench's statements are sized for a 1,000,000-individual file:
each reads through an index, and none loads a whole run's members or genomes.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

from sqlalchemy import text
from sqlalchemy.orm import Session


@dataclass(frozen=True)
class RunSummary:
    """One line of ``ens3 runs``."""

    id: int
    name: str
    seed: int
    status: str
    generations: int  # generations created
    completed: int  # of those, completed (all evaluations in, fitness written)
    best: float | None  # best total fitness of any completed generation
    created_at: float


@dataclass(frozen=True)
class Ranked:
    """A member of one generation with its fitness there (``ens3 best``)."""

    number: int
    fitness: float
    role: str
    hidden: int
    synapses: int
    parent_number: int | None
    birth_generation: int


@dataclass(frozen=True)
class GenerationPoint:
    """One completed generation for ``ens3 plot run``: its stage and ``stats`` (see
    ``coordinator.evolution.generation_stats``: best, mean, best_hidden, mean_synapses, …)."""

    generation: int
    stage: int
    world: str
    stats: dict[str, Any]


@dataclass(frozen=True)
class TransferCount:
    """One individual's accepted episodes on one target (``sim`` or ``robot``), aggregated."""

    number: int
    target: str
    episodes: int
    fitness: float
    steps: float
    bumps: int


_RUNS = text("""
    SELECT r.id, r.name, r.seed, r.status, r.created_at,
           COUNT(g.id) AS generations, COUNT(g.completed_at) AS completed,
           MAX(json_extract(g.stats, '$.best')) AS best
      FROM runs r LEFT JOIN generations g ON g.run_id = r.id
     GROUP BY r.id ORDER BY r.id""")

_BEST = text("""
    SELECT m.number, m.fitness, m.role, i.hidden, i.synapses, i.parent_number,
           i.birth_generation
      FROM members m JOIN individuals i ON i.run_id = m.run_id AND i.number = m.number
     WHERE m.run_id = :run_id AND m.generation = :generation AND m.fitness IS NOT NULL
     ORDER BY m.fitness DESC, m.number LIMIT :top""")

_BEST_EVER = text("""
    SELECT generation, number FROM members WHERE run_id = :run_id AND fitness IS NOT NULL
     ORDER BY fitness DESC, generation LIMIT 1""")

_LAST_COMPLETED = text("""
    SELECT MAX(generation) FROM generations
     WHERE run_id = :run_id AND completed_at IS NOT NULL""")

_HISTORY = text("""
    SELECT generation, stage, world, stats FROM generations
     WHERE run_id = :run_id AND completed_at IS NOT NULL ORDER BY generation""")

_REPORT = text("""
    SELECT e.number AS number, e.target AS target, count(*) AS episodes,
           avg(e.fitness) AS fitness, avg(e.steps) AS steps, sum(e.bumped) AS bumps
      FROM evaluations e JOIN jobs j ON j.id = e.job_id
     WHERE e.run_id = :run_id AND j.purpose != 'champion'  -- validation episodes score 0/1
       AND e.number IN (SELECT number FROM evaluations WHERE run_id = :run_id AND target = 'robot')
     GROUP BY e.number, e.target
     ORDER BY e.number, e.target""")


def run_summaries(s: Session) -> list[RunSummary]:
    """Every run in the file, oldest first, with its progress and best fitness."""
    return [RunSummary(**r) for r in s.execute(_RUNS).mappings()]


def last_completed(s: Session, run_id: int) -> int | None:
    """The newest generation of the run whose fitness is all in, or None."""
    found = s.execute(_LAST_COMPLETED, {"run_id": run_id}).scalar()
    return None if found is None else int(found)


def ranked(s: Session, run_id: int, generation: int, top: int) -> list[Ranked]:
    """The ``top`` fittest members of a generation, best first (ties: lower number first)."""
    params = {"run_id": run_id, "generation": generation, "top": top}
    return [Ranked(**r) for r in s.execute(_BEST, params).mappings()]


def best_member(s: Session, run_id: int) -> tuple[int, int] | None:
    """(generation, number) of the highest total fitness recorded in the run (earliest first)."""
    top = s.execute(_BEST_EVER, {"run_id": run_id}).first()
    return None if top is None else (int(top[0]), int(top[1]))


def history(s: Session, run_id: int) -> list[GenerationPoint]:
    """Every completed generation of the run, in order, with its statistics."""
    rows = s.execute(_HISTORY, {"run_id": run_id})
    return [GenerationPoint(int(g), int(st), str(w), _decode(stats)) for g, st, w, stats in rows]


def transfer_counts(s: Session, run_id: int) -> list[TransferCount]:
    """Per individual ever tested on the robot: its sim and its robot episodes, aggregated."""
    rows = s.execute(_REPORT, {"run_id": run_id}).mappings()
    return [TransferCount(r["number"], r["target"], int(r["episodes"]), float(r["fitness"]),
                          float(r["steps"]), int(r["bumps"])) for r in rows]


# ---- ens3 compare -------------------------------------------------------------------------------

_SELECTION_COUNTS = text("""
    SELECT e.generation, count(*) FROM evaluations e JOIN jobs j ON j.id = e.job_id
     WHERE e.run_id = :run_id AND j.purpose = 'selection' GROUP BY e.generation""")


def selection_counts(s: Session, run_id: int) -> dict[int, int]:
    """Selection evaluations stored per generation of the run (the budget ``ens3 compare``
    counts)."""
    return {int(g): int(n) for g, n in s.execute(_SELECTION_COUNTS, {"run_id": run_id})}


# ---- the workbench's pages -----------------------------------------------------------------------

# A curve point: generation, stage, best, mean, best hidden, best synapses, mean hidden, mean
# synapses, population size. json_extract in SQL: 10,000 generations decode in C, not Python.
CURVE_FIELDS = ["generation", "stage", "best", "mean", "best_hidden", "best_synapses",
                "mean_hidden", "mean_synapses", "size"]
_CURVE = text("""
    SELECT generation, stage, json_extract(stats, '$.best'), json_extract(stats, '$.mean'),
           json_extract(stats, '$.best_hidden'), json_extract(stats, '$.best_synapses'),
           json_extract(stats, '$.mean_hidden'), json_extract(stats, '$.mean_synapses'),
           json_extract(stats, '$.size')
      FROM generations
     WHERE run_id = :run_id AND completed_at IS NOT NULL AND generation > :after
     ORDER BY generation""")

_NEWEST_GENERATION = text("""
    SELECT generation, stage, world, completed_at IS NOT NULL FROM generations
     WHERE run_id = :run_id ORDER BY generation DESC LIMIT 1""")

# Stage changes: the generations whose stage differs from the one before (and the first).
_STAGES = text("""
    SELECT generation, stage, world FROM (
        SELECT generation, stage, world, LAG(stage) OVER (ORDER BY generation) AS before
          FROM generations WHERE run_id = :run_id)
     WHERE before IS NULL OR before != stage ORDER BY generation""")

_POPULATION = text("""
    SELECT m.number, m.fitness, m.role, i.hidden, i.synapses, i.parent_number,
           i.birth_generation
      FROM members m JOIN individuals i ON i.run_id = m.run_id AND i.number = m.number
     WHERE m.run_id = :run_id AND m.generation = :generation
     ORDER BY m.fitness IS NULL, m.fitness DESC, m.number""")

_RUN_VERSION = text("""
    SELECT (SELECT COUNT(*) FROM param_changes WHERE run_id = :run_id),
           (SELECT status FROM runs WHERE id = :run_id)""")

_TRACES = text("""
    SELECT t.job_id, t.number, json_extract(t.data, '$.steps'), e.fitness, e.bumped, e.target
      FROM traces t LEFT JOIN evaluations e ON e.job_id = t.job_id
     WHERE t.run_id = :run_id ORDER BY t.job_id""")

# An individual's nearest ``:limit`` ancestors (itself first) with the generations they lived
# and their best fitness; ``lineage.lineage`` walks the whole line, which on a run 10,000
# generations deep costs a second or more — a page shows the near end (`ens3 lineage` all).
_ANCESTRY = text("""
    WITH RECURSIVE line(depth, number, parent_number, birth_generation, mutations, hidden,
                        synapses) AS (
        SELECT 0, number, parent_number, birth_generation, mutations, hidden, synapses
          FROM individuals WHERE run_id = :run_id AND number = :number
        UNION ALL
        SELECT line.depth + 1, i.number, i.parent_number, i.birth_generation, i.mutations,
               i.hidden, i.synapses
          FROM line JOIN individuals i ON i.run_id = :run_id AND i.number = line.parent_number
         WHERE line.depth + 1 < :limit)
    SELECT line.number, line.parent_number, line.birth_generation, line.mutations, line.hidden,
           line.synapses, MIN(m.generation), MAX(m.generation), MAX(m.fitness)
      FROM line LEFT JOIN members m ON m.run_id = :run_id AND m.number = line.number
     GROUP BY line.depth ORDER BY line.depth""")
ANCESTRY_FIELDS = ["number", "parent_number", "birth_generation", "mutations", "hidden",
                   "synapses", "first_generation", "last_generation", "best_fitness"]

_JOB_WORLD = text("SELECT run_id, number, json_extract(payload, '$.world') FROM jobs WHERE id = :id")
_EVALUATION = text("SELECT fitness, steps, bumped, target FROM evaluations WHERE job_id = :id")


Row = tuple[Any, ...]


def _row(found: Any) -> Row | None:
    return None if found is None else tuple(found)


def newest_generation(s: Session, run_id: int) -> Row | None:
    """(generation, stage, world, completed?) of the run's newest generation, or None."""
    return _row(s.execute(_NEWEST_GENERATION, {"run_id": run_id}).first())


def run_version(s: Session, run_id: int) -> tuple[Row | None, int, str | None]:
    """What changes when a run's page must update: its newest generation (as
    :func:`newest_generation`), its number of parameter changes, its status."""
    changes, status = s.execute(_RUN_VERSION, {"run_id": run_id}).one()
    return newest_generation(s, run_id), int(changes), status


def curve(s: Session, run_id: int, after: int = -1) -> list[list[Any]]:
    """Completed generations after ``after``, as rows of ``CURVE_FIELDS``."""
    return [list(r) for r in s.execute(_CURVE, {"run_id": run_id, "after": after})]


def population(s: Session, run_id: int, generation: int) -> list[dict[str, Any]]:
    """A generation's members with fitness, size, parent and role: best first, unscored last."""
    rows = s.execute(_POPULATION, {"run_id": run_id, "generation": generation}).mappings()
    return [dict(r) for r in rows]


def stage_changes(s: Session, run_id: int) -> list[dict[str, Any]]:
    """The first generation of every stage the run entered."""
    return [dict(r) for r in s.execute(_STAGES, {"run_id": run_id}).mappings()]


def traces(s: Session, run_id: int) -> list[dict[str, Any]]:
    """The robot episodes stored for the run (job id, individual, steps, fitness)."""
    rows = s.execute(_TRACES, {"run_id": run_id}).all()
    return [{"job_id": j, "number": n, "steps": st, "fitness": f, "bumped": b, "target": t}
            for j, n, st, f, b, t in rows]


def near_ancestry(s: Session, run_id: int, number: int, limit: int) -> list[dict[str, Any]]:
    """The individual and its nearest ancestors (at most ``limit``), as ``ANCESTRY_FIELDS``,
    with the generations each lived and its best fitness."""
    rows = s.execute(_ANCESTRY, {"run_id": run_id, "number": number, "limit": limit}).all()
    steps = [dict(zip(ANCESTRY_FIELDS, r, strict=True)) for r in rows]
    for step in steps:
        step["mutations"] = json.loads(step["mutations"])
    return steps


def job_result(s: Session, job_id: int) -> tuple[Row | None, Row | None]:
    """A job's (run id, individual, world) and its evaluation's (fitness, steps, bumped,
    target); either None if absent."""
    return (_row(s.execute(_JOB_WORLD, {"id": job_id}).first()),
            _row(s.execute(_EVALUATION, {"id": job_id}).first()))


def _decode(stats: Any) -> dict[str, Any]:
    if isinstance(stats, str):  # raw SQL reads the JSON column as text
        return dict(json.loads(stats))
    return dict(stats or {})
