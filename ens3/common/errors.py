"""The one exception type a user sees: a clear, one-line message naming what is wrong."""

from __future__ import annotations

import sys
import tomllib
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
