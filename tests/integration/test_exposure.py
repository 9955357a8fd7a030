"""Secure by default: no coordinator listens off loopback in the clear unless told to, loudly;
a local run's workers hold a per-run secret, so another local user cannot join the run."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from ens3.common.errors import Ens3Error
from ens3.deployment.exposure import check_exposure
from ens3.deployment.plan import init as deployment_init
from tests.integration.helpers import (
    TINY,
    count,
    ens3,
    free_port,
    start,
    stop,
    stranger_answers,
    wait_for,
)

pytestmark = pytest.mark.slow


def test_listening_off_loopback_needs_tls_and_mutual_auth(
        tmp_path: Path, cli: Any, capsys: pytest.CaptureFixture[str]) -> None:
    """tcp/ off loopback, or tls/ without mTLS, is refused in one line (exit 2) before any DB
    is made; --insecure runs it but says so; loopback and the deploy config pass."""
    out = cli("coordinator", str(TINY), "--db", str(tmp_path / "x.sqlite"),
              "--listen", "tcp/0.0.0.0:7447")
    assert out.returncode == 2 and "is not encrypted" in out.stderr and "--insecure" in out.stderr
    assert out.stderr.count("\n") == 1 and not (tmp_path / "x.sqlite").exists()
    with pytest.raises(Ens3Error, match="mutual TLS"):
        check_exposure(["tls/0.0.0.0:7447"], None, insecure=False)
    check_exposure(["tcp/127.0.0.1:7447", "tcp/[::1]:7447"], None, insecure=False)
    deployment_init(tmp_path / "d", ["198.18.0.1"])
    check_exposure([], tmp_path / "d/coordinator/zenoh.json5", insecure=False)
    capsys.readouterr()
    check_exposure(["tcp/0.0.0.0:7447"], None, insecure=True)  # allowed, but said loudly
    assert "WARNING: --insecure" in capsys.readouterr().err


def test_a_local_run_cannot_be_joined_without_its_secret(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """`ens3 run` listens on loopback with a per-run secret: the same user's `ens3 status`
    finds it and is answered; another user (who cannot read this user's secret directory)
    gets no status and no job on the same port; the run completes."""
    db, port = tmp_path / "r.sqlite", free_port()
    run = start("run", str(TINY), "-n", "1", "--db", str(db), "--port", str(port),
                "--generations", "12", log=tmp_path / "run.log")
    try:
        wait_for(lambda: count(db, "SELECT count(*) FROM jobs") > 0)
        mine = ens3("status", "--connect", f"tcp/127.0.0.1:{port}", check=False)
        monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path / "another-user"))
        answers, leases = stranger_answers(port)
        assert run.wait(120) == 0, (tmp_path / "run.log").read_text()
    finally:
        stop(run)
    assert answers == [] and leases == []
    assert mine.returncode == 0 and "generation" in mine.stdout, mine.stderr
    assert count(db, "SELECT count(*) FROM generations WHERE completed_at IS NOT NULL") == 12
