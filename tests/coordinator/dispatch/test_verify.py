"""Verification re-computes on a thread of its own while the dispatcher keeps serving, checks the
whole result (``bumped`` too), and what it learns outlives the coordinator: a liar stays
quarantined across restarts until ``ens3 trust clear``. Real zenoh on loopback, real SQLite."""

from __future__ import annotations

import threading
from collections.abc import Sequence
from pathlib import Path

from ens3.common.messages import JobSpec, Result
from ens3.worker.job import run_jobs
from tests.coordinator.dispatch.harness import Peer, served, wait_for
from tests.ens3cli import ens3


def _true(peer: Peer, jobs: list, flip: bool = False) -> list[Result]:  # type: ignore[type-arg]
    """The jobs' real results under the peer's tokens (``flip``: ``bumped`` negated)."""
    found = run_jobs([(j.job_id, j.spec) for j in jobs])
    return [r.model_copy(update={"token": j.token, "bumped": r.bumped != flip})
            for r, j in zip(found, jobs, strict=True)]


def test_the_dispatcher_serves_while_it_verifies(fresh_db: Path) -> None:
    """While re-computation runs (held here until the test lets it go), lease requests are
    still answered: verification is off the serving thread."""
    entered, release = threading.Event(), threading.Event()

    def held(jobs: Sequence[tuple[int, JobSpec]]) -> list[Result]:
        entered.set()
        assert release.wait(60)
        return run_jobs(jobs)

    with served(fresh_db, size=2, evaluate=held) as s:
        w = s.peer("worker.w")
        jobs = w.lease()
        assert w.submit(_true(w, jobs)) == ["accepted"] * 2
        assert entered.wait(20)
        assert w.lease() == []  # answered (nothing to lease) while the evaluator is busy
        release.set()
        wait_for(s.closed.is_set)
        assert s.dispatcher.counters["lies"] == 0


def test_a_flipped_bumped_is_a_lie_remembered_until_cleared(fresh_db: Path) -> None:
    """A worker whose results are true but for a flipped ``bumped`` is caught, quarantined and
    its results replaced by an honest worker's (the stored evaluations equal a re-computation);
    a coordinator started afterwards on the same database still refuses it, until an operator
    runs ``ens3 trust clear DB IDENTITY``."""
    with served(fresh_db, size=2, evaluate=run_jobs) as s:
        liar = s.peer("worker.liar")
        jobs = liar.lease()
        assert liar.submit(_true(liar, jobs, flip=True)) == ["accepted"] * 2
        wait_for(lambda: s.dispatcher.counters["lies"] == 2)
        honest = s.peer("worker.honest")
        again = honest.lease() + honest.lease()
        assert sorted(j.job_id for j in again) == sorted(j.job_id for j in jobs)
        assert honest.submit(_true(honest, again)) == ["accepted"] * 2
        wait_for(s.closed.is_set)
        stored = {(e.number, e.fitness, e.steps, e.bumped, e.worker_id)
                  for e in s.store.evaluations(s.run, 0)}
        truth = {(j.spec.seed - 1, r.fitness, r.steps, r.bumped, "worker.honest")
                 for j, r in zip(again, run_jobs([(j.job_id, j.spec) for j in again]),
                                 strict=True)}
        assert stored == truth
        assert s.store.trust()["worker.liar"].quarantined is not None
    with served(fresh_db, size=1, evaluate=run_jobs) as s:  # a restarted coordinator
        liar = s.peer("worker.liar")
        refused = liar.lease_refusal()
        assert "quarantined" in refused
    listed = ens3("trust", "list", str(fresh_db))
    assert listed.returncode == 0 and "worker.liar" in listed.stdout and "quarantined" in listed.stdout
    cleared = ens3("trust", "clear", str(fresh_db), "worker.liar")
    assert cleared.returncode == 0, cleared.stderr
    again_cleared = ens3("trust", "clear", str(fresh_db), "worker.liar")
    assert again_cleared.returncode != 0 and "nothing" in again_cleared.stderr
    with served(fresh_db, size=1, evaluate=run_jobs) as s:
        assert len(s.peer("worker.liar").lease()) == 1  # on probation again, but leasing
