"""campaigns: a campaign's pre-registration (its file's hash, text and seeds)

Revision ID: stats_campaigns
Revises: suites_tables (rechained on merging branch suites; the lead rechains at merge)
Create Date: 2026-12-25

``ens3 campaign`` writes one row per campaign before the campaign's first run starts: the
campaign file's SHA-256 and text, its seeds and arms. A resumed campaign is checked against
it (docs/campaigns.md, "Pre-registration"). Self-contained, like 0001.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "stats_campaigns"
down_revision: str | Sequence[str] | None = "suites_tables"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    """Create ``campaigns`` — unless it is there: a DB made by branch stats before this
    revision was chained after suites_tables already has it (stamped back to 0003 and
    upgraded, it gets suites_tables' tables and keeps its pre-registrations)."""
    if sa.inspect(op.get_bind()).has_table("campaigns"):
        return
    op.create_table(
        "campaigns",
        sa.Column("name", sa.String(), nullable=False),
        sa.Column("file_sha256", sa.String(), nullable=False),
        sa.Column("file_text", sa.String(), nullable=False),
        sa.Column("seeds", sa.JSON(), nullable=False),
        sa.Column("arms", sa.JSON(), nullable=False),
        sa.Column("registered_at", sa.Float(), nullable=False),
        sa.PrimaryKeyConstraint("name", name=op.f("pk_campaigns")),
    )


def downgrade() -> None:
    """Drop it again."""
    op.drop_table("campaigns")
