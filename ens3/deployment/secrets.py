"""Where this user's secrets live, and how they are written: never readable by anyone else.

The ground floor of ``deployment``: ``zenoh_config`` (finding a local run's secret), ``exposure``
(making one) and ``pki`` (keys) all write or find secrets here, and import nothing of each other.
Whether an endpoint is loopback is ``locators``' to say (by address, not by spelling).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from ens3.deployment.locators import is_loopback

__all__ = ["is_loopback", "private_dirs", "secret_dir", "secret_for", "write_private"]


def secret_dir() -> Path:
    """This user's private directory for run secrets ($XDG_RUNTIME_DIR, else ~/.cache)."""
    base = os.environ.get("XDG_RUNTIME_DIR") or str(Path.home() / ".cache")
    path = Path(base) / "ens3"
    path.mkdir(mode=0o700, parents=True, exist_ok=True)
    os.chmod(path, 0o700)
    return path


def secret_for(endpoints: Sequence[str]) -> Path | None:
    """The client config holding the secret of a local run on one of these loopback
    endpoints, if this user started one."""
    for e in endpoints:
        if e.startswith("tcp/") and is_loopback(e):
            path = secret_dir() / f"run-{e.rsplit(':', 1)[-1]}.json5"
            if path.is_file():
                return path
    return None


def private_dirs(path: Path) -> None:
    """Make ``path`` and its missing parents, each 0700 whatever the umask (``mkdir``'s mode
    is masked by it: under ``umask 000`` credential directories came out 0777)."""
    missing = []
    while not path.exists():
        missing.append(path)
        path = path.parent
    for d in reversed(missing):
        d.mkdir(mode=0o700)
        os.chmod(d, 0o700)


def write_private(path: Path, data: bytes) -> None:
    """Write a secret: created 0600 (never world-readable, not even for an instant), in
    directories made 0700."""
    private_dirs(path.parent)
    tmp = path.with_name(path.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        os.write(fd, data)
    finally:
        os.close(fd)
    os.chmod(tmp, 0o600)
    tmp.replace(path)
