"""Storage faults: a full disk, a read-only file, a lock not had — one line, exit 2, and the run
resumes to the lineage it would have had. Read-only commands work on a read-only filesystem.

The full disk is a small tmpfs and the read-only filesystem a read-only bind mount: both need
root (CI runs as root); elsewhere these tests skip with the reason.
"""

from __future__ import annotations

import os
import shutil
import sqlite3
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

from ens3.coordinator.store import database
from ens3.coordinator.store.database import StorageFault
from ens3.coordinator.store.sqlite import Store
from tests.integration.helpers import TINY, canonical_lineage, ens3

pytestmark = pytest.mark.slow
ROOT = os.geteuid() == 0


def _mount(*args: str) -> None:
    subprocess.run(["mount", *args], check=True, capture_output=True)


@contextmanager
def tmpfs(where: Path, size: str) -> Iterator[Path]:
    if not ROOT:
        pytest.skip("needs root to mount a small tmpfs (a full disk)")
    where.mkdir()
    try:
        _mount("-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where))
    except subprocess.CalledProcessError as exc:
        pytest.skip(f"cannot mount a tmpfs here: {exc.stderr.strip()}")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)


@contextmanager
def read_only(where: Path) -> Iterator[Path]:
    if not ROOT:
        pytest.skip("needs root for a read-only bind mount")
    try:
        _mount("--bind", str(where), str(where))
        _mount("-o", "remount,ro,bind", str(where))
    except subprocess.CalledProcessError as exc:
        pytest.skip(f"cannot bind-mount read-only here: {exc.stderr.strip()}")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)


def one_line(out: Any, what: str) -> None:
    assert out.returncode == 2, out.stderr
    lines = [ln for ln in out.stderr.splitlines() if ln.startswith("ens3: error:")]
    assert len(lines) == 1 and what in lines[0], out.stderr
    assert "Traceback" not in out.stderr


def test_full_disk_is_one_line_and_the_run_resumes_to_its_lineage(
        tmp_path: Path, inline_reference: Path) -> None:
    """The disk fills mid-run (with a zenoh worker; 600 kB fill in generation 1): exit 2, one
    line; after making room the resumed run has the lineage of an undisturbed one."""
    with tmpfs(tmp_path / "small", "600k") as small:
        db = small / "full.sqlite"
        out = ens3("run", str(TINY), "-n", "1", "--db", str(db), check=False)
        one_line(out, "the disk is full")
        _mount("-o", "remount,size=64M", str(small))
        ens3("run", "--resume", str(db), "-n", "1")
        assert canonical_lineage(db) == canonical_lineage(inline_reference)


def test_read_only_file_is_one_line_and_read_commands_work_read_only(
        tmp_path: Path, inline_reference: Path, cli: Any) -> None:
    """On a read-only filesystem: `ens3 runs` and `ens3 best` read the DB (mode=ro, and
    immutable when no WAL is left — with a WAL left they still see its last commit); resuming
    the run there is one line, exit 2, and the file is unchanged."""
    d = tmp_path / "ro"
    d.mkdir()
    db = d / "r.sqlite"
    shutil.copy(inline_reference, db)
    writer = sqlite3.connect(db)  # a writer that has not checkpointed: the change is in the WAL
    writer.execute("UPDATE runs SET status = 'interrupted'")
    writer.commit()
    with read_only(d):
        assert "interrupted" in cli("runs", str(db)).stdout
    writer.close()  # checkpointed: no WAL left, so the read-only open is immutable
    before = db.read_bytes()
    with read_only(d):
        assert "interrupted" in cli("runs", str(db)).stdout
        assert "individual" in cli("best", str(db)).stdout
        one_line(cli("run", "--resume", str(db), "--inline"), str(db))
    assert db.read_bytes() == before


def test_a_lock_not_had_is_a_storage_fault(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Another process holding the write lock past the busy timeout: StorageFault (one line),
    and nothing of the failed write is kept."""
    monkeypatch.setattr(database, "BUSY_TIMEOUT_S", 0.2)
    path = tmp_path / "l.sqlite"
    with Store.open(path) as store:
        other = sqlite3.connect(path, isolation_level=None)
        other.execute("BEGIN IMMEDIATE")
        with pytest.raises(StorageFault, match="locked"):
            store.create_run("x", {}, 1, "t", {})
        other.execute("ROLLBACK")
        other.close()
        assert store.runs() == []
