"""The store's recursive queries: who descends from whom, by CTE over ``individuals`` (docs/design.md §6).

Every individual row names its parent (NULL for the initial population) by its per-run
``number``; ``WITH RECURSIVE`` walks that link up (ancestry) or down (descendants) using the
``(run_id, number)`` unique index and the ``(run_id, parent_number)`` index, so a line through
thousands of generations takes milliseconds. docs/schema.md shows the same queries for sqlite3.

Each function runs inside the caller's transaction (a ``Session`` the store opened); the store's
public methods ``individual``, ``ancestry``, ``descendants`` and ``lineage`` wrap them.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from sqlalchemy import TextClause, select, text
from sqlalchemy.orm import Session

from ens3.coordinator.store.models import IndividualRow
from ens3.coordinator.store.records import IndividualInfo

INDIVIDUAL_COLUMNS = [c for c in IndividualRow.__table__.c if c.name not in ("id", "run_id")]

# The two walks. Each recursive step looks up one ``individuals`` row (through the
# ``(run_id, number)`` unique index going up, the ``(run_id, parent_number)`` index going down)
# and carries the wanted columns along, so nothing is looked up twice. ``{columns}`` is the
# column list: with the genome (``ancestry``/``descendants``) or without (``ens3 lineage``).
_WALK_UP = """
    WITH RECURSIVE line(depth, {columns}) AS (
        SELECT 0, {columns} FROM individuals WHERE run_id = :run_id AND number = :number
        UNION ALL
        SELECT line.depth + 1, {i_columns} FROM line
          JOIN individuals i ON i.run_id = :run_id AND i.number = line.parent_number)"""

_WALK_DOWN = """
    WITH RECURSIVE line(depth, {columns}) AS (
        SELECT 0, {columns} FROM individuals WHERE run_id = :run_id AND number = :number
        UNION ALL
        SELECT line.depth + 1, {i_columns} FROM line
          JOIN individuals i ON i.run_id = :run_id AND i.parent_number = line.number)"""

_FULL = "number, genome, parent_number, birth_generation, mutations, hidden, synapses"
_LIGHT = "number, parent_number, birth_generation, mutations, hidden, synapses"

# ``ens3 lineage``: the line joined to each individual's rows in ``members`` (index
# ix_members_run_number, revision 0002); rows are grouped per individual in Python (cheaper
# than GROUP BY with a temp b-tree, measured by bench/lineage.py).
_WITH_FITNESS = """
    SELECT line.depth, line.number, line.parent_number, line.birth_generation, line.mutations,
           line.hidden, line.synapses, m.generation, m.fitness
      FROM line LEFT JOIN members m ON m.run_id = :run_id AND m.number = line.number"""


def _walk(template: str, columns: str, tail: str) -> TextClause:
    i_columns = ", ".join(f"i.{c.strip()}" for c in columns.split(","))
    return text(template.format(columns=columns, i_columns=i_columns) + tail)


_ANCESTRY = _walk(_WALK_UP, "number, parent_number", " SELECT number FROM line ORDER BY depth")
_ANCESTRY_ROWS = _walk(_WALK_UP, _FULL, f" SELECT {_FULL} FROM line ORDER BY depth")
_DESCENDANTS_ROWS = _walk(_WALK_DOWN, _FULL,
                          f" SELECT {_FULL} FROM line WHERE depth > 0 ORDER BY number")
_ANCESTRY_LIGHT = _walk(_WALK_UP, _LIGHT, f" SELECT {_LIGHT} FROM line ORDER BY depth")
_ANCESTRY_FITNESS = _walk(_WALK_UP, _LIGHT, _WITH_FITNESS)
_DESCENDANTS_FITNESS = _walk(_WALK_DOWN, _LIGHT, _WITH_FITNESS)

_IN_CHUNK = 500  # numbers per IN (...) list, well under SQLite's bound-variable limit


def individuals(s: Session, run_id: int, numbers: Sequence[int]) -> dict[int, IndividualInfo]:
    """number → individual, for those of ``numbers`` that exist in the run."""
    found: dict[int, IndividualInfo] = {}
    unique = sorted(set(numbers))
    for i in range(0, len(unique), _IN_CHUNK):
        stmt = select(*INDIVIDUAL_COLUMNS).where(
            IndividualRow.run_id == run_id, IndividualRow.number.in_(unique[i : i + _IN_CHUNK])
        )
        found.update({r["number"]: IndividualInfo(**r) for r in s.execute(stmt).mappings()})
    return found


def _info(row: Any) -> IndividualInfo:
    """A raw row of ``_FULL`` (JSON columns as text, as plain SQL returns them)."""
    n, genome, parent, born, mutations, hidden, synapses = row
    return IndividualInfo(int(n), json.loads(genome), parent, int(born), json.loads(mutations),
                          int(hidden), int(synapses))


def ancestry(s: Session, run_id: int, number: int) -> list[IndividualInfo]:
    """The individual, its parent, … back to its ancestor in the initial population."""
    rows = s.execute(_ANCESTRY_ROWS, {"run_id": run_id, "number": number})
    return [_info(r) for r in rows]


def descendants(s: Session, run_id: int, number: int) -> list[IndividualInfo]:
    """Every individual descended from ``number`` (children, grandchildren, …), by number."""
    rows = s.execute(_DESCENDANTS_ROWS, {"run_id": run_id, "number": number})
    return [_info(r) for r in rows]



@dataclass(slots=True)  # not frozen: 5x cheaper to make, and a line may be 10,000 long
class LineageStep:
    """One individual on a line of descent, with the fitness it had in the generations it lived.

    ``best_fitness`` / ``last_fitness``: highest, and latest, total fitness over its completed
    generations ``first_generation..last_generation`` (None if it was never scored).
    """

    number: int
    parent_number: int | None
    birth_generation: int
    mutations: list[str]
    hidden: int
    synapses: int
    generations: int
    first_generation: int | None
    last_generation: int | None
    best_fitness: float | None
    last_fitness: float | None



def lineage(s: Session, run_id: int, number: int, forward: bool = False) -> list[LineageStep]:
    """Ancestry of ``number`` (itself first, back to the initial population) or, ``forward``,
    the individual and all its descendants by number — each with its fitness record; empty if
    the run has no such individual."""
    query = _DESCENDANTS_FITNESS if forward else _ANCESTRY_FITNESS
    rows = s.execute(query, {"run_id": run_id, "number": number}).all()
    return _steps(rows, key=1 if forward else 0) if rows else []


def _steps(rows: Sequence[Any], key: int) -> list[LineageStep]:
    """Rows of ``_WITH_FITNESS`` (one per generation lived, or one with NULLs) → one step per
    individual, ordered by column ``key`` (0: depth, for ancestry; 1: number, descendants)."""
    groups: dict[int, list[Any]] = {}
    for r in rows:
        group = groups.get(r[key])
        if group is None:
            groups[r[key]] = [r]
        else:
            group.append(r)
    keys = sorted(groups)
    # one JSON parse for every mutation list of the line: a 10,000-step line parses 3x faster
    mutations = json.loads("[" + ",".join(groups[k][0][4] for k in keys) + "]")
    return [_step(groups[k], m) for k, m in zip(keys, mutations, strict=True)]


def _step(rows: list[Any], mutations: list[str]) -> LineageStep:
    """The rows of one individual (its mutation records decoded) as a step of the line."""
    _, number, parent, born, _, hidden, synapses, generation, _ = rows[0]
    lived = sorted((r[7], r[8]) for r in rows) if generation is not None else []
    scored = [f for _, f in lived if f is not None]
    return LineageStep(
        int(number), parent, int(born), mutations, int(hidden), int(synapses),
        len(lived), lived[0][0] if lived else None, lived[-1][0] if lived else None,
        max(scored) if scored else None, scored[-1] if scored else None,
    )


