"""A worker that stops waiting for a lease reply names that request in its next one, so the
coordinator can give back what the lost reply leased (issue 35). Real zenoh on loopback."""

from __future__ import annotations

import queue

from ens3.common import keys
from ens3.common.messages import SCHEMA, LeaseRequest, decode
from ens3.deployment.zenoh_config import make_config, open_session
from ens3.worker.pool import free_loopback_port
from ens3.worker.sim_worker import Worker, WorkerSettings


def test_an_unanswered_lease_request_is_named_in_the_next() -> None:
    """The first lease request gets no reply (the coordinator answers nothing); the second
    carries the first's name in ``abandoned``; once a reply came, the list is empty again."""
    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    coordinator = open_session(make_config(listen=[endpoint]))
    worker_session = open_session(make_config(
        listen=[f"tcp/127.0.0.1:{free_loopback_port()}"], connect=[endpoint]))
    seen: queue.SimpleQueue[LeaseRequest] = queue.SimpleQueue()
    answered = [False, True, True]

    def on_query(q) -> None:  # type: ignore[no-untyped-def]
        seen.put(decode(LeaseRequest, q.payload.to_bytes()))
        if answered.pop(0):
            q.reply(q.key_expr, f'{{"schema": {SCHEMA}, "run": "r", "jobs": []}}'.encode())
        q.drop()

    queryable = coordinator.declare_queryable(keys.leases("r"), on_query)
    worker = Worker(worker_session, WorkerSettings(query_timeout_s=2.0).named())
    try:
        for _ in range(3):
            assert worker._lease("r") == []
        first, second, third = (seen.get(timeout=10) for _ in range(3))
        assert first.request and first.abandoned == []
        assert second.abandoned == [first.request] and second.request != first.request
        assert third.abandoned == []
    finally:
        worker.close()
        queryable.undeclare()
        worker_session.close()
        coordinator.close()
