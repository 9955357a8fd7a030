"""The one exception type a user sees: a clear, one-line message naming what is wrong."""

from __future__ import annotations

import argparse
import os
import sys
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn, TypeVar

from pydantic import BaseModel, ValidationError

M = TypeVar("M", bound=BaseModel)


class Ens3Error(Exception):
    """A user-facing error: bad file, bad flag, bad message. The CLI prints it and exits 2."""


def describe(exc: ValidationError) -> str:
    """The first problem pydantic found, as ``field.path: message`` on one line."""
    err = exc.errors()[0]
    where = ".".join(str(p) for p in err["loc"])
    msg = str(err["msg"]).removeprefix("Value error, ")
    return f"{where}: {msg}" if where else msg


def validated(model: type[M], data: Any, origin: str) -> M:
    """``model.model_validate(data)``, any problem one line: ``origin: field: message``."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise Ens3Error(f"{origin}: {describe(exc)}") from None


def read_text(path: Path) -> str:
    """A file's text, or one line saying why it cannot be read."""
    try:
        return path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) else "not a text file"
        raise Ens3Error(f"{path}: cannot read: {reason}") from None


def parse_toml(text: str, origin: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise Ens3Error(f"{origin}: not valid TOML: {exc}") from None
    except RecursionError:  # tomllib recurses per nesting level
        raise Ens3Error(f"{origin}: nested too deeply") from None


def fail(prog: str, message: str) -> NoReturn:
    """A user-facing failure as every entry point ends it: ``PROG: error: …`` on one line of
    stderr, exit 2."""
    print(f"{prog}: error: {' '.join(message.split())}", file=sys.stderr)
    sys.exit(2)


def script_main(main: Callable[[], None], name: str) -> None:
    """Run a script of experiments/ as the CLI runs a command: an Ens3Error is one line
    (:func:`fail`), never a traceback, and so is a file it cannot write; output cut short by a
    closed pipe (``| head``) ends it quietly."""
    try:
        main()
    except Ens3Error as exc:
        fail(name, str(exc))
    except BrokenPipeError:
        # Python would report the pipe again when it flushes stdout at exit: point it at
        # /dev/null first (the recipe of the `signal` module's documentation).
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        sys.exit(1)
    except OSError as exc:  # a file the script writes: a missing folder, a full disk
        fail(name, f"{exc.filename}: {exc.strerror}" if exc.filename else str(exc))


class ScriptParser(argparse.ArgumentParser):
    """argparse for the scripts of experiments/: a bad flag is one line and exit 2, as in the
    CLI (argparse's own way is a usage block, then the error)."""

    def error(self, message: str) -> NoReturn:
        fail(self.prog, f"{message} (see --help)")


def int_in(lo: int, hi: int) -> Callable[[str], int]:
    """An argparse ``type``: an integer from ``lo`` to ``hi``, or argparse's error naming it."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{value} is not from {lo} to {hi}")
        return value

    return parse
