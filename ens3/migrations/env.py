"""Alembic environment for the ens3 store.

Programmatic use (``ens3.coordinator.store.database.upgrade_db``, ``Store.open``) passes an open connection
in ``config.attributes["connection"]`` — already inside a BEGIN IMMEDIATE transaction with the
house pragmas — so the whole upgrade commits or rolls back as one. The ``alembic`` command line
(``alembic -c ens3/migrations/alembic.ini -x db=PATH upgrade head``) opens the file itself through the
same engine factory. ``render_as_batch``: SQLite has almost no ALTER, so later revisions use
Alembic's batch (copy-and-move) operations.
"""

from __future__ import annotations

from logging.config import fileConfig
from pathlib import Path
from typing import Any

from alembic import context

from ens3.coordinator.store.database import make_engine, writer
from ens3.coordinator.store.models import Base

config = context.config
target_metadata = Base.metadata
if config.config_file_name is not None and config.attributes.get("connection") is None:
    fileConfig(config.config_file_name)  # command-line use only: never reset a host's logging


def _configure(**kwargs: Any) -> None:
    context.configure(
        target_metadata=target_metadata,
        render_as_batch=True,
        transactional_ddl=True,  # our BEGIN makes SQLite DDL transactional
        **kwargs,
    )


def run_offline() -> None:
    """Emit SQL to stdout (``alembic upgrade head --sql``)."""
    _configure(url="sqlite://", literal_binds=True, dialect_opts={"paramstyle": "named"})
    with context.begin_transaction():
        context.run_migrations()


def run_online() -> None:
    """Run against the given connection, or open ``-x db=PATH`` for the command line."""
    connection = config.attributes.get("connection")
    if connection is not None:
        _configure(connection=connection)
        context.run_migrations()
        return
    db = context.get_x_argument(as_dictionary=True).get("db")
    if not db:
        raise SystemExit("alembic: pass the database as -x db=PATH")
    engine = writer(make_engine(Path(db)))
    with engine.begin() as conn:
        _configure(connection=conn)
        context.run_migrations()
    engine.dispose()


if context.is_offline_mode():
    run_offline()
else:
    run_online()
