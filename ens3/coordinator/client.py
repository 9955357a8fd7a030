"""The zenoh client of a live run: what ``ens3 status``/``ens3 set`` and the workbench's live
panel (``ens3 ui --connect``) both send to a coordinator (docs/design.md §5).

A :data:`Query` is a function (selector, payload) → reply payloads; the CLI opens a session per
command (:func:`query`), the workbench keeps one open (:func:`open_client`) and wraps it with
:func:`session_query`. This module is the one place a client's session is opened, so the
workbench needs no zenoh and no deployment of its own (docs/design.md §1). With a client
certificate in the zenoh config (``ens3 deploy``), status and control are asked at the door of
its identity (``ens3/<run>/status/<CN>``: ``keys.asked_as``), the only key the access control
lets it ask on; without one, on the bare key (a loopback run).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ens3.common import keys
from ens3.common.errors import Ens3Error
from ens3.common.messages import ControlReply, ControlRequest, decode, encode

Query = Callable[[str, bytes | None], list[bytes]]


def open_client(connect: list[str], zenoh_config: Path | None) -> tuple[Any, str | None]:
    """A zenoh session to the coordinators at ``connect`` and the identity it asks as (its
    certificate's, None without one), its link given time to come up before the first query
    goes out; the caller closes the session."""
    from ens3.deployment.pki import config_identity
    from ens3.deployment.zenoh_config import make_config, open_session

    config = make_config(connect=connect, config_file=zenoh_config)
    asker = config_identity(config)
    session = open_session(config)
    time.sleep(0.3)
    return session, asker


def query(connect: list[str], zenoh_config: Path | None, selector: str,
          payload: bytes | None = None, timeout: float = 3.0) -> list[bytes]:
    """One query on a session opened for it (and closed after)."""
    session, asker = open_client(connect, zenoh_config)
    try:
        return session_query(session, selector, payload, timeout, asker)
    finally:
        session.close()


def session_query(session: Any, selector: str, payload: bytes | None = None,
                  timeout: float = 3.0, asker: str | None = None) -> list[bytes]:
    """Every reply's payload; a reply that is an error becomes an Ens3Error. ``asker``: the
    identity of the session's certificate, whose door status and control are asked at."""
    out = []
    for reply in session.get(keys.asked_as(selector, asker), payload=payload, timeout=timeout):
        if reply.ok is not None:
            out.append(bytes(reply.ok.payload.to_bytes()))
        elif reply.err is not None:
            raise Ens3Error(reply.err.payload.to_string())
    return out


def status_replies(ask: Query, run_key: str | None) -> list[dict[str, Any]]:
    """The status of the run ``run_key`` (every run if None), one dict per coordinator reply."""
    return [json.loads(r) for r in ask(keys.status(run_key or "*"), None)]


def send_changes(ask: Query, assignments: list[str], run_key: str | None,
                 where: str) -> ControlReply:
    """``ens3 set``: parse KEY=VALUE items, send them over the control key, return the accepted
    reply; anything else (bad item, no or several runs answering, rejected) is an Ens3Error."""
    from ens3.coordinator.steering import parse_assignments

    changes = parse_assignments(assignments)
    payload = encode(ControlRequest(changes=changes))
    replies = ask(keys.control(run_key or "*"), payload)
    if not replies:
        raise Ens3Error(f"no coordinator answered on {where}")
    if len(replies) > 1:
        raise Ens3Error("several runs answered: name one with --run")
    reply = decode(ControlReply, replies[0])
    if not reply.ok:
        raise Ens3Error(f"rejected, nothing changed: {reply.error}")
    return reply
