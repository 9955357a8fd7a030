"""Runs poisoned by an older ens3: found when the DB is opened for writing (a scan of the open
generations only, through indexes), fixed by ``ens3 db repair``.

Before results were bounded, a peer could store a fitness no episode can score (+1e308 for
both episodes of an individual: the mean is inf and selection fails on every resume), and
``ens3 set task.k1=NaN`` stored ``null`` (every later job failed). Such a run cannot go on, so
opening it for writing refuses with one line naming the problem and the repair command.

``repair`` works in one transaction: each evaluation of an unfinished run's open generation
that its job could not have produced is deleted (with its trace) and the job goes back to
pending, so the resumed run evaluates it again and gets the lineage it would have had; each
live parameter that no longer validates is reset to the experiment's value, recorded in
``param_changes`` like an ``ens3 set``.
"""

from __future__ import annotations

import json
import sqlite3
import time
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from ens3.common import limits
from ens3.common.errors import Ens3Error
from ens3.common.params import SelectionParams, VariationParams
from ens3.common.task import TaskConfig

SECTIONS: dict[str, type[BaseModel]] = {"variation": VariationParams,
                                        "selection": SelectionParams, "task": TaskConfig}

# Run on every writable open, so it must stay cheap on a 1,000,000-evaluation file: CROSS JOIN
# fixes SQLite's join order (unfinished runs → their open generation → its evaluations through
# ix_evaluations_run_generation_number), and only the two fields the check needs leave the
# payload (json_extract in C, not a genome decoded in Python per evaluation).
_OPEN_EVALUATIONS = """
SELECT e.id, e.job_id, e.run_id, e.fitness, e.steps,
       json_extract(j.payload, '$.steps'), json_extract(j.payload, '$.task')
FROM runs r
CROSS JOIN generations g ON g.run_id = r.id
CROSS JOIN evaluations e ON e.run_id = g.run_id AND e.generation = g.generation
JOIN jobs j ON j.id = e.job_id
WHERE r.status != 'finished' AND g.completed_at IS NULL
"""


@dataclass(frozen=True)
class Poison:
    run_id: int
    what: str  # "job 12" or "task.k1"
    reason: str
    evaluation_id: int | None = None
    job_id: int | None = None
    reset_to: Any = None


def find(conn: sqlite3.Connection) -> list[Poison]:
    """Everything in unfinished runs that would stop them: impossible results in open
    generations, and live parameters that do not validate."""
    found = []
    for eid, job_id, run_id, fitness, steps, job_steps, task in conn.execute(_OPEN_EVALUATIONS):
        task = json.loads(task) if isinstance(task, str) else {}
        why = limits.check_fitness(float("nan") if fitness is None else float(fitness),
                                   int(steps), int(job_steps or 0), task)
        if why:
            found.append(Poison(run_id, f"job {job_id}", why, eid, job_id))
    runs = conn.execute("SELECT id, params, experiment FROM runs WHERE status != 'finished'")
    for run_id, params, experiment in runs:
        found.extend(_bad_params(run_id, json.loads(params), json.loads(experiment)))
    return found


def _bad_params(run_id: int, params: dict[str, Any], record: dict[str, Any]) -> list[Poison]:
    original = record.get("experiment", {})
    found = []
    for section, model in SECTIONS.items():
        if not isinstance(params.get(section), dict):
            continue  # not a live-parameter run (a test's bare run, another strategy's)
        values = dict(params[section])
        try:
            model.model_validate(values)
            continue
        except ValidationError as exc:
            errors = exc.errors()
        default = model.model_validate(original.get(section, {})).model_dump(mode="json")
        for err in errors:
            field = str(err["loc"][0]) if err["loc"] else ""
            value = default.get(field) if field in default else default
            found.append(Poison(run_id, f"{section}.{field}" if field in default else section,
                                describe_one(err), reset_to=(section, field if field in default
                                                             else "", value)))
    gens = params.get("generations", 1)
    if not isinstance(gens, int) or not 1 <= gens <= limits.MAX_GENERATIONS:
        found.append(Poison(run_id, "generations", f"{gens!r} is not an integer in "
                            f"1..{limits.MAX_GENERATIONS}",
                            reset_to=("generations", "", original.get("generations", 100))))
    return found


def describe_one(err: Any) -> str:
    return str(err["msg"]).removeprefix("Value error, ")


def refuse_poisoned(path: Path, uri: str) -> None:
    """One line if an unfinished run in the file cannot go on (called before writing);
    ``uri`` opens the file read-only."""
    try:
        with closing(sqlite3.connect(uri, uri=True, timeout=10)) as conn:
            tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master")}
            if not {"runs", "evaluations", "jobs", "generations"} <= tables:
                return
            found = find(conn)
    except sqlite3.Error as exc:
        raise Ens3Error(f"{path}: cannot read the database: {exc}") from None
    if found:
        p = found[0]
        more = f" (and {len(found) - 1} more)" if len(found) > 1 else ""
        raise Ens3Error(f"{path}: run {p.run_id} was poisoned by an older ens3: {p.what}: "
                        f"{p.reason}{more}; run `ens3 db repair {path}`, then resume")


def repair(path: Path) -> list[Poison]:
    """Fix every poisoned item in one transaction; what was fixed."""
    if not path.is_file():
        raise Ens3Error(f"{path}: no such database")
    try:
        with closing(sqlite3.connect(path, timeout=10, isolation_level=None)) as conn:
            conn.execute("BEGIN IMMEDIATE")
            try:
                found: list[Poison] = []
                for _ in range(3):  # a reset field can leave its section inconsistent
                    more = find(conn)
                    for p in more:
                        _fix(conn, p)
                    found.extend(more)
                conn.execute("COMMIT")
            except BaseException:
                conn.execute("ROLLBACK")
                raise
    except sqlite3.Error as exc:
        raise Ens3Error(f"{path}: cannot repair: {exc}; nothing was changed") from None
    return found


def _fix(conn: sqlite3.Connection, p: Poison) -> None:
    if p.evaluation_id is not None:
        conn.execute("DELETE FROM traces WHERE job_id = ?", (p.job_id,))
        conn.execute("DELETE FROM evaluations WHERE id = ?", (p.evaluation_id,))
        conn.execute("UPDATE jobs SET state = 'pending', lease_owner = NULL, lease_deadline = "
                     "NULL, done_at = NULL, last_error = ? WHERE id = ?",
                     (f"repaired: {p.reason}", p.job_id))
        return
    section, field, value = p.reset_to
    params = json.loads(conn.execute("SELECT params FROM runs WHERE id = ?",
                                     (p.run_id,)).fetchone()[0])
    old = params[section].get(field) if field else params.get(section)
    if field:
        params[section][field] = value
    else:
        params[section] = value
    gen = conn.execute("SELECT coalesce(max(generation), 0) FROM generations WHERE run_id = ?",
                       (p.run_id,)).fetchone()[0]
    conn.execute("UPDATE runs SET params = ? WHERE id = ?", (json.dumps(params), p.run_id))
    conn.execute("INSERT INTO param_changes (run_id, key, old, new, generation, changed_at) "
                 "VALUES (?, ?, ?, ?, ?, ?)",
                 (p.run_id, p.what, json.dumps(old), json.dumps(value), gen, time.time()))


