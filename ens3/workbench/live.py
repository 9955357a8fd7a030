"""``ens3 ui --connect``: the live status of runs and steering, over one long-lived zenoh session.

The messages are the CLI's own: ``ens3.coordinator.client.status_replies`` (what ``ens3 status`` prints)
and ``ens3.coordinator.client.send_changes`` (what ``ens3 set`` sends, with its parsing of KEY=VALUE, its
validation by the coordinator and its one-line errors). Only the session differs: the CLI
opens one per command, the workbench keeps this one open while it serves.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

from ens3.common.errors import Ens3Error
from ens3.coordinator.client import open_client, send_changes, session_query, status_replies

STATUS_TIMEOUT_S = 2.0
CONTROL_TIMEOUT_S = 5.0


class Live:
    """A zenoh session to the coordinators at ``connect``; None-safe to close twice."""

    def __init__(self, connect: list[str], zenoh_config: Path | None = None):
        self.connect = connect
        self._session, self._asker = open_client(connect, zenoh_config)  # as the CLI's
        self._lock = threading.Lock()

    def _query(self, timeout: float) -> Any:
        def query(selector: str, payload: bytes | None) -> list[bytes]:
            return session_query(self._session, selector, payload, timeout, self._asker)
        return query

    def status(self, run_key: str | None) -> dict[str, Any] | None:
        """The coordinator's status of run ``run_key`` (as ``ens3 status --json``), or None if
        no coordinator answers for it (the run is over, or elsewhere)."""
        replies = status_replies(self._query(STATUS_TIMEOUT_S), run_key)
        return replies[0] if replies else None

    def steer(self, run_key: str, assignments: list[str]) -> dict[str, Any]:
        """Send ``ens3 set`` changes to run ``run_key``; what was applied from which generation.
        Ens3Error (the CLI's message) if anything is wrong."""
        if not run_key:
            raise Ens3Error("this run has no zenoh key (it was not started by a coordinator)")
        with self._lock:  # one change at a time, as one operator at a terminal
            reply = send_changes(self._query(CONTROL_TIMEOUT_S), assignments, run_key,
                                 ", ".join(self.connect))
        return {"generation": reply.generation, "applied": reply.applied}

    def close(self) -> None:
        if self._session is not None:
            self._session.close()
            self._session = None
