"""The revocation list a running coordinator watches (docs/deploy.md, "Revoking one").

zenoh reads its access control once, when the session starts: a revoked certificate's
sessions would go on leasing until the coordinator restarts. So ``ens3 deploy revoke`` also
writes ``revoked.txt`` beside the coordinator's ``zenoh.json5`` — one certificate common name
a line, ``#`` comments — and the coordinator started with that config looks at the file about
once a second (a ``stat``; it is read again only when it changed). The dispatcher drops every
lease, submit and query of a listed identity and gives its leases back at once.

A list that cannot be read or holds a line that is no identity is not applied: the last good
list stays in force (one line says why), so a half-copied file revokes nothing by mistake and
un-revokes nobody. No file is an empty list.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from collections.abc import Iterable
from pathlib import Path

from ens3.common import keys
from ens3.deployment.secrets import write_private

FILE = "revoked.txt"
EVERY_S = 1.0  # how often the file is looked at
MAX_BYTES = 1024 * 1024  # a list longer than this is not read (8,000 names fit in 1 MiB)


def beside(config_file: str | Path) -> Path:
    """Where the revocation list of the coordinator with this zenoh config lives."""
    return Path(config_file).parent / FILE


def parse(text: str) -> frozenset[str]:
    """The identities of a list; ValueError naming the first line that is none."""
    names = set()
    for n, line in enumerate(text.splitlines(), 1):
        name = line.split("#", 1)[0].strip()
        if not name:
            continue
        if not keys.valid_identity(name):
            raise ValueError(f"line {n} is not a certificate name: {line[:80]!r}")
        names.add(name)
    return frozenset(names)


def write(path: Path, names: Iterable[str]) -> None:
    """Write the list (whole, by rename: a watcher never reads half of it)."""
    body = "# ens3 deploy: revoked certificate names, one a line\n" + "".join(
        f"{n}\n" for n in sorted(set(names)))
    write_private(path, body.encode())


class Revocations:
    """The revoked identities of ``path`` (None: nobody is ever revoked), as of the last
    ``refresh``. ``names`` is replaced whole, so other threads may read it any time."""

    def __init__(self, path: Path | None, every_s: float = EVERY_S):
        self.path, self.every_s = path, every_s
        self.names: frozenset[str] = frozenset()
        self._seen: tuple[int, int, int] | None = None  # (inode, size, mtime) last looked at
        self._next = 0.0
        self._lock = threading.Lock()
        if path is not None:  # in force from the start
            self._look(path)

    def __contains__(self, identity: object) -> bool:
        return identity in self.names

    def refresh(self, now: float | None = None) -> frozenset[str]:
        """Look at the file if it is time to (and read it if it changed); the names."""
        now = time.monotonic() if now is None else now
        if self.path is None or now < self._next:
            return self.names
        with self._lock:
            if now >= self._next:
                self._next = now + self.every_s
                self._look(self.path)
        return self.names

    def _look(self, path: Path) -> None:
        try:
            st = os.stat(path)
        except FileNotFoundError:
            self._seen, self.names = None, frozenset()
            return
        except OSError as exc:
            return _say(f"{path}: cannot be read ({exc.strerror}); the last list stays")
        stamp = (st.st_ino, st.st_size, st.st_mtime_ns)
        if stamp == self._seen:
            return
        self._seen = stamp  # a bad list is told of once, not every second
        if st.st_size > MAX_BYTES:
            return _say(f"{path}: {st.st_size} bytes, more than a revocation list may hold "
                        f"({MAX_BYTES}); the last list stays")
        try:
            names = parse(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            return _say(f"{path}: {exc}; the last list stays")
        if names != self.names:
            added = sorted(names - self.names)
            if added:
                _say(f"{path}: revoked {', '.join(added[:10])}"
                     + (f" and {len(added) - 10} more" if len(added) > 10 else ""))
            self.names = names


def _say(line: str) -> None:
    print(f"coordinator: {line}", file=sys.stderr, flush=True)
