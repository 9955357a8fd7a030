"""initial schema: runs, generations, individuals, members, jobs, evaluations, workers, changes

Revision ID: 0001
Revises:
Create Date: 2026-12-14

Self-contained on purpose (no import of ens3.coordinator.store.models): a migration must keep creating the
schema of its day whatever the models become later. docs/schema.md describes every column.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0001"
down_revision: str | Sequence[str] | None = None
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def _one_of(table: str, column: str, values: tuple[str, ...]) -> sa.CheckConstraint:
    listed = ", ".join(f"'{v}'" for v in values)
    return sa.CheckConstraint(f"{column} IN ({listed})", name=op.f(f"ck_{table}_{column}"))


def _fk(
    table: str, columns: list[str], referred: str, referred_columns: list[str]
) -> sa.ForeignKeyConstraint:
    name = op.f(f"fk_{table}_{'_'.join(columns)}_{referred}")
    refs = [f"{referred}.{c}" for c in referred_columns]
    return sa.ForeignKeyConstraint(columns, refs, name=name)


def _run_fk(table: str) -> sa.ForeignKeyConstraint:
    return _fk(table, ["run_id"], "runs", ["id"])


def _individual_fk(table: str, column: str = "number") -> sa.ForeignKeyConstraint:
    return _fk(table, ["run_id", column], "individuals", ["run_id", "number"])


def upgrade() -> None:
    """Create the eight tables and the indexes of the hot queries."""
    op.create_table(
        "runs",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(), nullable=False),
        sa.Column("experiment", sa.JSON(), nullable=False),
        sa.Column("seed", sa.Integer(), nullable=False),
        sa.Column("status", sa.String(), nullable=False),
        sa.Column("code_version", sa.String(), nullable=False),
        sa.Column("created_at", sa.Float(), nullable=False),
        sa.Column("finished_at", sa.Float(), nullable=True),
        sa.Column("params", sa.JSON(), nullable=False),
        _one_of("runs", "status", ("running", "finished", "interrupted", "failed")),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_runs")),
    )
    op.create_table(
        "workers",
        sa.Column("id", sa.String(), nullable=False),
        sa.Column("kind", sa.String(), nullable=False),
        sa.Column("host", sa.String(), nullable=False),
        sa.Column("first_seen", sa.Float(), nullable=False),
        sa.Column("last_seen", sa.Float(), nullable=False),
        sa.Column("jobs_done", sa.Integer(), nullable=False),
        _one_of("workers", "kind", ("sim", "robot")),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_workers")),
    )
    op.create_table(
        "generations",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("run_id", sa.Integer(), nullable=False),
        sa.Column("generation", sa.Integer(), nullable=False),
        sa.Column("stage", sa.Integer(), nullable=False),
        sa.Column("world", sa.String(), nullable=False),
        sa.Column("stats", sa.JSON(none_as_null=True), nullable=True),
        sa.Column("created_at", sa.Float(), nullable=False),
        sa.Column("completed_at", sa.Float(), nullable=True),
        sa.Column("timings", sa.JSON(none_as_null=True), nullable=True),
        _run_fk("generations"),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_generations")),
        sa.UniqueConstraint(
            "run_id", "generation", name=op.f("uq_generations_run_id_generation")
        ),
    )
    op.create_table(
        "individuals",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("run_id", sa.Integer(), nullable=False),
        sa.Column("number", sa.Integer(), nullable=False),
        sa.Column("genome", sa.JSON(), nullable=False),
        sa.Column("parent_number", sa.Integer(), nullable=True),
        sa.Column("birth_generation", sa.Integer(), nullable=False),
        sa.Column("mutations", sa.JSON(), nullable=False),
        sa.Column("hidden", sa.Integer(), nullable=False),
        sa.Column("synapses", sa.Integer(), nullable=False),
        _individual_fk("individuals", "parent_number"),
        _run_fk("individuals"),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_individuals")),
        sa.UniqueConstraint("run_id", "number", name=op.f("uq_individuals_run_id_number")),
    )
    op.create_index("ix_individuals_run_birth", "individuals", ["run_id", "birth_generation"])
    op.create_index("ix_individuals_run_parent", "individuals", ["run_id", "parent_number"])
    op.create_table(
        "param_changes",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("run_id", sa.Integer(), nullable=False),
        sa.Column("key", sa.String(), nullable=False),
        sa.Column("old", sa.JSON(), nullable=False),
        sa.Column("new", sa.JSON(), nullable=False),
        sa.Column("generation", sa.Integer(), nullable=False),
        sa.Column("changed_at", sa.Float(), nullable=False),
        _run_fk("param_changes"),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_param_changes")),
    )
    op.create_table(
        "jobs",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("run_id", sa.Integer(), nullable=False),
        sa.Column("generation", sa.Integer(), nullable=True),
        sa.Column("number", sa.Integer(), nullable=False),
        sa.Column("episode", sa.Integer(), nullable=False),
        sa.Column("seed", sa.Integer(), nullable=False),
        sa.Column("target", sa.String(), nullable=False),
        sa.Column("purpose", sa.String(), nullable=False),
        sa.Column("payload", sa.JSON(), nullable=False),
        sa.Column("state", sa.String(), nullable=False),
        sa.Column("attempts", sa.Integer(), nullable=False),
        sa.Column("lease_owner", sa.String(), nullable=True),
        sa.Column("lease_deadline", sa.Float(), nullable=True),
        sa.Column("last_error", sa.String(), nullable=True),
        sa.Column("created_at", sa.Float(), nullable=False),
        sa.Column("done_at", sa.Float(), nullable=True),
        _one_of("jobs", "purpose", ("selection", "transfer")),
        _one_of("jobs", "state", ("pending", "leased", "done", "quarantined")),
        _one_of("jobs", "target", ("sim", "robot")),
        _individual_fk("jobs"),
        _run_fk("jobs"),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_jobs")),
    )
    op.create_index("ix_jobs_run_state", "jobs", ["run_id", "state"])
    op.create_index("ix_jobs_run_generation_state", "jobs", ["run_id", "generation", "state"])
    op.create_index("ix_jobs_state_deadline", "jobs", ["state", "lease_deadline"])
    op.create_index("ix_jobs_state_target", "jobs", ["state", "target"])
    op.create_table(
        "members",
        sa.Column("run_id", sa.Integer(), nullable=False),
        sa.Column("generation", sa.Integer(), nullable=False),
        sa.Column("number", sa.Integer(), nullable=False),
        sa.Column("fitness", sa.Float(), nullable=True),
        sa.Column("role", sa.String(), nullable=False),
        _one_of("members", "role", ("initial", "elite", "survivor", "child")),
        _fk("members", ["run_id", "generation"], "generations", ["run_id", "generation"]),
        _individual_fk("members"),
        _run_fk("members"),
        sa.PrimaryKeyConstraint("run_id", "generation", "number", name=op.f("pk_members")),
    )
    op.create_table(
        "evaluations",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("job_id", sa.Integer(), nullable=False),
        sa.Column("run_id", sa.Integer(), nullable=False),
        sa.Column("generation", sa.Integer(), nullable=True),
        sa.Column("number", sa.Integer(), nullable=False),
        sa.Column("episode", sa.Integer(), nullable=False),
        sa.Column("fitness", sa.Float(), nullable=False),
        sa.Column("steps", sa.Integer(), nullable=False),
        sa.Column("bumped", sa.Boolean(), nullable=False),
        sa.Column("worker_id", sa.String(), nullable=False),
        sa.Column("target", sa.String(), nullable=False),
        sa.Column("duration_s", sa.Float(), nullable=False),
        sa.Column("created_at", sa.Float(), nullable=False),
        _one_of("evaluations", "target", ("sim", "robot")),
        _fk("evaluations", ["job_id"], "jobs", ["id"]),
        _run_fk("evaluations"),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_evaluations")),
        sa.UniqueConstraint("job_id", name=op.f("uq_evaluations_job_id")),
    )
    op.create_index(
        "ix_evaluations_run_generation_number", "evaluations", ["run_id", "generation", "number"]
    )


def downgrade() -> None:
    """Drop everything, children first."""
    for table in ("evaluations", "members", "jobs", "param_changes", "individuals",
                  "generations", "workers", "runs"):
        op.drop_table(table)
