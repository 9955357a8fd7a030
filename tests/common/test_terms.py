"""The fitness terms as objects (ens3/common/terms.py): each term's per-step range holds for
every input a robot can give it, and the task and the bound read the terms' own numbers."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ens3.common import limits, terms
from ens3.common.task import TaskConfig

OUT = st.lists(st.floats(-1, 1), min_size=2, max_size=2)
LIGHT = st.lists(st.floats(-1, 0), min_size=8, max_size=8)
ALL_TERMS = sorted({t for ts in terms.STEP_TERMS.values() for t in ts}, key=lambda t: t.__name__)


def _weights(draw: st.DrawFn) -> dict[str, float]:
    """Every weight within its term's bound (−3 … 3, or 0 … 3 for those that are ≥ 0)."""
    return {name: draw(st.floats(-3.0 if w.low is None else w.low, 3.0))
            for name, w in terms.weights().items()}


WEIGHTS = st.composite(_weights)()


@pytest.mark.parametrize("term", ALL_TERMS, ids=lambda t: t.__name__)
@settings(max_examples=100, deadline=None)
@given(out=OUT, light=LIGHT, k=WEIGHTS)
def test_every_terms_step_lies_in_its_per_step_range(term: type[terms.Term], out: list[float],
                                                    light: list[float],
                                                    k: dict[str, float]) -> None:
    """Whatever the wheel outputs (−1 … 1), light inputs (−1 … 0) and weights, a term's value
    in one step lies in the range the term states for those weights."""
    low, high = term.step_range(k)
    assert low <= high
    value = term.value(out, light, k)
    assert low - 1e-12 <= value <= high + 1e-12


@settings(max_examples=100, deadline=None)
@given(out=OUT, light=LIGHT, k=WEIGHTS, kind=st.sampled_from(sorted(terms.STEP_TERMS)))
def test_a_steps_sum_of_terms_lies_in_the_bound_the_lease_book_checks(
        out: list[float], light: list[float], k: dict[str, float], kind: str) -> None:
    """The sum of a task kind's terms in one step lies in ``limits.step_range`` of the task,
    which is derived from the same objects."""
    low, high = limits.step_range({"kind": kind, **k})
    value = sum(t.value(out, light, k) for t in terms.STEP_TERMS[kind])
    assert low - 1e-9 <= value <= high + 1e-9


def test_the_task_takes_its_weights_defaults_and_bounds_from_the_terms() -> None:
    """Each weight of ``TaskConfig`` is its term's: the same default, and a term that is ≥ 0
    by its own definition (a cost) refuses a negative weight; the costs likewise."""
    task = TaskConfig()
    for name, w in terms.weights().items():
        assert getattr(task, name) == w.default
        if w.low is not None:
            with pytest.raises(ValueError, match=name):
                TaskConfig(**{name: w.low - 1})
    for cost in terms.COSTS:
        assert getattr(task, cost.weight.name) == cost.weight.default
    assert TaskConfig(cost_neuron=0.5, cost_synapse=0.25).network_cost(2, 4) == 2.0


def test_a_term_missing_from_the_task_is_read_at_its_default() -> None:
    """The bound reads a weight the task does not name at the term's default (a stored task of
    an older version), as the worker's ``TaskConfig`` does."""
    assert limits.step_range({"kind": "phototaxis"}) == limits.step_range(
        TaskConfig(kind="phototaxis").model_dump())
