"""A generation never waits on one lease (issue 35): backup leases at its tail, no re-lease of
a job given back, a bench for repeated vanishing, replies nobody collected given back, retired
tokens. Real zenoh on loopback, a real SQLite store (``harness``)."""

from __future__ import annotations

import time
from pathlib import Path

from ens3.common.messages import LeasedJob, SubmitRequest, encode, submit_header
from ens3.coordinator.dispatch.dispatcher import DispatchSettings
from ens3.coordinator.dispatch.leases import LeaseBook
from tests.coordinator.dispatch.harness import Peer, Served, result, served, wait_for

NO_VERIFY = DispatchSettings(verify=False, backup_after_s=0.0)




def _when_due(peer: Peer) -> list[LeasedJob]:
    """The peer's lease once a backup is due (a lease out for twice what it should take)."""
    for _ in range(100):
        if jobs := peer.lease():
            return jobs
        time.sleep(0.05)
    return []


def test_an_idle_worker_backs_up_the_last_lease_and_the_first_result_wins(
        fresh_db: Path) -> None:
    """When nothing is pending, an idle identity asking gets the oldest outstanding job again
    (a backup lease, its own token); its result closes the generation; the first holder's late
    submit is then refused as retired, and its result never enters the store."""
    with served(fresh_db, size=3, settings=NO_VERIFY) as s:
        slow = s.peer("worker.slow")
        held = slow.lease()
        assert len(held) == 3
        idle = s.peer("worker.idle")
        assert slow.submit([result(j) for j in held[:2]]) == ["accepted"] * 2
        backup = _when_due(idle)
        assert [j.job_id for j in backup] == [held[2].job_id]
        assert backup[0].token != held[2].token
        assert idle.lease() == []  # one job at a time, and none twice to one identity
        assert idle.submit([result(backup[0], 2.0)]) == ["accepted"]
        wait_for(s.closed.is_set)
        late = slow.submit([result(held[2], 3.0)])
        assert isinstance(late, str) and "retired" in late
        assert s.dispatcher.counters["backup_leased"] == 1
        assert s.dispatcher.counters["rejected_retired"] == 1
        evals = s.store.evaluations(s.run, 0)
        assert sorted(e.fitness for e in evals) == [1.0, 1.0, 2.0]


def test_a_vanisher_never_gets_its_job_back_and_is_benched_the_second_time(
        fresh_db: Path) -> None:
    """An identity that drops its liveliness token while holding a job is not given that job
    again in the generation while another identity could run it; vanishing with a job a second
    time within the window benches it (no job at all) like a lapse."""
    with served(fresh_db, size=3, settings=NO_VERIFY) as s:
        staller = s.peer("worker.staller")
        first = staller.lease(max_jobs=1)
        assert len(first) == 1
        honest = s.peer("worker.honest")
        _flicker(s, staller)
        again = staller.lease()  # held to one job after vanishing, and not the one it dropped
        assert len(again) == 1 and again[0].job_id != first[0].job_id
        assert [j.job_id for j in honest.lease(max_jobs=1)] == [first[0].job_id]
        _flicker(s, staller)
        assert staller.lease() == []  # benched: the third job is pending, yet none for it
        assert len(honest.lease() + honest.lease()) == 2  # both left, for the honest one


def _flicker(s: Served, peer: Peer) -> None:
    """The peer drops its liveliness token and declares a new one at once."""
    peer.vanish()
    wait_for(lambda: peer.identity not in s.dispatcher.workers)
    peer.appear()
    wait_for(lambda: peer.identity in s.dispatcher.workers)


def test_a_reply_nobody_collected_is_given_back(fresh_db: Path) -> None:
    """A lease request the worker names as abandoned in its next request gives its jobs back at
    once (pending again, for anyone), instead of holding them until the lease lapses."""
    with served(fresh_db, size=2, settings=NO_VERIFY) as s:
        lost = s.peer("worker.lost")
        jobs = lost.lease(request="aa01")
        assert len(jobs) == 2
        other = s.peer("worker.other")
        # given back: pending again, and not to the identity that gave them back
        assert lost.lease(request="aa02", abandoned=["aa01"]) == []
        assert s.dispatcher.counters["abandoned"] == 2
        again = other.lease() + other.lease()  # its fair share: one of the two at a time
        assert {j.job_id for j in again} == {j.job_id for j in jobs}


def test_replays_and_repeats_are_refused_before_any_work(fresh_db: Path) -> None:
    """An accepted result's token is retired: a replay is refused (counted as retired, not as
    a duplicate the store looked up). A header naming a job twice, or a body repeating a job,
    is refused whole before any result is processed; a body larger than its valid leases can
    carry is refused unparsed."""
    with served(fresh_db, size=3, settings=NO_VERIFY) as s:
        w = s.peer("worker.w")
        jobs = w.lease()
        assert w.submit([result(jobs[0])]) == ["accepted"]
        replay = w.submit([result(jobs[0])])
        assert isinstance(replay, str) and "retired" in replay
        twice = [result(jobs[1]), result(jobs[1])]
        assert "twice" in str(w.submit(twice))
        assert "twice" in str(w.submit([result(jobs[1])], header=submit_header(twice)))
        header = submit_header([result(jobs[1])])
        body = encode(SubmitRequest(worker_id="worker.w", results=twice))
        assert "twice" in str(w.submit([], header=header, body=body))
        copies = [result(jobs[1])] * 1024
        big = encode(SubmitRequest(worker_id="worker.w", results=copies))
        assert "at most" in str(w.submit([], header=header, body=big))
        c = s.dispatcher.counters
        assert c["rejected_retired"] == 1 and c["rejected_repeated"] == 3 and c["oversized"] == 1
        assert c["duplicate"] == 0 and c["accepted"] == 1
        assert w.submit([result(j) for j in jobs[1:]]) == ["accepted"] * 2
        wait_for(s.closed.is_set)


def test_the_lease_period_follows_what_the_job_should_take() -> None:
    """An untimed identity gets the upper bound; a timed one ``FACTOR`` × its own seconds per
    step × the batch's steps (+ slack), within the bounds; a newcomer after others were timed
    gets their median."""
    book = LeaseBook()
    assert book.period("worker.a", 100, 3.0, 30.0) == 30.0
    token = book.issue(1, "worker.a", {"steps": 100}, now=10.0, batch_steps=100)
    assert token
    book.accepted(1, "worker.a", now=10.5)  # 0.005 s a step
    assert book.period("worker.a", 100, 3.0, 30.0) == 4 * 0.005 * 100 + 2.0
    assert book.period("worker.a", 10, 3.0, 30.0) == 3.0  # the lower bound
    assert book.period("worker.a", 100_000, 3.0, 30.0) == 30.0  # the upper bound
    assert book.period("worker.new", 100, 3.0, 30.0) == book.period("worker.a", 100, 3.0, 30.0)


def test_a_lone_worker_may_take_back_what_it_gave_back() -> None:
    """The no-re-lease rule yields when no other alive identity could run the job (a lone
    worker whose lease lapsed must not stall the run for ever)."""
    book = LeaseBook()
    book.issue(1, "worker.a", {"steps": 10}, deadline=1.0)
    assert book.lapsed(2.0, 0.0) == [(1, "worker.a")]
    assert book.given_back("worker.a", {"worker.a"}) == []
    assert book.given_back("worker.a", {"worker.a", "worker.b"}) == [1]
    book.new_generation()
    assert book.given_back("worker.a", {"worker.a", "worker.b"}) == []
