"""Alembic migrations of the store: create, idempotence, ORM/migration agreement, refusals."""

from __future__ import annotations

import sqlite3
import subprocess
import sys
from contextlib import closing
from pathlib import Path

import pytest
from alembic import command
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext

from ens3.common.errors import Ens3Error
from ens3.coordinator.store.database import (
    MIGRATIONS_DIR,
    alembic_config,
    head_revision,
    make_engine,
    writer,
)
from ens3.coordinator.store.models import Base
from ens3.coordinator.store.sqlite import Store, upgrade_db

TABLES = {"runs", "generations", "individuals", "members", "evaluations", "jobs", "workers",
          "param_changes", "traces", "champions", "suite_uses", "trust", "campaigns"}


def _schema(path: Path) -> list[tuple[str, str]]:
    with closing(sqlite3.connect(path)) as conn:
        return conn.execute("SELECT name, sql FROM sqlite_master ORDER BY name").fetchall()


def _tables(path: Path) -> set[str]:
    with closing(sqlite3.connect(path)) as conn:
        rows = conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")
        return {r[0] for r in rows}


def test_upgrade_from_nothing_creates_every_table(tmp_path: Path) -> None:
    """Upgrading a file that does not exist creates every table at the head revision."""
    db = tmp_path / "ens3.db"
    before, after = upgrade_db(db)
    assert (before, after) == (None, head_revision())
    assert _tables(db) == TABLES | {"alembic_version"}


def test_upgrade_is_idempotent(tmp_path: Path) -> None:
    """A second upgrade is a no-op: same revision, byte-identical schema, data kept."""
    db = tmp_path / "ens3.db"
    upgrade_db(db)
    with Store.open(db) as store:
        store.create_run("r", {}, 1, "v", {})
    schema = _schema(db)
    assert upgrade_db(db) == (head_revision(), head_revision())
    assert _schema(db) == schema
    with Store.open(db) as store:
        assert [r.name for r in store.runs()] == ["r"]


def test_orm_metadata_matches_the_migrations(tmp_path: Path) -> None:
    """`alembic check`: autogenerate finds no difference between the models and head."""
    db = tmp_path / "ens3.db"
    upgrade_db(db)
    engine = make_engine(db)
    with engine.connect() as conn:
        diffs = compare_metadata(MigrationContext.configure(conn), Base.metadata)
    engine.dispose()
    assert diffs == []


def test_indexes_of_the_hot_queries_exist(tmp_path: Path) -> None:
    """The migration creates the indexes that the lease, reap and lineage queries rely on."""
    db = tmp_path / "ens3.db"
    upgrade_db(db)
    with closing(sqlite3.connect(db)) as conn:
        rows = conn.execute("SELECT name FROM sqlite_master WHERE type = 'index'")
        names = {r[0] for r in rows}
    assert {"ix_jobs_run_state", "ix_jobs_run_generation_state", "ix_jobs_state_deadline",
            "ix_jobs_state_target",
            "ix_individuals_run_parent", "ix_individuals_run_birth",
            "ix_evaluations_run_generation_number"} <= names


def test_downgrade_to_base_drops_everything(tmp_path: Path) -> None:
    """The initial revision's downgrade removes every table it created."""
    db = tmp_path / "ens3.db"
    upgrade_db(db)
    engine = make_engine(db)
    with writer(engine).begin() as conn:
        command.downgrade(alembic_config(conn), "base")
    engine.dispose()
    assert _tables(db) == {"alembic_version"}


def test_alembic_command_line_uses_the_shipped_ini(tmp_path: Path) -> None:
    """`alembic -c ens3/migrations/alembic.ini -x db=PATH upgrade head` works from the package dir."""
    db = tmp_path / "cli.db"
    ini = MIGRATIONS_DIR / "alembic.ini"
    cmd = [sys.executable, "-m", "alembic", "-c", str(ini), "-x", f"db={db}", "upgrade", "head"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 0, done.stderr
    assert _tables(db) >= TABLES


def test_not_a_database_is_refused_untouched(tmp_path: Path) -> None:
    """A file that is not SQLite gives a one-line Ens3Error and keeps its bytes."""
    db = tmp_path / "notes.db"
    content = b"these are my notes, not a database\n" * 40
    db.write_bytes(content)
    for attempt in (lambda: upgrade_db(db), lambda: Store.open(db),
                    lambda: Store.open(db, readonly=True)):
        with pytest.raises(Ens3Error, match="not an SQLite database") as err:
            attempt()
        assert "\n" not in str(err.value)
        assert db.read_bytes() == content
    assert not (tmp_path / "notes.db-wal").exists()


def test_foreign_sqlite_database_is_refused_untouched(tmp_path: Path) -> None:
    """An SQLite file of some other program (tables, no alembic_version) is not adopted."""
    db = tmp_path / "other.db"
    with closing(sqlite3.connect(db)) as conn:
        conn.execute("CREATE TABLE runs (x)")
        conn.commit()
    content = db.read_bytes()
    with pytest.raises(Ens3Error, match="not an ens3 database"):
        Store.open(db)
    assert db.read_bytes() == content


def test_newer_revision_is_refused_untouched(tmp_path: Path) -> None:
    """A DB stamped by a newer ens3 (unknown revision) is refused, not 'downgraded' or changed."""
    db = tmp_path / "ens3.db"
    upgrade_db(db)
    with closing(sqlite3.connect(db)) as conn:
        conn.execute("UPDATE alembic_version SET version_num = '9999_future'")
        conn.commit()
    content = db.read_bytes()
    for attempt in (lambda: upgrade_db(db), lambda: Store.open(db),
                    lambda: Store.open(db, readonly=True)):
        with pytest.raises(Ens3Error, match="9999_future"):
            attempt()
    assert db.read_bytes() == content


def test_readonly_open_never_creates_a_file(tmp_path: Path) -> None:
    """Opening a missing DB read-only is an error and leaves no empty DB behind."""
    db = tmp_path / "missing.db"
    with pytest.raises(Ens3Error, match="no such database"):
        Store.open(db, readonly=True)
    assert not db.exists()


def test_readonly_open_of_an_old_schema_asks_for_an_upgrade(tmp_path: Path) -> None:
    """A DB not at head cannot be opened read-only: the message names `ens3 db upgrade`."""
    db = tmp_path / "empty.db"
    db.touch()
    with pytest.raises(Ens3Error, match="ens3 db upgrade"):
        Store.open(db, readonly=True)
    assert db.read_bytes() == b""


def test_missing_directory_is_a_clear_error(tmp_path: Path) -> None:
    """Creating a DB in a directory that does not exist fails with one line, creating nothing."""
    with pytest.raises(Ens3Error, match="does not exist"):
        Store.open(tmp_path / "nope" / "ens3.db")
    assert not (tmp_path / "nope").exists()
