"""The pure rules behind zero trust inside the perimeter (issue 16), beside the real thing in
tests/deploy/test_deploy.py: identities from keys, identity-bound tokens, benching a hoarder,
the door's per-identity bounds, what verification re-computes."""

from __future__ import annotations

import random

import pytest

from ens3.common import keys
from ens3.common.errors import Ens3Error
from ens3.common.messages import LeaseRequest, Result, read_header, submit_header
from ens3.coordinator.dispatch.admission import Door
from ens3.coordinator.dispatch.leases import LeaseBook
from ens3.coordinator.dispatch.verify import Verifier, agrees
from ens3.coordinator.store.records import DoneJobInfo, RunStore
from tests.coordinator.store.test_store_contract import (  # the contract suite's stores
    NOW,
    _generation0,
    _result,
    run,  # noqa: F401
    store,  # noqa: F401
)

PAYLOAD = {"steps": 10, "task": {"kind": "obstacle"}}


def test_the_identity_is_the_keys_and_its_prefix_its_role() -> None:
    """A lease/submit key names one printable, bounded identity; a wildcard, a NUL or a slash
    names none; the role is the certificate name's prefix (operators lease nothing)."""
    assert keys.identity_of(keys.lease("r", "worker.w1")) == "worker.w1"
    for bad in ("ens3/r/lease/*", "ens3/r/lease/**", "ens3/r/lease/a\x00b", "ens3/r/lease/",
                "ens3/r/lease/" + "x" * 129):
        assert keys.identity_of(bad) is None, bad
    assert keys.token_identity(keys.worker_token("worker.w1", "7")) == "worker.w1"
    assert keys.token_identity("ens3/workers/sim") is None
    assert [keys.target_of(i) for i in ("worker.a", "robot-worker.k", "operator.o", "w-12")] == [
        "sim", "robot", None, "sim"]
    with pytest.raises(ValueError):
        LeaseRequest(worker_id="evil\x00")


def test_tokens_are_bound_to_the_identity_that_leased() -> None:
    """Another identity's token is refused; once the job's result is accepted its token is
    retired: a resend is refused as such, for its own identity too."""
    book = LeaseBook()
    token = book.issue(1, "worker.a", PAYLOAD)
    assert book.refuse(1, token, 1.0, 10, None, "worker.b") == "the token of another identity's lease"
    assert book.holds_token(1, token, "worker.a") and not book.holds_token(1, token, "worker.b")
    assert book.refuse(1, token, 1.0, 10, None, "worker.a") is None
    book.accepted(1, "worker.a")
    assert not book.holds_token(1, token, "worker.a") and not book.holds_token(1, token, "worker.b")
    assert "retired" in (book.refuse(1, token, 1.0, 10, None, "worker.a") or "")


def test_a_hoarder_is_benched_then_held_to_one_job() -> None:
    """An identity whose lease lapsed gets no job for one lease period, then one at a time,
    twice as many after each accepted result; its late result still counts (the token lives
    until the job is leased again). One that vanished is held to one job, not benched, and a
    lapse never leaves its held count stuck."""
    book = LeaseBook()
    tokens = [book.issue(j, "worker.h", PAYLOAD, deadline=10.0) for j in range(5)]
    assert book.room("worker.h", 5.0, 64) == 64
    assert book.lapsed(11.0, 30.0) == [(j, "worker.h") for j in range(5)]
    assert book.room("worker.h", 20.0, 64) == 0  # benched
    assert book.room("worker.h", 42.0, 64) == 1
    assert book.refuse(0, tokens[0], 1.0, 10, None, "worker.h") is None  # late but first
    book.accepted(0, "worker.h")
    assert book.room("worker.h", 42.0, 64) == 2
    book.issue(9, "worker.v", PAYLOAD)
    assert book.vanished("worker.v") == [9]
    assert book.room("worker.v", 0.0, 64) == 1


def test_the_door_bounds_each_identity_and_the_inbox() -> None:
    """A flooding identity is turned away at its queue and rate bounds while another still
    gets in; the inbox as a whole is bounded in requests and bytes."""
    door = Door(messages=10, total_bytes=1000, peer_messages=3, peer_bytes=500, rate=1.0,
                burst=5.0, bytes_rate=1e9, bytes_burst=1e9)
    assert [door.admit("worker.f", 10, now=0.0) for _ in range(4)] == [None] * 3 + [
        "peer_queue_full"]
    for _ in range(3):
        door.done("worker.f", 10)
    # a burst of 5: three spent, the refused fourth cost nothing; two more, then the rate
    assert [door.admit("worker.f", 10, now=0.0) for _ in range(3)] == [None, None,
                                                                        "rate_limited"]
    door.done("worker.f", 10)
    door.done("worker.f", 10)
    assert door.admit("worker.g", 600, now=0.0) == "peer_queue_full"  # over its bytes
    assert door.admit("worker.g", 400, now=0.0) is None
    assert door.admit("worker.y", 400, now=0.0) is None
    assert door.admit("worker.x", 300, now=0.0) == "inbox_full"


def test_submit_header_is_bounded_and_well_formed() -> None:
    """The job_id:token header round-trips; a missing, huge or malformed one is refused."""
    results = [Result(job_id=3, token="ab12"), Result(job_id=4, token="")]
    assert read_header(submit_header(results)) == {3: "ab12", 4: ""}
    for bad in (None, b"", b"x" * 70_000, b"3:ab,", b"-1:ab", b"3:a/b"):
        with pytest.raises(Ens3Error, match="SubmitRequest"):
            read_header(bad)


def _done(number: int, episode: int, fitness: float, worker: str = "worker.a") -> DoneJobInfo:
    return DoneJobInfo(number * 10 + episode, number, episode, {}, worker, fitness, 10, "sim")


def test_verification_checks_newcomers_the_top_and_a_random_share() -> None:
    """Every result of an identity on probation is re-computed; then every episode of the 3
    best individuals, and about 5 % of the rest; nothing already confirmed for the same
    worker is re-computed again."""
    done = [_done(n, e, float(n)) for n in range(100) for e in range(2)]
    v = Verifier(lambda jobs: [], rng=random.Random(1))
    assert v.choose(done) == done  # worker.a is new: everything
    v.held["worker.a"] = v.probation
    chosen = v.choose(done)
    top = {d.id for d in chosen if d.number >= 97}
    assert top == {d.id for d in done if d.number >= 97}
    assert 0 < len(chosen) - len(top) < 25  # ~5 % of 194
    v.checked.update({d.id: d.worker_id for d in done})
    assert v.choose(done) == []
    assert agrees((100.0, 10, False), (100.0 + 1e-5, 10, False))
    assert not agrees((100.0, 10, False), (100.1, 10, False))
    assert not agrees((100.0, 10, False), (100.0, 9, False))
    assert not agrees((100.0, 10, True), (100.0, 10, False))  # a flipped `bumped` is a lie


def test_a_liars_results_are_discarded_and_run_again(store: RunStore, run: int) -> None:  # noqa: F811
    """``done_jobs`` lists a generation's accepted results with who sent them; ``discard``
    drops one identity's results of the generation (evaluations gone, jobs pending again),
    the others' stay — in the SQLite store and the in-memory fake alike."""
    _generation0(store, run, size=3, episodes=2)
    a = store.lease("worker.a", {"sim"}, 4, 60.0, NOW, run)
    b = store.lease("worker.b", {"sim"}, 4, 60.0, NOW, run)
    store.submit_many([(j.id, "worker.a", _result(5.0)) for j in a]
                      + [(j.id, "worker.b", _result(1.0)) for j in b], NOW)
    done = store.done_jobs(run, 0)
    assert sorted(d.worker_id for d in done) == ["worker.a"] * 4 + ["worker.b"] * 2
    assert {d.fitness for d in done if d.worker_id == "worker.a"} == {5.0}
    assert store.discard(run, 0, "worker.a", "lied") == 4
    assert [d.worker_id for d in store.done_jobs(run, 0)] == ["worker.b"] * 2
    assert {e.worker_id for e in store.evaluations(run, 0)} == {"worker.b"}
    assert store.pending(run) == 4 and not store.generation_done(run, 0)
