"""trust: what the coordinator learnt of each identity (probation ledger, quarantine)

Revision ID: tail_trust
Revises: 0003
Create Date: 2026-12-25

Verification's probation (results of an identity that held up to re-computation) and the
quarantine of an identity caught lying lived in the coordinator's memory only: a restart forgot
who lied. One row per identity keeps both until an operator clears it (``ens3 trust clear``).
Self-contained, like 0001: no import of ens3.coordinator.store.models.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "tail_trust"
down_revision: str | Sequence[str] | None = "stats_campaigns"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    """Create ``trust``, keyed by identity."""
    op.create_table(
        "trust",
        sa.Column("identity", sa.String(), nullable=False),
        sa.Column("held", sa.Integer(), nullable=False),
        sa.Column("quarantined", sa.String(), nullable=True),
        sa.Column("updated_at", sa.Float(), nullable=False),
        sa.PrimaryKeyConstraint("identity", name=op.f("pk_trust")),
    )


def downgrade() -> None:
    """Drop it again."""
    op.drop_table("trust")
