"""`ens3 ui` refuses what it cannot serve with one line and exit code 2, before listening.

In-process (``ens3.cli.main.main`` with its argv): the same entry point as the console script,
without the start-up cost of a child process."""

from __future__ import annotations

import socket
import sys
from pathlib import Path

import pytest

from ens3.cli.main import main


def _ens3(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str]:
    """(exit code, stderr) of ``ens3 ARGS``."""
    argv = sys.argv
    sys.argv = ["ens3", *args]
    try:
        main()
        code = 0
    except SystemExit as exc:
        code = int(exc.code or 0)
    finally:
        sys.argv = argv
    return code, capsys.readouterr().err


def test_a_missing_or_foreign_database_is_one_line(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """A database that is not there, or a file that is not an ens3 database (left as it was)."""
    code, err = _ens3(capsys, "ui", str(tmp_path / "nope.sqlite"), "--port", "0")
    assert code == 2
    assert err == f"ens3: error: {tmp_path / 'nope.sqlite'}: no such database\n"
    text = tmp_path / "notes.sqlite"
    text.write_text("hello")
    code, err = _ens3(capsys, "ui", str(text), "--port", "0")
    assert code == 2 and err.count("\n") == 1
    assert err.startswith(f"ens3: error: {text}: not an SQLite database")
    assert text.read_text() == "hello"


def test_a_taken_port_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    """The port is bound before anything else starts: a taken one is named, exit 2."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        code, err = _ens3(capsys, "ui", "--port", str(port))
    assert code == 2 and err.count("\n") == 1
    assert err.startswith(f"ens3: error: --host/--port: cannot listen on 127.0.0.1:{port}: ")
