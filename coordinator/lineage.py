"""Lineage queries: who descends from whom, by recursive CTE over ``individuals`` (DESIGN §6).

Every individual row names its parent (NULL for the initial population) by its per-run
``number``; ``WITH RECURSIVE`` walks that link up (ancestry) or down (descendants) using the
``(run_id, number)`` unique index and the ``(run_id, parent_number)`` index, so a line through
thousands of generations takes milliseconds. docs/schema.md shows the same queries for sqlite3.

The second half holds the read-only queries of the analysis commands (``ens3 runs``, ``best``,
``lineage``, ``export``, ``plot run`` and the ``DB:ID`` network references): plain functions
over an open :class:`~coordinator.store.Store`, each one read transaction, returning dataclasses.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sqlalchemy import TextClause, select, text
from sqlalchemy.orm import Session

from ens3.common.errors import Ens3Error
from ens3.common.network import Genome, parse_genome
from ens3.coordinator.database import SQLITE_MAGIC
from ens3.coordinator.models import Individual
from ens3.coordinator.records import NewIndividual

if TYPE_CHECKING:  # the store imports this module: no import cycle at run time
    from ens3.coordinator.store import RunInfo, Store


# A row of ``individuals`` reads back as the very record that wrote it.
IndividualInfo = NewIndividual


INDIVIDUAL_COLUMNS = [c for c in Individual.__table__.c if c.name not in ("id", "run_id")]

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
            Individual.run_id == run_id, Individual.number.in_(unique[i : i + _IN_CHUNK])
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


# ---- analysis queries (ens3 runs / best / lineage / export / plot run) -------------------------
#
# Library functions over an open Store (read-only is enough); each is one read transaction.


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


@dataclass(frozen=True)
class GenerationPoint:
    """One completed generation for ``ens3 plot run``: its stage and ``stats`` (see
    ``coordinator.evolution.generation_stats``: best, mean, best_hidden, mean_synapses, …)."""

    generation: int
    stage: int
    world: str
    stats: dict[str, Any]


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

_LAST_COMPLETED = text("""
    SELECT MAX(generation) FROM generations
     WHERE run_id = :run_id AND completed_at IS NOT NULL""")

_HISTORY = text("""
    SELECT generation, stage, world, stats FROM generations
     WHERE run_id = :run_id AND completed_at IS NOT NULL ORDER BY generation""")

@contextmanager
def _reading(store: Store) -> Iterator[Session]:
    """One deferred read transaction on the store's engine (one snapshot for the query)."""
    with Session(store.engine) as s, s.begin():
        yield s


def run_summaries(store: Store) -> list[RunSummary]:
    """Every run in the file, oldest first, with its progress and best fitness."""
    with _reading(store) as s:
        return [RunSummary(**r) for r in s.execute(_RUNS).mappings()]


def pick_run(store: Store, run_id: int | None = None) -> RunInfo:
    """Run ``run_id``, or the newest run; Ens3Error if the file holds none."""
    if run_id is not None:
        return store.run(run_id)
    latest = store.latest_run()
    if latest is None:
        raise Ens3Error(f"{store.path}: holds no run")
    return latest


def last_completed(store: Store, run_id: int) -> int | None:
    """The newest generation of the run whose fitness is all in, or None."""
    with _reading(store) as s:
        found = s.execute(_LAST_COMPLETED, {"run_id": run_id}).scalar()
    return None if found is None else int(found)


def completed_generation(store: Store, run_id: int, generation: int | None) -> int:
    """``generation`` if given and complete, else the last completed one; Ens3Error if none."""
    last = last_completed(store, run_id)
    if last is None:
        raise Ens3Error(f"{store.path}: run {run_id} has no completed generation yet")
    if generation is None:
        return last
    info = store.generation(run_id, generation)
    if info is None or info.completed_at is None:
        state = "does not exist" if info is None else "is not complete"
        raise Ens3Error(f"{store.path}: run {run_id} generation {generation} {state} "
                        f"(last completed: {last})")
    return generation


def best_of_generation(store: Store, run_id: int, generation: int, top: int = 1) -> list[Ranked]:
    """The ``top`` fittest members of a generation, best first (ties: lower number first)."""
    params = {"run_id": run_id, "generation": generation, "top": top}
    with _reading(store) as s:
        return [Ranked(**r) for r in s.execute(_BEST, params).mappings()]


def lineage(
    store: Store, run_id: int, number: int, forward: bool = False
) -> list[LineageStep]:
    """Ancestry of ``number`` (itself first, back to the initial population) or, ``forward``,
    the individual and all its descendants by number — each with its fitness record."""
    query = _DESCENDANTS_FITNESS if forward else _ANCESTRY_FITNESS
    with _reading(store) as s:
        rows = s.execute(query, {"run_id": run_id, "number": number}).all()
    if not rows:
        raise Ens3Error(f"{store.path}: run {run_id} has no individual {number}")
    return _steps(rows, key=1 if forward else 0)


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


def history(store: Store, run_id: int) -> list[GenerationPoint]:
    """Every completed generation of the run, in order, with its statistics."""
    with _reading(store) as s:
        rows = s.execute(_HISTORY, {"run_id": run_id})
        return [GenerationPoint(int(g), int(st), str(w), _decode(stats))
                for g, st, w, stats in rows]


def _decode(stats: Any) -> dict[str, Any]:
    if isinstance(stats, str):  # raw SQL reads the JSON column as text
        return dict(json.loads(stats))
    return dict(stats or {})


# ---- naming an individual: "42", "3/42", "best", "3/best" --------------------------------------

_REF = re.compile(r"(?:(?P<run>\d+)/)?(?P<who>\d+|best)")


def is_individual_ref(ref: str) -> bool:
    """True if ``ref`` reads as an individual reference (``ID``, ``RUN/ID``, ``best``, ``RUN/best``)."""
    return _REF.fullmatch(ref) is not None


def find_individual(store: Store, ref: str) -> tuple[int, IndividualInfo]:
    """(run id, individual) named by ``ref``: ``ID`` or ``best`` of the newest run, or
    ``RUN/ID`` / ``RUN/best``; ``best`` = the fittest of the last completed generation."""
    m = _REF.fullmatch(ref.strip())
    if m is None:
        raise Ens3Error(f"{store.path}: {ref!r} names no individual (use ID, RUN/ID, best or "
                        f"RUN/best)")
    run = pick_run(store, int(m["run"]) if m["run"] else None)
    if m["who"] == "best":
        generation = completed_generation(store, run.id, None)
        number = best_of_generation(store, run.id, generation, 1)[0].number
    else:
        number = int(m["who"])
    found = store.individual(run.id, number)
    if found is None:
        raise Ens3Error(f"{store.path}: run {run.id} has no individual {number}")
    return run.id, found


# ---- DB:REF network arguments (cli/netref.py) ---------------------------------------------------


def split_db_ref(arg: str) -> tuple[Path, str] | None:
    """``"runs/x.sqlite:42"`` → (path, ``"42"``); None if ``arg`` does not end in ``:REF``."""
    path, sep, ref = arg.rpartition(":")
    if not sep or not path or not is_individual_ref(ref):
        return None
    return Path(path), ref


def is_database(path: Path) -> bool:
    """True if ``path`` is an SQLite file (so a network argument naming it lacks ``:ID``)."""
    try:
        with path.open("rb") as f:
            return f.read(len(SQLITE_MAGIC)) == SQLITE_MAGIC
    except OSError:
        return False


def network_from_db(path: Path, ref: str) -> Genome:
    """The genome of individual ``ref`` (see :func:`find_individual`) in the DB at ``path``."""
    from ens3.coordinator.store import Store  # at call time: the store imports this module

    with Store.open(path, readonly=True) as store:
        _, found = find_individual(store, ref)
    return parse_genome(found.genome, f"{path}:{ref}")
