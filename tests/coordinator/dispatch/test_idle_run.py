"""A run whose thread is not serving never holds a worker's lease query (issue 35: a campaign's
generations waited minutes). Workers ask every run they know in turn; a run between two
generations (its thread breeding) or past its last one used to leave the query in its inbox
until its next ``wait``, so each such run cost every worker its query's whole timeout, and a
lease answered that late sat out its lease with the asker gone. Real zenoh on loopback, a
real SQLite store."""

from __future__ import annotations

import threading
import time
from pathlib import Path

from ens3.common import keys
from ens3.common.messages import LeaseReply, LeaseRequest, decode, encode
from ens3.coordinator.dispatch.dispatcher import DispatchSettings, ZenohDispatcher
from ens3.coordinator.store.sqlite import Store
from ens3.deployment.zenoh_config import make_config, open_session
from ens3.worker.pool import free_loopback_port
from tests.coordinator.dispatch.harness import RUN_KEY, Peer, _sim_version, start_run, wait_for

SETTINGS = DispatchSettings(verify=False, stale_lease_s=0.3)


class _Pair:
    """A dispatcher of a run with pending jobs that no thread serves, and a worker's session."""

    def __init__(self, db: Path) -> None:
        self.store = Store.open(db)
        self.run = start_run(self.store, 3)
        endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
        self.server = open_session(make_config(listen=[endpoint]))
        self.client = open_session(make_config(
            listen=[f"tcp/127.0.0.1:{free_loopback_port()}"], connect=[endpoint]))
        self.dispatcher = ZenohDispatcher(self.server, self.store, self.run, RUN_KEY, SETTINGS)

    def ask(self, identity: str, timeout: float) -> list[object] | None:
        """A worker's lease query: the jobs of the reply, or None if no reply came in time."""
        req = LeaseRequest(worker_id=identity, max_jobs=8, sim_version=_sim_version())
        for reply in self.client.get(keys.lease(RUN_KEY, identity), payload=encode(req),
                                     timeout=timeout):
            if reply.ok is not None:
                return list(decode(LeaseReply, bytes(reply.ok.payload.to_bytes())).jobs)
        return None

    def close(self) -> None:
        self.dispatcher.close()
        self.client.close()
        self.server.close()
        self.store.close()


def test_a_run_between_generations_answers_a_lease_at_once_with_no_job(fresh_db: Path) -> None:
    """While no thread serves the run, a lease query gets a reply at once (within a worker's
    patience, here 2 s) holding no job, and nothing is leased in the store; once the run
    serves again, the same worker is leased its jobs."""
    pair = _Pair(fresh_db)
    try:
        worker = Peer(pair.client, "worker.idle")
        worker.appear()
        assert pair.ask("worker.idle", timeout=2.0) == []
        assert pair.store.job_counts(pair.run)["leased"] == 0
        got: list[object] = []
        serving = threading.Thread(target=lambda: pair.dispatcher.serve(3.0), daemon=True)
        serving.start()

        def leased() -> bool:
            got.extend(pair.ask("worker.idle", timeout=5.0) or [])
            return bool(got)

        wait_for(leased)
        serving.join(10)
        assert len(got) == 3
    finally:
        pair.close()


def test_a_lease_query_answered_too_late_leases_nothing(fresh_db: Path) -> None:
    """A lease query that waited in the inbox past ``stale_lease_s`` (the serving thread was
    busy) is answered with no job: its asker has likely given up, and a job leased to it would
    sit out its lease. The jobs stay pending for the next asker."""
    pair = _Pair(fresh_db)
    try:
        Peer(pair.client, "worker.late").appear()
        pair.dispatcher._serving = True  # a serving thread, busy elsewhere for now
        replies: list[object] = []
        asking = threading.Thread(target=lambda: replies.append(
            pair.ask("worker.late", timeout=5.0)), daemon=True)
        asking.start()
        time.sleep(0.8)  # past stale_lease_s while queued
        pair.dispatcher.serve(0.5)
        asking.join(10)
        assert replies == [[]]
        assert pair.store.job_counts(pair.run)["leased"] == 0
        assert pair.dispatcher.counters["lease_stale"] == 1
    finally:
        pair.close()
