"""The ``ens3`` command. Each command group lives in its own module and registers on ``app``.

Every user-facing failure is an :class:`Ens3Error`: printed as one line, exit code 2.
"""

from __future__ import annotations

import sys

import typer

from ens3.common.errors import Ens3Error

app = typer.Typer(
    name="ens3",
    help="Evolve recurrent neuro-controllers for Khepera robots with ENS³.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _register() -> None:
    # Imported for their side effect: each module adds its commands to ``app``, in the
    # order `ens3 --help` lists them.
    import importlib

    for name in ("service", "campaign", "sim", "analysis", "transfer", "robot", "ui"):
        importlib.import_module(f"ens3.cli.{name}")


def main() -> None:
    """Console entry point: run the app, turn known errors into one line and exit code 2.

    Usage errors (unknown flag, missing argument) are typer's own: also exit code 2.
    """
    _register()
    try:
        app()
    except Ens3Error as exc:
        print(f"ens3: error: {exc}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print("ens3: interrupted (a run resumes with `ens3 coordinator --resume DB`)",
              file=sys.stderr)
        sys.exit(130)


if __name__ == "__main__":
    main()
