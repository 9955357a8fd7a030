"""The store's read-side SQL behind ``ens3 runs``, ``best``, ``plot run`` and ``transfer-report``.

Each function runs inside a read transaction the store opened (a ``Session``) and returns plain
records; ``ens3.coordinator.store.sqlite.Store`` exposes them as its public read API (``run_summaries``,
``ranked``, ``last_completed``, ``history``, ``transfer_counts``).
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
      FROM evaluations e
     WHERE e.run_id = :run_id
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


def _decode(stats: Any) -> dict[str, Any]:
    if isinstance(stats, str):  # raw SQL reads the JSON column as text
        return dict(json.loads(stats))
    return dict(stats or {})
