"""The job protocol's version (issue 36, item 1): a coordinator and a worker of different job
protocols refuse each other in one line, before any job is leased or misread."""

from __future__ import annotations

from pathlib import Path

import pytest

from ens3.common import keys
from ens3.common.errors import Ens3Error
from ens3.common.messages import PROTOCOL, LeaseReply, LeaseRequest, decode, encode
from ens3.coordinator.dispatch.dispatcher import lease_reply
from tests.coordinator.dispatch.harness import RUN_KEY, _sim_version, ask, served


def test_a_worker_of_another_protocol_is_refused_in_one_line(tmp_path: Path) -> None:
    """A lease request of another protocol gets one line naming both protocols and no job
    (its jobs stay pending); one of this protocol, or one naming none (an old worker of
    protocol 1, which this release still is), is served."""
    with served(tmp_path / "p.sqlite") as s:
        s.peer("worker.old")
        req = LeaseRequest(worker_id="worker.old", sim_version=_sim_version(),
                           protocol=PROTOCOL + 1)
        ok, body = ask(s.client, keys.lease(RUN_KEY, "worker.old"), encode(req))
        assert not ok
        assert f"job protocol {PROTOCOL + 1}, this coordinator {PROTOCOL}" in body.decode()
        assert "\n" not in body.decode()
        assert s.store.pending(s.run) == 4
        assert s.dispatcher.counters["version_refused"] == 1
        unnamed = encode(LeaseRequest(worker_id="worker.old", sim_version=_sim_version()))
        assert b'"protocol"' in unnamed
        bare = unnamed.replace(b',"protocol":1', b"")
        assert b"protocol" not in bare
        ok, body = ask(s.client, keys.lease(RUN_KEY, "worker.old"), bare)
        assert ok and len(decode(LeaseReply, body).jobs) == 4


def test_a_worker_refuses_a_reply_of_another_protocol() -> None:
    """The coordinator's reply names its protocol; a reply of another one fails to decode
    with one line naming both, so the worker runs none of its jobs."""
    reply = lease_reply("r", [], [])
    assert decode(LeaseReply, reply).protocol == PROTOCOL
    other = reply.replace(f'"protocol": {PROTOCOL}'.encode(), f'"protocol": {PROTOCOL + 1}'.encode())
    with pytest.raises(Ens3Error, match=f"coordinator speaks job protocol {PROTOCOL + 1}") as err:
        decode(LeaseReply, other)
    assert "\n" not in str(err.value)
