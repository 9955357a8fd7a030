"""members by individual: index members (run_id, number) for lineage with fitness

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-14

``ens3 lineage`` shows, for every individual on a line of descent, the fitness it had in each
generation it lived: a lookup of ``members`` by ``(run_id, number)``. The primary key
``(run_id, generation, number)`` cannot serve it, so without this index every such query scans
all members of the run (bench/lineage.py measures both).
"""

from __future__ import annotations

from collections.abc import Sequence

from alembic import op

revision: str = "0002"
down_revision: str | Sequence[str] | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    """Add the index (SQLite builds it in one pass over the table)."""
    op.create_index("ix_members_run_number", "members", ["run_id", "number"])


def downgrade() -> None:
    """Drop it again."""
    op.drop_index("ix_members_run_number", table_name="members")
