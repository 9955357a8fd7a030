"""A door per identity, through a real coordinator on loopback (no certificates, so no access
control: only the coordinator's door stands between a flooder and the operator). A peer floods
status on ``status/worker.flood`` as fast as it can while the operator asks on
``status/operator.op``: the operator is answered (each asker has its own bucket and queue), and
the flood was turned away at its own door. With one door for every asker (``~status``, as
before issue 35) the flood would spend the operator's bucket too."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import pytest

from ens3.common import keys
from ens3.deployment.zenoh_config import make_config, open_session
from tests.integration.helpers import served, wait_for
from tests.integration.test_trust import run_key

pytestmark = pytest.mark.slow


@pytest.mark.timeout(180)
def test_a_status_flood_spends_its_own_door_not_the_operators(tmp_path: Path) -> None:
    """≥ 95 % of 30 operator queries answered while a flood at several hundred a second
    (more than the 100/s an identity may ask) goes on."""
    with served(tmp_path) as run:
        key = run_key(run.db)
        operator = open_session(make_config(connect=[run.endpoint]))
        try:
            asked = keys.status(key, "operator.op")
            wait_for(lambda: any(r.ok for r in operator.get(asked, timeout=1.0)), timeout=60)
            stop, sent = threading.Event(), [0]

            def flood() -> None:
                while not stop.is_set():
                    run.session.get(keys.status(key, "worker.flood"),
                                    handler=lambda reply: None, timeout=0.5)
                    sent[0] += 1

            flooder = threading.Thread(target=flood, daemon=True)
            flooder.start()
            wait_for(lambda: sent[0] > 500, timeout=30, every=0.05)
            answered = sum(any(r.ok for r in operator.get(asked, timeout=3.0))
                           for _ in range(30))
            stop.set()
            flooder.join(10)
            status = [json.loads(r.ok.payload.to_bytes()) for r in operator.get(asked, timeout=3)
                      if r.ok]
        finally:
            operator.close()
    counters = status[0]["counters"]
    dropped = counters.get("dropped_rate_limited", 0) + counters.get(
        "dropped_peer_queue_full", 0)
    print(f"flood sent {sent[0]}; operator answered {answered} of 30; dropped {dropped}")
    # the flood was real (> 500 queries sent); how much of it reached the coordinator to be
    # turned away at its door, and how much zenoh itself dropped, varies with the machine's load
    assert sent[0] > 500
    assert answered >= 29, (answered, counters)
