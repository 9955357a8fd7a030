"""traces: the per-step record of accepted episodes that asked for one (robot transfer tests)

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-15

A robot-worker returns, with each transfer-test result, the episode's trace (what the robot
sensed, what the network did, step by step) as JSON; the store keeps it beside the evaluation,
one row per job, so a transfer can be replayed and plotted after the fact. Self-contained, like
0001: no import of ens3.coordinator.store.models.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0003"
down_revision: str | Sequence[str] | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    """Create ``traces`` (keyed by job) and its lookup by individual."""
    op.create_table(
        "traces",
        sa.Column("job_id", sa.Integer(), nullable=False),
        sa.Column("run_id", sa.Integer(), nullable=False),
        sa.Column("number", sa.Integer(), nullable=False),
        sa.Column("format", sa.String(), nullable=False),
        sa.Column("data", sa.JSON(), nullable=False),
        sa.ForeignKeyConstraint(["job_id"], ["jobs.id"], name=op.f("fk_traces_job_id_jobs")),
        sa.ForeignKeyConstraint(["run_id"], ["runs.id"], name=op.f("fk_traces_run_id_runs")),
        sa.ForeignKeyConstraint(
            ["run_id", "number"], ["individuals.run_id", "individuals.number"],
            name=op.f("fk_traces_run_id_number_individuals"),
        ),
        sa.PrimaryKeyConstraint("job_id", name=op.f("pk_traces")),
    )
    op.create_index("ix_traces_run_number", "traces", ["run_id", "number"])


def downgrade() -> None:
    """Drop it again."""
    op.drop_index("ix_traces_run_number", table_name="traces")
    op.drop_table("traces")
