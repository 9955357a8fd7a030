"""The ``ens3`` command, built by :func:`build_app`; each command group is a module of this
package with a ``register(app)`` function, listed in :data:`MODULES` in `ens3 --help` order.

Every user-facing failure — an :class:`Ens3Error`, or a usage error (unknown flag, missing
argument, bad value) — is printed as one line ``ens3: error: …`` with exit code 2, never a
traceback or a boxed panel. A signal handler a command installs is restored when it ends
(:func:`signals_handled`).
"""

from __future__ import annotations

import _thread
import importlib
import signal
import sys
import threading
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import typer

from ens3.common.errors import Ens3Error, fail

MODULES = tuple(f"{group}_commands" for group in (
    "service", "campaign", "sim", "analysis", "transfer", "robot", "ui", "deploy", "suite"))

# typer's usage errors are click's ClickException (vendored by typer ≥ 0.20, plain click before):
# found through a public subclass so either layout works.
_CLICK_ERROR: type[Exception] = next(
    c for c in typer.BadParameter.__mro__ if c.__name__ == "ClickException")


def build_app() -> typer.Typer:
    """A new ``ens3`` app with every command group registered."""
    app = typer.Typer(
        name="ens3",
        help="Evolve recurrent neuro-controllers for Khepera robots with ENS³.",
        no_args_is_help=True,
        add_completion=False,
        pretty_exceptions_enable=False,
    )
    for name in MODULES:
        importlib.import_module(f"ens3.cli.{name}").register(app)
    return app


def main(argv: Sequence[str] | None = None) -> None:
    """Console entry point: run the app; known errors and usage errors → one line, exit 2."""
    app = build_app()
    try:
        with interrupts_redelivered():
            code = app(args=list(sys.argv[1:] if argv is None else argv), prog_name="ens3",
                       standalone_mode=False)
    except Ens3Error as exc:
        _fail(str(exc))
    except _CLICK_ERROR as exc:
        _usage_error(exc)
    except (KeyboardInterrupt, typer.Abort):
        print("ens3: interrupted (a run resumes with `ens3 run --resume DB`)", file=sys.stderr)
        sys.exit(130)
    sys.exit(code if isinstance(code, int) else 0)


def _fail(message: str) -> None:
    fail("ens3", message)


def _usage_error(exc: Any) -> None:
    ctx = getattr(exc, "ctx", None)
    if type(exc).__name__ == "NoArgsIsHelpError" and ctx is not None:
        print(ctx.get_help())  # `ens3` or `ens3 plot` alone: the help, as before
        sys.exit(2)
    where = ctx.command_path.removeprefix("ens3").strip() if ctx is not None else ""
    hint = f" (see `ens3 {where} --help`)" if where else " (see `ens3 --help`)"
    _fail(f"{where + ': ' if where else ''}{exc.format_message()}{hint}")


@contextmanager
def signals_handled(signals: Iterable[signal.Signals],
                    handler: Callable[..., Any]) -> Iterator[None]:
    """Install ``handler`` for ``signals`` for the duration; the previous handlers after."""
    old = {s: signal.signal(s, handler) for s in signals}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


@contextmanager
def interrupts_redelivered() -> Iterator[None]:
    """Ctrl-C (or SIGTERM through :func:`raise_interrupt`) stops the command even when it
    lands while a finaliser runs: Python prints a KeyboardInterrupt raised in a ``__del__`` or
    a weakref callback and drops it, and the command would go on as if nothing had happened
    (a run then finished instead of being saved 'interrupted'). For the duration such a
    dropped interrupt is raised again in the main thread, at its next bytecode, unprinted."""
    previous = sys.unraisablehook

    def hook(unraisable: Any) -> None:
        if unraisable.exc_type is KeyboardInterrupt:
            # from another thread, a moment later: the main thread is out of the finaliser (and
            # of this hook, where the SIGINT handler would run at once and be dropped again)
            later = threading.Timer(0.01, _thread.interrupt_main)
            later.daemon = True
            later.start()
        else:
            previous(unraisable)

    sys.unraisablehook = hook
    try:
        yield
    finally:
        sys.unraisablehook = previous


def raise_interrupt(*_: object) -> None:
    """A signal handler turning SIGTERM into Ctrl-C, so both save a run the same way."""
    raise KeyboardInterrupt


if __name__ == "__main__":
    main()
