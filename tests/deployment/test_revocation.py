"""The revocation list a running coordinator watches (ens3/deployment/revocation.py): what
`ens3 deploy revoke` writes is read once it changes; a list that cannot be used leaves the
last good one in force; no file is nobody revoked."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from ens3.deployment import plan, revocation
from ens3.deployment.revocation import Revocations


def test_deploy_writes_the_list_beside_the_coordinators_config(tmp_path: Path) -> None:
    """init writes an empty list, revoke adds the certificate name (and keeps it)."""
    root = tmp_path / "d"
    plan.init(root, ["198.18.0.1"], workers=["w1", "w2"], operators=["op"])
    listed = revocation.beside(root / "coordinator/zenoh.json5")
    assert revocation.parse(listed.read_text()) == frozenset()
    plan.revoke(root, "w2")
    plan.revoke(root, "op")
    assert revocation.parse(listed.read_text()) == {"worker.w2", "operator.op"}
    assert os.stat(listed).st_mode & 0o077 == 0


def test_the_list_is_read_again_only_when_it_changed(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    """A change is seen at the next look (every ``every_s``); a bad line or an oversized file
    is said once and changes nothing; a removed file revokes nobody."""
    path = tmp_path / "revoked.txt"
    watch = Revocations(path, every_s=1.0)
    assert watch.refresh(now=0.0) == frozenset() and "worker.x" not in watch
    revocation.write(path, ["worker.x"])
    assert watch.refresh(now=0.5) == frozenset()  # not time to look yet
    assert watch.refresh(now=10.0) == {"worker.x"} and "worker.x" in watch
    assert "revoked worker.x" in capsys.readouterr().err
    path.write_text("worker.x\nworker.y # gone\n\n")
    assert watch.refresh(now=20.0) == {"worker.x", "worker.y"}
    path.write_text("worker.x\nnot a name/*\n")
    assert watch.refresh(now=30.0) == {"worker.x", "worker.y"}  # the last good list
    assert watch.refresh(now=40.0) == {"worker.x", "worker.y"}
    err = capsys.readouterr().err
    assert err.count("line 2 is not a certificate name") == 1, err  # said once
    path.write_bytes(b"worker.z\n" * (revocation.MAX_BYTES // 9 + 1))
    assert watch.refresh(now=50.0) == {"worker.x", "worker.y"}
    path.unlink()
    assert watch.refresh(now=60.0) == frozenset()
    assert Revocations(None).refresh() == frozenset()
