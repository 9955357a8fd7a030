"""suites: the champion a run chooses, the uses of sealed suites, champion jobs

Revision ID: suites_tables
Revises: 0003
Create Date: 2026-12-25

* ``champions``: one row per run that chose its champion on validation worlds when it ended
  (an experiment's ``[champion]`` section, ens3/coordinator/champion.py);
* ``suite_uses``: one row per consultation of a sealed behaviour suite (``ens3 retest``, a
  campaign's report), so a comparison can say how often a test set was looked at;
* ``jobs.purpose`` may also be ``champion`` (the validation episodes). SQLite cannot alter a
  CHECK constraint; a looser one changes nothing on disk, so the table's stored SQL is edited
  in place (sqlite.org/lang_altertable.html, "making other kinds of table schema changes")
  instead of copying the job queue — whose rows other tables reference — into a new table.

Self-contained, like 0001: no import of ens3.coordinator.store.models.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "suites_tables"
down_revision: str | Sequence[str] | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

_OLD = "purpose IN ('selection', 'transfer')"
_NEW = "purpose IN ('selection', 'transfer', 'champion')"


def upgrade() -> None:
    """Create the two tables; let jobs be for a champion."""
    op.create_table(
        "champions",
        sa.Column("run_id", sa.Integer(), nullable=False),
        sa.Column("number", sa.Integer(), nullable=False),
        sa.Column("successes", sa.Integer(), nullable=False),
        sa.Column("episodes", sa.Integer(), nullable=False),
        sa.Column("scores", sa.JSON(), nullable=False),
        sa.Column("chosen_at", sa.Float(), nullable=False),
        sa.ForeignKeyConstraint(["run_id"], ["runs.id"], name=op.f("fk_champions_run_id_runs")),
        sa.ForeignKeyConstraint(
            ["run_id", "number"], ["individuals.run_id", "individuals.number"],
            name=op.f("fk_champions_run_id_number_individuals"),
        ),
        sa.PrimaryKeyConstraint("run_id", name=op.f("pk_champions")),
    )
    op.create_table(
        "suite_uses",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("suite_hash", sa.String(), nullable=False),
        sa.Column("suite_name", sa.String(), nullable=False),
        sa.Column("used_at", sa.Float(), nullable=False),
        sa.Column("command", sa.String(), nullable=False),
        sa.Column("network", sa.String(), nullable=False),
        sa.Column("network_hash", sa.String(), nullable=False),
        sa.Column("passed", sa.Boolean(), nullable=False),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_suite_uses")),
    )
    op.create_index("ix_suite_uses_suite_hash", "suite_uses", ["suite_hash"])
    _jobs_check(_OLD, _NEW)


def downgrade() -> None:
    """Drop them again; champion jobs go with the tables (the old CHECK refuses them)."""
    op.execute("DELETE FROM evaluations WHERE job_id IN "
               "(SELECT id FROM jobs WHERE purpose = 'champion')")
    op.execute("DELETE FROM traces WHERE job_id IN (SELECT id FROM jobs WHERE purpose = 'champion')")
    op.execute("DELETE FROM jobs WHERE purpose = 'champion'")
    _jobs_check(_NEW, _OLD)
    op.drop_index("ix_suite_uses_suite_hash", table_name="suite_uses")
    op.drop_table("suite_uses")
    op.drop_table("champions")


def _jobs_check(old: str, new: str) -> None:
    """Replace ``old`` by ``new`` in the stored SQL of ``jobs`` (inside the upgrade's own
    transaction); the schema version is bumped so every connection re-reads the schema."""
    conn = op.get_bind()
    sql = conn.exec_driver_sql("SELECT sql FROM sqlite_master WHERE type = 'table' "
                               "AND name = 'jobs'").scalar_one()
    if old not in sql:
        raise RuntimeError(f"jobs: no CHECK ({old}) to change; the table is not as 0001 made it")
    version = int(conn.exec_driver_sql("PRAGMA schema_version").scalar_one())
    conn.exec_driver_sql("PRAGMA writable_schema = ON")
    conn.exec_driver_sql("UPDATE sqlite_master SET sql = ? WHERE type = 'table' AND name = 'jobs'",
                         (sql.replace(old, new),))
    conn.exec_driver_sql(f"PRAGMA schema_version = {version + 1}")
    conn.exec_driver_sql("PRAGMA writable_schema = OFF")
