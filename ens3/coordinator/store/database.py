"""Opening the SQLite file safely: pragmas, BEGIN IMMEDIATE, and Alembic upgrades (docs/design.md §6).

* Every connection runs WAL, ``synchronous=FULL`` (a committed generation survives a power cut),
  a busy timeout (a reader or a second writer waits instead of failing) and foreign keys.
* pysqlite's own transaction handling is switched off (``isolation_level = None``) and the
  engine's ``begin`` event emits BEGIN itself — the recipe in SQLAlchemy's SQLite dialect docs,
  "Enabling Non-Legacy SQLite Transactional Modes". Writes use ``BEGIN IMMEDIATE`` so the write
  lock is taken up front (no deadlock-prone lock upgrade half way through a transaction);
  reads use a deferred BEGIN, so a multi-statement read sees one snapshot.
* A storage fault (full disk, read-only file or directory, I/O error, the lock not had within
  the busy timeout) becomes a :class:`StorageFault`: one line, exit 2. Every store call is one
  transaction, so the fault rolls back whole and the run resumes where the file says.
* Read-only opens use ``mode=ro``, and ``immutable=1`` where the file's directory cannot be
  written (a read-only filesystem: SQLite could not create the WAL index there).
* Before anything touches a file it is checked with a read-only stdlib connection: a file that is
  not SQLite, a foreign SQLite database, or one at a revision this code does not know is refused
  with one line (``Ens3Error``) and left byte for byte as it was.
"""

from __future__ import annotations

import fcntl
import importlib.resources
import os
import sqlite3
from collections.abc import Iterator
from contextlib import closing, contextmanager
from functools import partial
from pathlib import Path
from typing import Any
from urllib.parse import quote

from alembic import command
from alembic.config import Config
from alembic.script import ScriptDirectory
from sqlalchemy import Connection, Engine, create_engine, event
from sqlalchemy.engine import URL, ExceptionContext

from ens3.common.errors import Ens3Error
from ens3.coordinator.store.repair import refuse_poisoned

BUSY_TIMEOUT_S = 10.0
BEGIN_OPTION = "ens3_begin"  # execution option read by the begin hook: "IMMEDIATE" or "DEFERRED"
SQLITE_MAGIC = b"SQLite format 3\x00"
# Alembic's scripts are data to the store: found by name, not imported (their env.py imports the
# store's models, and an import here would close a circle store -> migrations -> store).
MIGRATIONS_DIR = Path(str(importlib.resources.files("ens3.migrations"))).resolve()
# SQLite primary result codes that mean the storage, not the statement, failed.
_FAULTS = {5: "the database is locked by another process", 6: "a table is locked",
           8: "the database is read-only", 10: "disk I/O error", 13: "the disk is full",
           14: "cannot open the database file"}


class StorageFault(Ens3Error):
    """The file cannot be written (or read) now; nothing of the failed transaction is kept."""


def make_engine(path: Path, readonly: bool = False, watched: bool = False) -> Engine:
    """An engine for the file at ``path`` with the house pragmas and explicit BEGIN
    (``watched``: see ``readonly_uri``)."""
    if readonly:  # mode=ro: SQLite itself refuses writes, and never creates the file
        url = URL.create("sqlite", database=readonly_uri(path, watched), query={"uri": "true"})
    else:
        url = URL.create("sqlite", database=str(path))
    engine = create_engine(url, connect_args={"timeout": BUSY_TIMEOUT_S})
    event.listen(engine, "connect", partial(_on_connect, readonly=readonly))
    event.listen(engine, "begin", _on_begin)
    event.listen(engine, "handle_error", partial(_storage_fault, path=path))
    return engine


def readonly_uri(path: Path, watched: bool = False) -> str:
    """``file:…?mode=ro``, plus ``immutable=1`` when the directory is not writable (a read-only
    filesystem or mount) and no WAL is left beside the file: SQLite then reads the file as it
    is, without the WAL index it could not create there. Nothing can write it meanwhile on a
    read-only mount. A WAL left behind (a writer was killed) holds committed transactions that
    ``immutable`` would ignore; plain ``mode=ro`` reads it, using the ``-shm`` left with it.
    ``watched``: ``immutable=1`` whenever no WAL holds data, writable directory or not — for a
    reader that watches the file and reopens it when a writer appears (the workbench): a
    ``mode=ro`` open in a writable directory leaves ``-wal`` and ``-shm`` files behind."""
    resolved = path.resolve()
    uri = f"file:{quote(str(resolved))}?mode=ro"
    wal = resolved.with_name(resolved.name + "-wal")
    quiet = watched or not os.access(resolved.parent, os.W_OK)
    if quiet and not (wal.exists() and wal.stat().st_size):
        uri += "&immutable=1"
    return uri


def _storage_fault(context: ExceptionContext, path: Path) -> None:
    """Turn SQLite's storage errors into one line naming the file (the caller's transaction
    has been rolled back by then)."""
    fault = fault_of(context.original_exception, path)
    if fault is not None:
        raise fault from None


def fault_of(exc: BaseException, path: Path) -> StorageFault | None:
    """The StorageFault an sqlite3 error means, or None if the statement, not the storage,
    failed (also for the store's plain-SQL hot paths, which SQLAlchemy's hook does not see)."""
    code = getattr(exc, "sqlite_errorcode", None)
    if isinstance(exc, sqlite3.Error) and code is not None and code & 0xFF in _FAULTS:
        return StorageFault(f"{path}: {_FAULTS[code & 0xFF]} ({exc}); the transaction was "
                            "rolled back, nothing half-written")
    return None


def _on_connect(dbapi_conn: Any, _record: Any, readonly: bool) -> None:
    """Per-connection pragmas; pysqlite must not emit BEGIN itself (we do, in ``_on_begin``)."""
    dbapi_conn.isolation_level = None
    with closing(dbapi_conn.cursor()) as cur:
        if not readonly:  # the journal mode is stored in the file: only the writer sets it
            cur.execute("PRAGMA journal_mode=WAL")
        cur.execute("PRAGMA synchronous=FULL")
        cur.execute(f"PRAGMA busy_timeout={int(BUSY_TIMEOUT_S * 1000)}")
        cur.execute("PRAGMA foreign_keys=ON")
        if readonly:
            cur.execute("PRAGMA query_only=ON")


def _on_begin(conn: Connection) -> None:
    """Emit BEGIN IMMEDIATE for write transactions, a deferred BEGIN otherwise."""
    mode = conn.get_execution_options().get(BEGIN_OPTION, "DEFERRED")
    conn.exec_driver_sql(f"BEGIN {mode}")


def writer(engine: Engine) -> Engine:
    """The same engine (same pool) whose transactions start with BEGIN IMMEDIATE."""
    return engine.execution_options(**{BEGIN_OPTION: "IMMEDIATE"})


# ---- file checks and upgrades -------------------------------------------------------------------


def alembic_config(connection: Connection | None = None) -> Config:
    """An Alembic config built in code, pointing at the installed ``migrations`` package."""
    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS_DIR))
    cfg.attributes["connection"] = connection
    return cfg


def head_revision() -> str:
    """The newest revision this code knows."""
    head = ScriptDirectory.from_config(alembic_config()).get_current_head()
    assert head is not None, "ens3/migrations/versions holds no revision"
    return head


def _known_revisions() -> set[str]:
    return {s.revision for s in ScriptDirectory.from_config(alembic_config()).walk_revisions()}


def current_revision(path: Path, watched: bool = False) -> str | None:
    """The file's Alembic revision; None for a missing or empty database. Never writes."""
    if not path.exists() or (path.is_file() and path.stat().st_size == 0):
        return None
    if not path.is_file():
        raise Ens3Error(f"{path}: not a file")
    with path.open("rb") as f:
        if f.read(len(SQLITE_MAGIC)) != SQLITE_MAGIC:
            raise Ens3Error(f"{path}: not an SQLite database")
    try:
        return _read_revision(path, watched)
    except sqlite3.DatabaseError as exc:
        raise Ens3Error(f"{path}: cannot read the database: {exc}") from None


def _read_revision(path: Path, watched: bool = False) -> str | None:
    uri = readonly_uri(path, watched)
    with closing(sqlite3.connect(uri, uri=True, timeout=BUSY_TIMEOUT_S)) as conn:
        tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if not tables:
            return None
        if "alembic_version" not in tables:
            raise Ens3Error(f"{path}: not an ens3 database (it has tables but no alembic_version)")
        row = conn.execute("SELECT version_num FROM alembic_version").fetchone()
    return None if row is None else str(row[0])


def check_revision(path: Path, revision: str | None) -> None:
    """Refuse a database written by a newer ens3 (a revision this code has never heard of)."""
    if revision is not None and revision not in _known_revisions():
        raise Ens3Error(
            f"{path}: database is at schema revision {revision!r}, unknown to this ens3 "
            f"(newest known: {head_revision()!r}); upgrade ens3"
        )


def upgrade_engine(engine: Engine, path: Path) -> tuple[str | None, str]:
    """Upgrade the database behind ``engine`` to head in one transaction; (before, after)."""
    before = current_revision(path)
    check_revision(path, before)
    if before != head_revision():
        with writer(engine).begin() as conn:
            command.upgrade(alembic_config(conn), "head")
    return before, head_revision()


def upgrade_db(path: Path | str, check_poison: bool = True) -> tuple[str | None, str]:
    """``ens3 db upgrade DB``: bring (or create) the file at ``path`` to the newest schema.
    With ``check_poison``, refuse (one line) a file holding a run an older ens3 let be
    poisoned (``ens3.coordinator.store.repair``): opening it to write means going on with it."""
    path = Path(path)
    if not path.parent.is_dir():
        raise Ens3Error(f"{path}: directory {path.parent} does not exist")
    current_revision(path)  # refuse a non-SQLite file before the engine opens (and WALs) it
    engine = make_engine(path)
    try:
        revisions = upgrade_engine(engine, path)
    finally:
        engine.dispose()
    if check_poison:
        refuse_poisoned(path, readonly_uri(path))
    return revisions


def open_readonly(path: Path, watched: bool = False) -> Engine:
    """Check ``path`` is an ens3 database at head and return a read-only engine on it
    (``watched``: see ``readonly_uri``)."""
    if not path.is_file():
        raise Ens3Error(f"{path}: no such database")
    revision = current_revision(path, watched)
    check_revision(path, revision)
    if revision != head_revision():
        raise Ens3Error(
            f"{path}: database is at schema revision {revision!r}, not {head_revision()!r}; "
            f"run `ens3 db upgrade {path}`"
        )
    return make_engine(path, readonly=True, watched=watched)


@contextmanager
def exclusive_use(path: Path, what: str = "run") -> Iterator[None]:
    """Hold an exclusive advisory lock (flock) on the database file for the duration, so a
    second process cannot drive the same runs at the same time; Ens3Error if one does already.

    flock locks are independent of SQLite's POSIX record locks on Linux. The descriptor is
    closed when the context ends, which must be after every SQLite connection of this
    process to the file is closed (closing any descriptor of a file drops the process's
    POSIX locks on it)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise Ens3Error(f"{path}: in use by another ens3 {what} (still running?): let it "
                            "finish or stop it first") from None
        yield
    finally:
        os.close(fd)
