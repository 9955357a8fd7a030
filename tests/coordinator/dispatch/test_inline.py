"""The inline dispatcher evaluates through the evaluator it is handed (docs/design.md §1:
dispatch never imports the worker): the loop's jobs reach it as job specs, its results are
the lineage's fitness, and a job it cannot evaluate stops the run in one line."""

from __future__ import annotations

from collections.abc import Sequence

import pytest

from ens3.common.errors import Ens3Error
from ens3.common.live import LiveParams
from ens3.common.messages import JobSpec, Result
from ens3.coordinator.dispatch.inline import InlineDispatcher
from ens3.coordinator.evolution import Evolution
from ens3.coordinator.store.memory import MemoryStore
from tests.coordinator.test_evolution import WORLDS, experiment


class Counting:
    """Scores a job by its genome's synapse count; remembers every spec it was given."""

    def __init__(self, fail: bool = False):
        self.specs: list[JobSpec] = []
        self.fail = fail

    def __call__(self, jobs: Sequence[tuple[int, JobSpec]]) -> list[Result]:
        self.specs += [spec for _, spec in jobs]
        return [Result(job_id=i, fitness=float(len(spec.genome["synapses"])), steps=spec.steps,
                       error="simulator broke" if self.fail else None) for i, spec in jobs]


def _run(evaluate: Counting) -> tuple[MemoryStore, int]:
    exp = experiment(generations=3)
    store = MemoryStore()
    run_id = store.create_run(exp.name, {}, exp.seed, "test", LiveParams.initial(exp).to_dict())
    Evolution(store, InlineDispatcher(store, run_id, evaluate), run_id, exp, WORLDS,
              lambda: LiveParams.from_dict(store.run(run_id).params)).run()
    return store, run_id


def test_every_job_of_the_run_goes_through_the_evaluator_handed_in() -> None:
    """Each selection job of every generation is evaluated once, by the evaluator the
    dispatcher was given, and the members' fitness is what it returned."""
    evaluate = Counting()
    store, run_id = _run(evaluate)
    done = sum(store.job_counts(run_id, g, "selection")["done"] for g in range(3))
    assert done == len(evaluate.specs) > 0
    for g in range(3):
        for m in store.members(run_id, g):
            assert m.fitness == float(len(store.individual(run_id, m.number).genome["synapses"]))


def test_a_job_the_evaluator_cannot_evaluate_stops_the_run_in_one_line() -> None:
    """An error result is an Ens3Error naming the job and the error, not a stored fitness."""
    with pytest.raises(Ens3Error, match=r"job \d+: simulator broke"):
        _run(Counting(fail=True))
