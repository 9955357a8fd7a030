"""Generations inside the store: create one with its individuals and roster, close one, read.

Each function runs inside the caller's write transaction (one ``Session``); ``Store`` opens
it. Creating generation g+1 and closing g happen in one such transaction (docs/design.md §6).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, cast

from sqlalchemy import CursorResult, Table, insert, select, update
from sqlalchemy.orm import Session
from sqlalchemy.orm.exc import StaleDataError

from ens3.coordinator.store import jobqueue
from ens3.coordinator.store.lineage import INDIVIDUAL_COLUMNS
from ens3.coordinator.store.models import GenerationRow, IndividualRow, MemberRow
from ens3.coordinator.store.records import (
    FinishedGeneration,
    GenerationInfo,
    MemberInfo,
    NewIndividual,
    NewJob,
    NewMember,
)

GENERATIONS = cast(Table, GenerationRow.__table__)
_GEN = (GenerationRow.generation.label("index"), GenerationRow.stage, GenerationRow.world,
        GenerationRow.stats, GenerationRow.created_at, GenerationRow.completed_at)


def start(
    s: Session, run_id: int, index: int, stage: int, world: str,
    new_individuals: Sequence[NewIndividual], members: Sequence[NewMember],
    jobs: Sequence[NewJob], finish: FinishedGeneration | None, now: float,
) -> bool:
    """See ``Store.start_generation``."""
    if s.scalar(select(GenerationRow.id).where(
            GenerationRow.run_id == run_id, GenerationRow.generation == index)) is not None:
        return False
    if finish is not None:
        close(s, run_id, finish, now)
    s.execute(insert(GenerationRow).values(
        run_id=run_id, generation=index, stage=stage, world=world, created_at=now))
    if new_individuals:
        s.execute(insert(IndividualRow), [_individual_row(run_id, i) for i in new_individuals])
    if members:
        s.execute(insert(MemberRow), [{"run_id": run_id, "generation": index,
                                       "number": int(m.number), "role": m.role}
                                      for m in members])
    jobqueue.insert_jobs(s, jobs, now)
    return True


def close(s: Session, run_id: int, f: FinishedGeneration, now: float) -> None:
    """Mark generation ``f.index`` complete and write its members' total fitness."""
    done = s.execute(
        update(GENERATIONS)
        .where(GENERATIONS.c.run_id == run_id, GENERATIONS.c.generation == f.index)
        .values(stats=f.stats, timings=f.timings, completed_at=now)
    )
    if cast(CursorResult[Any], done).rowcount != 1:
        raise ValueError(f"run {run_id} has no generation {f.index} to finish")
    rows = [{"run_id": run_id, "generation": f.index, "number": int(n), "fitness": float(v)}
            for n, v in f.fitness.items()]
    try:
        if rows:
            s.execute(update(MemberRow), rows)  # executemany by primary key
    except StaleDataError:
        msg = f"run {run_id} generation {f.index}: fitness given for a non-member"
        raise ValueError(msg) from None


def _individual_row(run_id: int, i: NewIndividual) -> dict[str, Any]:
    parent = None if i.parent_number is None else int(i.parent_number)
    return {"run_id": run_id, "number": int(i.number), "genome": i.genome,
            "parent_number": parent, "birth_generation": int(i.birth_generation),
            "mutations": list(i.mutations), "hidden": int(i.hidden),
            "synapses": int(i.synapses)}


def generation(s: Session, run_id: int, index: int | None) -> GenerationInfo | None:
    """Generation ``index`` of the run (None: the newest, complete or not), or None."""
    stmt = select(*_GEN).where(GenerationRow.run_id == run_id)
    if index is None:
        stmt = stmt.order_by(GenerationRow.generation.desc()).limit(1)
    else:
        stmt = stmt.where(GenerationRow.generation == index)
    row = s.execute(stmt).mappings().first()
    return None if row is None else GenerationInfo(**row)


def members(s: Session, run_id: int, generation: int) -> list[MemberInfo]:
    """The population of one generation, by number, with fitness (None until finished)."""
    stmt = (
        select(*INDIVIDUAL_COLUMNS, MemberRow.fitness, MemberRow.role)
        .join(IndividualRow, (IndividualRow.run_id == MemberRow.run_id)
              & (IndividualRow.number == MemberRow.number))
        .where(MemberRow.run_id == run_id, MemberRow.generation == generation)
        .order_by(MemberRow.number)
    )
    return [MemberInfo(**r) for r in s.execute(stmt).mappings()]
