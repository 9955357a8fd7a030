"""Fixtures for every test directory."""

from __future__ import annotations

import shutil
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest


def pytest_sessionstart(session: pytest.Session) -> None:
    """Compile the simulator's kernels once, before any test: on a fresh machine numba's first
    compile takes seconds, and several worker processes started at once would each do it
    (then race for the cache) inside a test's deadline. Later processes load the cache."""
    from ens3.worker.evaluate import warm_up

    warm_up()
    _ctrl_c_as_on_a_terminal()


def _ctrl_c_as_on_a_terminal() -> None:
    """Tests send Ctrl-C (SIGINT) to ens3 processes and expect what a terminal user gets. A
    background job of a non-interactive shell starts with SIGINT ignored, and children inherit
    an ignored signal: give this process Python's usual handler back, so its children start
    with the default (and install Python's handler) whatever launched the suite."""
    import signal

    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


@dataclass
class CliResult:
    returncode: int
    stdout: str
    stderr: str


@pytest.fixture
def cli(capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> Callable[..., CliResult]:
    """The ens3 command run in this process (its real entry point, no child process start-up):
    ``cli("runs", DB)`` → exit code, stdout, stderr."""
    from ens3.cli.main import main

    def run(*args: str) -> CliResult:
        capsys.readouterr()
        monkeypatch.setattr(sys, "argv", ["ens3", *args])
        try:
            main()
            code = 0
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
        out = capsys.readouterr()
        return CliResult(code, out.out, out.err)

    return run


@pytest.fixture(scope="session")
def migrated_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An empty store file migrated to head, made once per session: tests copy it
    (:func:`fresh_db`) instead of running Alembic per test (seconds over a suite)."""
    from ens3.coordinator.store.sqlite import Store

    path = tmp_path_factory.mktemp("template") / "empty.sqlite"
    Store.open(path).close()
    return path


@pytest.fixture
def fresh_db(tmp_path: Path, migrated_template: Path) -> Path:
    """This test's own empty, migrated store file (``tmp_path / "ens3.db"``), a copy of
    :func:`migrated_template`."""
    path = tmp_path / "ens3.db"
    shutil.copy(migrated_template, path)
    return path
