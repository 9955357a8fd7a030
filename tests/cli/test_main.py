"""The ``ens3`` entry point: the app is built by a function, usage errors are one line and exit 2,
and signal handlers a command installs are put back when it ends."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ens3.cli.main import (
    build_app,
    interrupts_redelivered,
    main,
    raise_interrupt,
    signals_handled,
)
from tests.integration.helpers import TINY, query


def _main(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exit_:
        main(list(args))
    out, err = capsys.readouterr()
    return int(exit_.value.code or 0), out, err


@pytest.mark.parametrize(("args", "says"), [
    (["export", "x.sqlite"], "export: Missing argument 'individual'"),
    (["run", "--bogus"], "run: No such option: --bogus"),
    (["plot", "nope"], "plot: No such command 'nope'"),
    (["evaluate", "net.json"], "evaluate: Missing option '--world'"),
    (["run", "x.toml", "--workers", "0"], "run: Invalid value for '--workers'"),
    (["best", "x.sqlite", "--top", "many"], "best: Invalid value for '--top'"),
    (["frobnicate"], "No such command 'frobnicate'"),
])
def test_usage_errors_are_one_line_and_exit_2(
    capsys: pytest.CaptureFixture[str], args: list[str], says: str
) -> None:
    """Every usage error: exactly one stderr line ``ens3: error: …`` naming the command and the
    problem, exit code 2, nothing on stdout, no boxed panel."""
    code, out, err = _main(capsys, *args)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("ens3: error: ") and says in err, err
    assert "╭" not in err and "Usage:" not in err


def test_a_missing_argument_from_the_console_script_is_one_line(tmp_path: Path) -> None:
    """The installed command itself (not only ``main``): `ens3 export DB` without the
    individual prints one line and exits 2."""
    ens3 = Path(sys.executable).with_name("ens3")
    proc = subprocess.run([str(ens3), "export", str(tmp_path / "x.sqlite")],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.splitlines() == [
        "ens3: error: export: Missing argument 'individual'. (see `ens3 export --help`)"]


def test_the_app_is_built_by_a_function() -> None:
    """Importing the command modules registers nothing; each build_app() is a fresh, complete
    app."""
    import typer

    import ens3.cli.service_commands  # noqa: F401  (imported: must not touch any app)

    first, second = build_app(), build_app()
    assert first is not second

    def names(app: typer.Typer) -> list[str | None]:
        return [c.name or c.callback.__name__ for c in app.registered_commands if c.callback]

    assert names(first) == names(second)
    assert {"run", "coordinator", "worker", "lineage", "robot-worker"} <= set(names(first))


def test_signal_handlers_are_restored_when_a_command_ends(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """`ens3 run --inline` turns SIGTERM into an interrupt while it runs; once it has ended the
    process's own SIGTERM and SIGINT handlers are back."""
    def mine(*_: object) -> None:
        pass

    before = signal.getsignal(signal.SIGINT)
    with signals_handled([signal.SIGTERM], mine):
        db = tmp_path / "r.sqlite"
        code, out, _ = _main(capsys, "run", str(TINY), "--inline", "--generations", "1",
                             "--db", str(db))
        assert code == 0 and "run 1 finished" in out
        assert signal.getsignal(signal.SIGTERM) is mine
        assert signal.getsignal(signal.SIGINT) is before
    assert query(db, "SELECT status FROM runs") == [("finished",)]


class _SignalsWhenFinalised:
    """Sends this process SIGTERM from its finaliser: the handler's KeyboardInterrupt is
    then raised inside ``__del__``, where Python prints it and drops it."""

    def __del__(self) -> None:
        os.kill(os.getpid(), signal.SIGTERM)
        for _ in range(100):  # the handler runs at one of these bytecodes, in the finaliser
            pass


def test_an_interrupt_dropped_by_a_finaliser_is_raised_again(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """SIGTERM turned into Ctrl-C (raise_interrupt) that lands while a finaliser runs still
    stops the command: interrupts_redelivered raises it again in the main thread, and the
    dropped one is not printed (CI saw `ens3 run` finish a run it had been told to stop)."""
    with (signals_handled([signal.SIGTERM], raise_interrupt), interrupts_redelivered(),
          pytest.raises(KeyboardInterrupt)):
        _SignalsWhenFinalised()  # finalised at once: no reference is kept
        for _ in range(200):
            time.sleep(0.005)
    assert "Exception ignored" not in capsys.readouterr().err
    assert signal.getsignal(signal.SIGTERM) is not raise_interrupt


