"""Read-only queries behind the workbench's pages, over stores opened with ``readonly=True``.

Each function returns plain JSON-ready dicts and lists, so the web layer only serialises them.
What the store's public read API answers (runs and their summaries, the last completed
generation, parameter changes, an individual, its line of descent with fitness, a stored
trace) is asked of it; the rest is a few SQL statements of the pages' own, each one read
transaction, sized for a 1,000,000-individual file: every one reads through an index, and
nothing loads a whole run's members or genomes.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict
from typing import Any

from sqlalchemy import text
from sqlalchemy.orm import Session

from ens3.common.errors import Ens3Error
from ens3.coordinator.store.sqlite import Store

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

_LAST_GENERATION = text("""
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

_CHANGES_COUNT = text("SELECT COUNT(*) FROM param_changes WHERE run_id = :run_id")

_TRACES = text("""
    SELECT t.job_id, t.number, json_extract(t.data, '$.steps'), e.fitness, e.bumped, e.target
      FROM traces t LEFT JOIN evaluations e ON e.job_id = t.job_id
     WHERE t.run_id = :run_id ORDER BY t.job_id""")

# An individual's nearest ``:limit`` ancestors (itself first) with the generations they lived
# and their best fitness; the store's ``lineage`` walks the whole line, which on a run 10,000
# generations deep costs a second or more — a page shows the near end (`ens3 lineage` all).
ANCESTRY_SHOWN = 200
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
_ANCESTRY_FIELDS = ["number", "parent_number", "birth_generation", "mutations", "hidden",
                    "synapses", "first_generation", "last_generation", "best_fitness"]

_JOB_WORLD = text("SELECT run_id, number, json_extract(payload, '$.world') FROM jobs WHERE id = :id")
_EVALUATION = text("SELECT fitness, steps, bumped, target FROM evaluations WHERE job_id = :id")


@contextmanager
def reading(store: Store) -> Iterator[Session]:
    """One deferred read transaction on the store's (read-only) engine."""
    with Session(store.engine) as s, s.begin():
        yield s


def runs_list(store: Store) -> list[dict[str, Any]]:
    """Every run in the file: status, generations, best fitness and the current world."""
    out = [asdict(r) for r in store.run_summaries()]
    with reading(store) as s:
        for run in out:
            last = s.execute(_LAST_GENERATION, {"run_id": run["id"]}).first()
            run["world"] = None if last is None else last[2]
            run["generation"] = None if last is None else int(last[0])
    return out


def run_overview(store: Store, run_id: int) -> dict[str, Any]:
    """The run page's first load: the run, its curve, population, stages and changes."""
    return {
        "run": run_header(store, run_id),
        "curve": curve(store, run_id),
        "population": population(store, run_id),
        "stages": stage_changes(store, run_id),
        "changes": param_changes(store, run_id),
        "traces": traces(store, run_id),
        "fields": CURVE_FIELDS,
    }


def run_header(store: Store, run_id: int) -> dict[str, Any]:
    """The run: name, seed, status, zenoh key, live parameters, stages, where it is now."""
    run = store.run(run_id)
    record = run.experiment if isinstance(run.experiment, dict) else {}
    experiment = record.get("experiment") or {}
    with reading(store) as s:
        last = s.execute(_LAST_GENERATION, {"run_id": run.id}).first()
    return {
        "id": run.id, "name": run.name, "seed": run.seed, "status": run.status,
        "key": record.get("key"), "params": run.params,
        "stages": [st.get("world") for st in experiment.get("stages", [])],
        "worlds": [w.get("name") for w in record.get("worlds") or []],
        "generation": None if last is None else int(last[0]),
        "world": None if last is None else last[2],
        "created_at": run.created_at, "finished_at": run.finished_at,
    }


def version(store: Store, run_id: int) -> tuple[Any, ...]:
    """What changes when the run page must update: the newest generation and whether it is
    complete, the number of parameter changes, the run's status."""
    with reading(store) as s:
        last = s.execute(_LAST_GENERATION, {"run_id": run_id}).first()
        changes = s.execute(_CHANGES_COUNT, {"run_id": run_id}).scalar()
        status = s.execute(text("SELECT status FROM runs WHERE id = :id"), {"id": run_id}).scalar()
    return (None if last is None else (int(last[0]), bool(last[3])), changes, status)


def curve(store: Store, run_id: int, after: int = -1) -> list[list[Any]]:
    """Completed generations after ``after``, as rows of ``CURVE_FIELDS``."""
    with reading(store) as s:
        return [list(r) for r in s.execute(_CURVE, {"run_id": run_id, "after": after})]


def population(store: Store, run_id: int) -> dict[str, Any]:
    """The newest completed generation's members (fitness, size, parent, role), best first;
    before any generation completes, the roster of generation 0 (no fitness yet)."""
    generation = store.last_completed(run_id)
    if generation is None:
        generation = 0
    with reading(store) as s:
        rows = s.execute(_POPULATION, {"run_id": run_id, "generation": generation}).mappings()
        members = [dict(r) for r in rows]
    return {"generation": generation, "members": members}


def stage_changes(store: Store, run_id: int) -> list[dict[str, Any]]:
    """The first generation of every stage the run entered."""
    with reading(store) as s:
        return [dict(r) for r in s.execute(_STAGES, {"run_id": run_id}).mappings()]


def param_changes(store: Store, run_id: int) -> list[dict[str, Any]]:
    """Every ``ens3 set`` change of the run, in order."""
    return [asdict(c) for c in store.param_changes(run_id)]


def traces(store: Store, run_id: int) -> list[dict[str, Any]]:
    """The robot episodes stored for the run (job id, individual, steps, fitness)."""
    with reading(store) as s:
        rows = s.execute(_TRACES, {"run_id": run_id}).all()
    return [{"job_id": j, "number": n, "steps": st, "fitness": f, "bumped": b, "target": t}
            for j, n, st, f, b, t in rows]


def individual(store: Store, run_id: int, number: int) -> dict[str, Any]:
    """An individual: its genome, its line of descent with mutations and fitness, its traces."""
    found = store.individual(run_id, number)
    if found is None:
        raise Ens3Error(f"{store.path}: run {run_id} has no individual {number}")
    return {
        "number": found.number, "genome": found.genome, "parent": found.parent_number,
        "born": found.birth_generation, "mutations": found.mutations,
        "hidden": found.hidden, "synapses": found.synapses,
        **ancestry(store, run_id, number),
        "traces": [t for t in traces(store, run_id) if t["number"] == number],
    }


def ancestry(store: Store, run_id: int, number: int,
             limit: int = ANCESTRY_SHOWN) -> dict[str, Any]:
    """``{"ancestry": [the individual, its parent, … at most ``limit``], "ancestry_more":
    whether the line goes on beyond them}``."""
    params = {"run_id": run_id, "number": number, "limit": limit}
    with reading(store) as s:
        rows = s.execute(_ANCESTRY, params).all()
    steps = [dict(zip(_ANCESTRY_FIELDS, r, strict=True)) for r in rows]
    for step in steps:
        step["mutations"] = json.loads(step["mutations"])
    return {"ancestry": steps,
            "ancestry_more": bool(steps) and steps[-1]["parent_number"] is not None}


def stored_trace(store: Store, run_id: int, job_id: int) -> dict[str, Any]:
    """A trace from the ``traces`` table with the world its job ran in and its result."""
    data = store.trace(job_id)
    with reading(store) as s:
        job = s.execute(_JOB_WORLD, {"id": job_id}).first()
        result = s.execute(_EVALUATION, {"id": job_id}).first()
    if data is None or job is None or job[0] != run_id:
        raise Ens3Error(f"{store.path}: run {run_id} has no trace for job {job_id}")
    world = json.loads(job[2]) if isinstance(job[2], str) else job[2]
    return {"job_id": job_id, "number": job[1], "trace": data, "world": world,
            "fitness": None if result is None else result[0],
            "steps": None if result is None else result[1],
            "bumped": None if result is None else bool(result[2]),
            "target": None if result is None else result[3]}
