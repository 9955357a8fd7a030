"""A door per identity (issue 35, item 3), the pure rules: whose request a key names, the
operators' own room in the inbox and their lane served first; beside the real thing in
tests/coordinator/dispatch/test_status_door.py and tests/deploy/test_status_flood.py."""

from __future__ import annotations

import queue

import pytest

from ens3.common import keys
from ens3.coordinator.dispatch.admission import Door, Inbox, door_identity


def test_a_status_or_control_query_is_admitted_as_the_identity_its_key_ends_in() -> None:
    """`status/<CN>` and `control/<CN>` are that identity's door; the bare key (a loopback run
    without certificates) is the shared `~status`/`~control`; a wildcard names nobody."""
    assert door_identity("status", keys.status("r", "operator.op")) == "operator.op"
    assert door_identity("status", keys.status("*", "worker.w1")) == "worker.w1"
    assert door_identity("control", keys.control("r", "operator.op")) == "operator.op"
    assert door_identity("status", keys.status("r")) == "~status"
    assert door_identity("control", keys.control("*")) == "~control"
    for bad in ("ens3/r/status/*", "ens3/r/status/**", "ens3/r/status/a$b"):
        assert door_identity("status", bad) is None, bad
    assert door_identity("lease", keys.lease("r", "worker.w1")) == "worker.w1"
    assert keys.asked_as(keys.status("*"), "operator.op") == "ens3/*/status/operator.op"
    assert keys.asked_as(keys.control("r"), None) == "ens3/r/control"
    assert keys.asked_as(keys.lease("r", "w"), "operator.op") == keys.lease("r", "w")


def test_a_flooder_spends_its_own_bucket_not_the_operators() -> None:
    """2,000 status queries from a worker identity in one second: it gets its burst and its
    rate, the operator asking meanwhile gets every one of its queries in."""
    door = Door()
    flood = [door.admit("worker.flood", 10, now=i / 2000) for i in range(2000)]
    assert flood.count(None) < 400  # its burst and its rate, not its flood
    for i in range(10):
        t = i / 10
        assert door.admit("operator.op", 10, now=t) is None
        door.done("operator.op", 10)


def test_operators_have_room_when_the_inbox_is_full_and_go_first() -> None:
    """A full inbox (workers' requests) still admits an operator's up to its own bound; the
    inbox hands out an operator's request before anything that arrived earlier."""
    door = Door(messages=4, peer_messages=100, rate=1e9, burst=1e9, operator_messages=2)
    assert [door.admit(f"worker.w{i}", 1, now=0.0) for i in range(5)] == [None] * 4 + [
        "inbox_full"]
    assert [door.admit("operator.op", 1, now=0.0) for _ in range(3)] == [None, None,
                                                                           "inbox_full"]
    door.done("operator.op", 1)
    assert door.admit("operator.op", 1, now=0.0) is None
    inbox = Inbox()
    for i in range(3):
        inbox.put(("lease", f"worker.w{i}", 1, i))
    inbox.put(("presence", "", 0, "token"))
    inbox.put(("status", "operator.op", 1, "op"))
    assert [inbox.get(timeout=0.1)[3] for _ in range(5)] == ["op", 0, 1, 2, "token"]
    with pytest.raises(queue.Empty):
        inbox.get(timeout=0.01)
    with pytest.raises(queue.Empty):
        inbox.get_nowait()
