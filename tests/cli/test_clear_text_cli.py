"""Every command that opens a zenoh session refuses clear text to anything but this host
unless --insecure, in the same one line, before it opens anything (issue 35, item 7): the
host is judged by its address (tests/deployment/test_locators.py), never by its spelling."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest

from ens3.common.errors import Ens3Error
from ens3.deployment import plan
from ens3.deployment.exposure import check_exposure
from tests.deployment.test_locators import dns  # noqa: F401  (the fake DNS fixture)
from tests.ens3cli import ens3_error
from tests.integration.helpers import TINY

HOSTILE = ["tcp/127.example.net:7447", "tcp/localhost.example.com:7447",
           "tcp/127.0.0.1.nip.io:7447", "TCP/127.EXAMPLE.NET:7447", "tcp/127.example.net",
           "tcp/[2001:db8::1]:7447", "tcp/[::1.example.net]:7447",
           "tcp/127.0.0.1@203.0.113.7:7447"]


def commands(tmp: Path, endpoint: str) -> dict[str, list[str]]:
    """Each command that opens a zenoh session, dialing ``endpoint`` in clear."""
    if not (tmp / "d").exists():
        plan.init(tmp / "d", ["198.18.0.1"], workers=[], operators=[])
        plan.add_router(tmp / "d", "a", ["198.18.0.2"])
    c = ["--connect", endpoint]
    return {
        "coordinator": ["coordinator", str(TINY), "--db", str(tmp / "x.sqlite"), *c],
        "worker": ["worker", *c],
        "robot-worker": ["robot-worker", "--port", str(tmp / "no-robot"), *c],
        "status": ["status", *c],
        "set": ["set", "generations=3", *c],
        "transfer": ["transfer", f"{tmp / 'x.sqlite'}:best", *c],
        "ui": ["ui", "--port", "0", *c],
        "router": ["router", "--zenoh-config", str(tmp / "d/routers/a/zenoh.json5"), *c],
    }


def refusals(tmp: Path, endpoint: str, names: tuple[str, ...] | None = None) -> dict[str, str]:
    """Each command's one-line refusal (``ens3_error`` checks exit 2, one line, no trace)."""
    messages = {}
    for name, argv in commands(tmp, endpoint).items():
        if names is None or name in names:
            line = ens3_error(*argv)
            assert f"--connect {endpoint}: not encrypted, and not on this host" in line, (
                name, line)
            assert "--insecure" in line, (name, line)
            messages[name] = line
    return messages


@pytest.mark.timeout(60)  # without the check, `worker` would dial on for ever
def test_every_session_command_refuses_clear_text_off_this_host(
        dns: None, tmp_path: Path) -> None:  # noqa: F811
    """coordinator, worker, robot-worker, status, set, transfer, ui --connect and router:
    exit 2, the same one line naming the endpoint and --insecure, nothing made."""
    messages = refusals(tmp_path, HOSTILE[0])
    assert len(messages) == 8 and len(set(messages.values())) == 1, messages
    assert not (tmp_path / "x.sqlite").exists()


@pytest.mark.timeout(60)
@pytest.mark.parametrize("endpoint", HOSTILE[1:])
def test_worker_status_and_set_refuse_every_hostile_spelling(
        dns: None, tmp_path: Path, endpoint: str) -> None:  # noqa: F811
    """Names spelled like loopback, upper case, no port, IPv6 in brackets, an address after
    an '@': `ens3 worker|status|set --connect` refuse each in the same line."""
    messages = refusals(tmp_path, endpoint, ("worker", "status", "set"))
    assert len(set(messages.values())) == 1, messages


def test_insecure_lets_clear_text_out_loudly(dns: None, capsys: Any) -> None:  # noqa: F811
    """--insecure allows it, with a warning; loopback in any spelling needs no flag."""
    check_exposure([], None, True, ["tcp/127.example.net:7447"])
    assert "WARNING: --insecure" in capsys.readouterr().err
    for fine in ("tcp/127.0.0.1:7447", "tcp/[::1]:7447", "TCP/LOCALHOST:7447", "tcp/localhost",
                 "tcp/box.lan:7447", "tls/203.0.113.7:7447"):
        check_exposure([], None, False, [fine])
    with pytest.raises(Ens3Error, match=re.escape("--connect tcp/half.lan:7447: not encrypted")):
        check_exposure([], None, False, ["tcp/half.lan:7447"])
