"""The SQLite schema as SQLAlchemy 2 ORM models (docs/design.md §6; documented in docs/schema.md).

These classes (one ``…Row`` per table) are the store's private vocabulary: ``ens3.coordinator.store.sqlite`` turns rows into plain
dataclasses (``ens3.coordinator.store.records``) so no ORM object ever leaves the store. Alembic's
``ens3/migrations/versions`` must create exactly this metadata (tests/coordinator/test_migrations.py
compares the two with autogenerate).

Conventions, chosen for people who query the file with ``sqlite3``:
* every timestamp is a REAL unix time in seconds (``datetime(x, 'unixepoch')`` prints it);
* JSON columns hold JSON text (``json_extract`` works on them);
* a generation is called ``generation`` in every table (never the SQL keyword ``index``), so
  joins read ``USING (run_id, generation)``;
* an individual is named by ``(run_id, number)``, the per-run serial the ENS³ core assigns.
"""

from __future__ import annotations

from typing import Any, ClassVar

from sqlalchemy import (
    JSON,
    CheckConstraint,
    Float,
    ForeignKey,
    ForeignKeyConstraint,
    Index,
    Integer,
    MetaData,
    String,
    UniqueConstraint,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column

# The vocabularies the CHECK constraints enforce live with the records (no SQLAlchemy there).
from ens3.coordinator.store.records import JOB_STATES, PURPOSES, ROLES, RUN_STATUSES, TARGETS

# Named constraints: SQLite's ALTER is emulated by Alembic's batch mode, which needs names.
NAMING = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_N_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


def _one_of(column: str, values: tuple[str, ...]) -> CheckConstraint:
    """A CHECK that ``column`` holds one of ``values`` (cheap integrity for sqlite3 writers)."""
    listed = ", ".join(f"'{v}'" for v in values)
    return CheckConstraint(f"{column} IN ({listed})", name=column)


class Base(DeclarativeBase):
    """Declarative base carrying the naming convention."""

    metadata = MetaData(naming_convention=NAMING)
    type_annotation_map: ClassVar[dict[Any, Any]] = {dict[str, Any]: JSON, list[str]: JSON}


class RunRow(Base):
    """One evolution run: the experiment it follows and its live parameters."""

    __tablename__ = "runs"
    __table_args__ = (_one_of("status", RUN_STATUSES),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String)
    experiment: Mapped[dict[str, Any]]
    seed: Mapped[int] = mapped_column(Integer)
    status: Mapped[str] = mapped_column(String)
    code_version: Mapped[str] = mapped_column(String)
    created_at: Mapped[float] = mapped_column(Float)
    finished_at: Mapped[float | None] = mapped_column(Float)
    params: Mapped[dict[str, Any]]


class GenerationRow(Base):
    """One generation of a run; ``completed_at`` stays NULL until all its evaluations are in."""

    __tablename__ = "generations"
    __table_args__ = (UniqueConstraint("run_id", "generation"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id"))
    generation: Mapped[int] = mapped_column(Integer)
    stage: Mapped[int] = mapped_column(Integer)
    world: Mapped[str] = mapped_column(String)
    stats: Mapped[dict[str, Any] | None] = mapped_column(JSON(none_as_null=True))
    created_at: Mapped[float] = mapped_column(Float)
    completed_at: Mapped[float | None] = mapped_column(Float)
    timings: Mapped[dict[str, Any] | None] = mapped_column(JSON(none_as_null=True))


class IndividualRow(Base):
    """A network ever created in a run, with its lineage (parent, birth, mutations)."""

    __tablename__ = "individuals"
    __table_args__ = (
        UniqueConstraint("run_id", "number"),
        ForeignKeyConstraint(
            ["run_id", "parent_number"], ["individuals.run_id", "individuals.number"]
        ),
        Index("ix_individuals_run_parent", "run_id", "parent_number"),
        Index("ix_individuals_run_birth", "run_id", "birth_generation"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id"))
    number: Mapped[int] = mapped_column(Integer)
    genome: Mapped[dict[str, Any]]
    parent_number: Mapped[int | None] = mapped_column(Integer)
    birth_generation: Mapped[int] = mapped_column(Integer)
    mutations: Mapped[list[str]]
    hidden: Mapped[int] = mapped_column(Integer)
    synapses: Mapped[int] = mapped_column(Integer)


class MemberRow(Base):
    """Membership of an individual in a generation's population, with its fitness there."""

    __tablename__ = "members"
    __table_args__ = (
        ForeignKeyConstraint(
            ["run_id", "generation"], ["generations.run_id", "generations.generation"]
        ),
        ForeignKeyConstraint(["run_id", "number"], ["individuals.run_id", "individuals.number"]),
        # no extra (run_id, generation) index: the primary key's index already serves it
        Index("ix_members_run_number", "run_id", "number"),  # lineage with fitness (rev. 0002)
        _one_of("role", ROLES),
    )

    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id"), primary_key=True)
    generation: Mapped[int] = mapped_column(Integer, primary_key=True)
    number: Mapped[int] = mapped_column(Integer, primary_key=True)
    fitness: Mapped[float | None] = mapped_column(Float)
    role: Mapped[str] = mapped_column(String)


class JobRow(Base):
    """One episode to evaluate; the dispatcher's work queue (at-least-once, leased)."""

    __tablename__ = "jobs"
    __table_args__ = (
        ForeignKeyConstraint(["run_id", "number"], ["individuals.run_id", "individuals.number"]),
        Index("ix_jobs_run_state", "run_id", "state"),
        Index("ix_jobs_run_generation_state", "run_id", "generation", "state"),  # progress
        Index("ix_jobs_state_deadline", "state", "lease_deadline"),  # reaping expired leases
        Index("ix_jobs_state_target", "state", "target"),  # leasing: oldest pending by rowid
        _one_of("target", TARGETS),
        _one_of("purpose", PURPOSES),
        _one_of("state", JOB_STATES),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id"))
    generation: Mapped[int | None] = mapped_column(Integer)
    number: Mapped[int] = mapped_column(Integer)
    episode: Mapped[int] = mapped_column(Integer)
    seed: Mapped[int] = mapped_column(Integer)
    target: Mapped[str] = mapped_column(String)
    purpose: Mapped[str] = mapped_column(String)
    payload: Mapped[dict[str, Any]]
    state: Mapped[str] = mapped_column(String)
    attempts: Mapped[int] = mapped_column(Integer)
    lease_owner: Mapped[str | None] = mapped_column(String)
    lease_deadline: Mapped[float | None] = mapped_column(Float)
    last_error: Mapped[str | None] = mapped_column(String)
    created_at: Mapped[float] = mapped_column(Float)
    done_at: Mapped[float | None] = mapped_column(Float)


class EvaluationRow(Base):
    """The accepted result of one job (the first valid one; unique per job)."""

    __tablename__ = "evaluations"
    __table_args__ = (
        Index("ix_evaluations_run_generation_number", "run_id", "generation", "number"),
        _one_of("target", TARGETS),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    job_id: Mapped[int] = mapped_column(ForeignKey("jobs.id"), unique=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id"))
    generation: Mapped[int | None] = mapped_column(Integer)
    number: Mapped[int] = mapped_column(Integer)
    episode: Mapped[int] = mapped_column(Integer)
    fitness: Mapped[float] = mapped_column(Float)
    steps: Mapped[int] = mapped_column(Integer)
    bumped: Mapped[bool]
    worker_id: Mapped[str] = mapped_column(String)
    target: Mapped[str] = mapped_column(String)
    duration_s: Mapped[float] = mapped_column(Float)
    created_at: Mapped[float] = mapped_column(Float)


class WorkerRow(Base):
    """A worker ever seen (sim or robot), with how many results it had accepted."""

    __tablename__ = "workers"
    __table_args__ = (_one_of("kind", TARGETS),)

    id: Mapped[str] = mapped_column(String, primary_key=True)
    kind: Mapped[str] = mapped_column(String)
    host: Mapped[str] = mapped_column(String)
    first_seen: Mapped[float] = mapped_column(Float)
    last_seen: Mapped[float] = mapped_column(Float)
    jobs_done: Mapped[int] = mapped_column(Integer)


class ParamChangeRow(Base):
    """One live parameter change (``ens3 set``) and the generation it took effect."""

    __tablename__ = "param_changes"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id"))
    key: Mapped[str] = mapped_column(String)
    old: Mapped[Any] = mapped_column(JSON)
    new: Mapped[Any] = mapped_column(JSON)
    generation: Mapped[int] = mapped_column(Integer)
    changed_at: Mapped[float] = mapped_column(Float)


class TraceRow(Base):
    """The per-step trace (JSON, ``ens3/worker/robot/tracejson.py``) sent with an accepted result."""

    __tablename__ = "traces"
    __table_args__ = (
        ForeignKeyConstraint(["run_id", "number"], ["individuals.run_id", "individuals.number"]),
        Index("ix_traces_run_number", "run_id", "number"),  # an individual's traces (rev. 0003)
    )

    job_id: Mapped[int] = mapped_column(ForeignKey("jobs.id"), primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id"))
    number: Mapped[int] = mapped_column(Integer)
    format: Mapped[str] = mapped_column(String)
    data: Mapped[dict[str, Any]]


class CampaignRow(Base):
    """A campaign's pre-registration (revision stats_campaigns): the campaign file's bytes, its
    hash and its seeds, written before the campaign's first run starts."""

    __tablename__ = "campaigns"

    name: Mapped[str] = mapped_column(String, primary_key=True)
    file_sha256: Mapped[str] = mapped_column(String)
    file_text: Mapped[str] = mapped_column(String)
    seeds: Mapped[list[int]] = mapped_column(JSON)
    arms: Mapped[list[str]]
    registered_at: Mapped[float] = mapped_column(Float)


class ChampionRow(Base):
    """The champion a run chose on its validation worlds when it ended (rev. suites_tables)."""

    __tablename__ = "champions"
    __table_args__ = (
        ForeignKeyConstraint(["run_id", "number"], ["individuals.run_id", "individuals.number"]),
    )

    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id"), primary_key=True)
    number: Mapped[int] = mapped_column(Integer)
    successes: Mapped[int] = mapped_column(Integer)
    episodes: Mapped[int] = mapped_column(Integer)
    scores: Mapped[dict[str, Any]]
    chosen_at: Mapped[float] = mapped_column(Float)


class SuiteUseRow(Base):
    """One consultation of a sealed behaviour suite (rev. suites_tables)."""

    __tablename__ = "suite_uses"
    __table_args__ = (Index("ix_suite_uses_suite_hash", "suite_hash"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    suite_hash: Mapped[str] = mapped_column(String)
    suite_name: Mapped[str] = mapped_column(String)
    used_at: Mapped[float] = mapped_column(Float)
    command: Mapped[str] = mapped_column(String)
    network: Mapped[str] = mapped_column(String)
    network_hash: Mapped[str] = mapped_column(String)
    passed: Mapped[bool]


class TrustRow(Base):
    """What the coordinator learnt of an identity's results (docs/deploy.md, "Trust model"):
    how many of them held up to re-computation (its probation's ledger), and, once caught
    lying or erring, why it is quarantined — kept across restarts until an operator clears it
    (``ens3 trust clear``)."""

    __tablename__ = "trust"

    identity: Mapped[str] = mapped_column(String, primary_key=True)
    held: Mapped[int] = mapped_column(Integer)
    quarantined: Mapped[str | None] = mapped_column(String, nullable=True)
    updated_at: Mapped[float] = mapped_column(Float)
