"""Fixtures for every test directory."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

from tests.ens3cli import CliResult, ens3


def pytest_sessionstart(session: pytest.Session) -> None:
    """Compile the simulator's kernels once, before any test: on a fresh machine numba's first
    compile takes seconds, and several worker processes started at once would each do it
    (then race for the cache) inside a test's deadline. Later processes load the cache."""
    from ens3.worker.evaluate import warm_up

    warm_up()
    _ctrl_c_as_on_a_terminal()


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Tests marked ``slow`` (real processes, seconds to a minute each) first: the suite runs
    in several processes (pytest-xdist, ``make test``), and a long test left to the end would
    run alone while the other processes idle."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)  # stable: else as found
    for item in items:  # their session fixtures (a live run, a run DB) are built once, not per process
        folder = Path(str(item.path)).parent.name
        if folder in SHARED_FIXTURES:
            item.add_marker(pytest.mark.xdist_group(folder))


SHARED_FIXTURES = {"workbench", "analysis"}  # test folders kept in one process (--dist loadgroup)


def _ctrl_c_as_on_a_terminal() -> None:
    """Tests send Ctrl-C (SIGINT) to ens3 processes and expect what a terminal user gets. A
    background job of a non-interactive shell starts with SIGINT ignored, and children inherit
    an ignored signal: give this process Python's usual handler back, so its children start
    with the default (and install Python's handler) whatever launched the suite."""
    import signal

    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture
def cli() -> Callable[..., CliResult]:
    """The ens3 command run in this process through its real entry point (tests/ens3cli.py,
    the one way tests run it): ``cli("runs", DB)`` → exit code, stdout, stderr."""
    return ens3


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
