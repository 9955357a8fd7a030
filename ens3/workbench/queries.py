"""What the workbench's pages show, over stores opened with ``readonly=True``.

Each function returns plain JSON-ready dicts and lists, so the web layer only serialises them.
Every read goes to the store's read model (``ens3.coordinator.store.queries``, through the
store's methods or ``Store.read``), one read transaction each: no SQL here.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from typing import Any

from ens3.common.errors import Ens3Error
from ens3.coordinator.store import queries as q
from ens3.coordinator.store.queries import CURVE_FIELDS
from ens3.coordinator.store.sqlite import Store

# A page shows the near end of a line of descent (`ens3 lineage` shows all of it).
ANCESTRY_SHOWN = 200


def runs_list(store: Store) -> list[dict[str, Any]]:
    """Every run in the file: status, generations, best fitness and the current world."""
    out = [asdict(r) for r in store.run_summaries()]
    for run in out:
        last = store.read(q.newest_generation, run["id"])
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
    last = store.read(q.newest_generation, run.id)
    return {
        "id": run.id, "name": run.name, "seed": run.seed, "status": run.status,
        "key": record.get("key"), "params": run.params,
        "stages": [st.get("world") or " + ".join(st.get("worlds") or [])
                   for st in experiment.get("stages", [])],
        "worlds": [w.get("name") for w in record.get("worlds") or []],
        "generation": None if last is None else int(last[0]),
        "world": None if last is None else last[2],
        "created_at": run.created_at, "finished_at": run.finished_at,
    }


def version(store: Store, run_id: int) -> tuple[Any, ...]:
    """What changes when the run page must update: the newest generation and whether it is
    complete, the number of parameter changes, the run's status."""
    last, changes, status = store.read(q.run_version, run_id)
    return (None if last is None else (int(last[0]), bool(last[3])), changes, status)


def curve(store: Store, run_id: int, after: int = -1) -> list[list[Any]]:
    """Completed generations after ``after``, as rows of ``CURVE_FIELDS``."""
    return store.read(q.curve, run_id, after)


def population(store: Store, run_id: int) -> dict[str, Any]:
    """The newest completed generation's members (fitness, size, parent, role), best first;
    before any generation completes, the roster of generation 0 (no fitness yet)."""
    generation = store.last_completed(run_id)
    if generation is None:
        generation = 0
    return {"generation": generation, "members": store.read(q.population, run_id, generation)}


def stage_changes(store: Store, run_id: int) -> list[dict[str, Any]]:
    """The first generation of every stage the run entered."""
    return store.read(q.stage_changes, run_id)


def param_changes(store: Store, run_id: int) -> list[dict[str, Any]]:
    """Every ``ens3 set`` change of the run, in order."""
    return [asdict(c) for c in store.param_changes(run_id)]


def traces(store: Store, run_id: int) -> list[dict[str, Any]]:
    """The robot episodes stored for the run (job id, individual, steps, fitness)."""
    return store.read(q.traces, run_id)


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
    steps = store.read(q.near_ancestry, run_id, number, limit)
    return {"ancestry": steps,
            "ancestry_more": bool(steps) and steps[-1]["parent_number"] is not None}


def stored_trace(store: Store, run_id: int, job_id: int) -> dict[str, Any]:
    """A trace from the ``traces`` table with the world its job ran in and its result."""
    data = store.trace(job_id)
    job, result = store.read(q.job_result, job_id)
    if data is None or job is None or job[0] != run_id:
        raise Ens3Error(f"{store.path}: run {run_id} has no trace for job {job_id}")
    world = json.loads(job[2]) if isinstance(job[2], str) else job[2]
    return {"job_id": job_id, "number": job[1], "trace": data, "world": world,
            "fitness": None if result is None else result[0],
            "steps": None if result is None else result[1],
            "bumped": None if result is None else bool(result[2]),
            "target": None if result is None else result[3]}
