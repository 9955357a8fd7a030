"""The one way tests run the ``ens3`` command: :func:`ens3`, through its real entry point.

In this process by default (``main(argv)`` with stdout and stderr captured: no start-up cost,
what a terminal user sees, exit code included), or ``process=True`` in a child process
(``python -m ens3``: for what needs a process of its own — signals, a real console entry, an
environment of its own). :func:`ens3_ok` and :func:`ens3_error` add the usual checks.
"""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COMMAND = [sys.executable, "-m", "ens3"]  # the console entry in a child process
ERROR = "ens3: error: "


@dataclass
class CliResult:
    returncode: int
    stdout: str
    stderr: str


def ens3(*args: str | Path, process: bool = False, timeout: float = 120) -> CliResult:
    """Run ``ens3 ARGS`` to its end: exit code, stdout, stderr."""
    argv = [str(a) for a in args]
    if process:
        done = subprocess.run([*COMMAND, *argv], capture_output=True, text=True,
                              timeout=timeout, env=child_env())
        return CliResult(done.returncode, done.stdout, done.stderr)
    from ens3.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            main(argv)
            code = 0
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
    return CliResult(code, out.getvalue(), err.getvalue())


def ens3_ok(*args: str | Path, process: bool = False) -> str:
    """Run a command that must succeed; its stdout."""
    result = ens3(*args, process=process)
    assert result.returncode == 0, result.stderr or result.stdout
    return result.stdout


def ens3_error(*args: str | Path, process: bool = False) -> str:
    """Run a command that must fail as a user error: exit 2, one line ``ens3: error: …`` on
    stderr, no traceback; the message after the prefix."""
    result = ens3(*args, process=process)
    assert result.returncode == 2, (result.returncode, result.stderr)
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(ERROR), result.stderr
    return lines[0].removeprefix(ERROR)


def child_env() -> dict[str, str]:
    """The environment of an ens3 child process: this checkout first on the path, no COLUMNS
    (rich would wrap at the parent's width)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT)
    env.pop("COLUMNS", None)
    return env
