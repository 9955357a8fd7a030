"""S, Poisson ranking (ens3/coordinator/algorithms/selection.py): the formula, its degenerate cases, the plan."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ens3.common.params import SelectionParams
from ens3.coordinator.algorithms.selection import (
    offspring_counts,
    offspring_probabilities,
    plan,
    select,
)

FITNESS = st.lists(st.floats(-1e3, 1e3), min_size=1, max_size=40).map(np.array)
FAST = settings(max_examples=80, deadline=None)


@settings(max_examples=150, deadline=None)
@given(FITNESS, st.floats(0.05, 5))
def test_probabilities_rank_by_fitness(p: np.ndarray, gamma: float) -> None:
    """o is a distribution that follows the ranking: fitter never gets less, equal gets equal,
    and the best gets the most (properties, not the formula again)."""
    o = offspring_probabilities(p, gamma)
    assert math.isclose(o.sum(), 1.0) and np.all(o >= 0)
    order = np.argsort(p, kind="stable")
    assert np.all(np.diff(o[order]) >= -1e-12)
    for i, j in itertools.pairwise(order):
        if p[i] == p[j]:
            assert o[i] == pytest.approx(o[j], rel=1e-9, abs=1e-300)
    assert o[np.argmax(p)] == pytest.approx(o.max())


@settings(max_examples=80, deadline=None)
@given(st.lists(st.integers(0, 1000), min_size=2, max_size=30).map(np.array),
       st.sampled_from([2.0 ** k for k in range(-8, 9)]), st.floats(0.05, 5))
def test_probabilities_ignore_the_scale_of_fitness(p: np.ndarray, c: float, gamma: float) -> None:
    """p' = p / p_max for non-negative fitness: multiplying every fitness by c > 0 (a power of
    two, exact in floating point) changes nothing."""
    np.testing.assert_allclose(offspring_probabilities(c * p, gamma),
                               offspring_probabilities(p, gamma), rtol=1e-6, atol=1e-12)


def test_probabilities_worked_by_hand() -> None:
    """p = [1, 2, 4], γ = 1: p' = [1/4, 1/2, 1], σ² = 7/72, o ∝ exp(−[54/7, 36/7, 0]);
    p = [−1, 1], γ = 2: m = 1, p' = [0, 1], σ² = 1/4, o ∝ [e^−8, 1]."""
    e = np.exp(-np.array([54 / 7, 36 / 7, 0.0]))
    np.testing.assert_allclose(offspring_probabilities(np.array([1.0, 2, 4]), 1.0), e / e.sum())
    np.testing.assert_allclose(offspring_probabilities(np.array([-1.0, 1]), 2.0),
                               np.array([math.exp(-8), 1]) / (1 + math.exp(-8)))


def test_probabilities_worked_example() -> None:
    """p = [0, 1, 2]: p' = [0, .5, 1], σ² = 1/6, o ∝ exp(−6·[1, .5, 0]) (γ = 1)."""
    e = np.exp(-6 * np.array([1.0, 0.5, 0.0]))
    np.testing.assert_allclose(offspring_probabilities(np.array([0.0, 1, 2]), 1.0), e / e.sum())


@pytest.mark.parametrize("p", [[5.0], [0.0, 0.0, 0.0], [-3.0, -3.0], [7.0, 7.0, 7.0, 7.0]], ids=str)
def test_degenerate_cases_are_uniform(p: list[float]) -> None:
    """All fitness equal (one individual, p_max + m = 0, σ² = 0): every o_i is 1/n."""
    o = offspring_probabilities(np.array(p), 2.0)
    np.testing.assert_allclose(o, np.full(len(p), 1 / len(p)))


def test_negative_fitness_is_shifted() -> None:
    """With negative values, m = −min p shifts the worst to p' = 0 and the best to 1."""
    a = offspring_probabilities(np.array([-4.0, -2.0, 0.0]), 1.0)
    b = offspring_probabilities(np.array([0.0, 2.0, 4.0]), 1.0)
    np.testing.assert_allclose(a, b)


def test_tiny_variance_gives_the_best_everything() -> None:
    """A spread near the float limit underflows the others' terms, not into NaN."""
    o = offspring_probabilities(np.array([1.0, 1.0 + 1e-15, 1.0]), 1.0)
    np.testing.assert_allclose(o, [0.0, 1.0, 0.0], atol=1e-12)


@pytest.mark.parametrize("bad", [[1.0, math.nan], [math.inf, 0.0], [-math.inf], []])
def test_non_finite_or_empty_fitness_is_rejected(bad: list[float]) -> None:
    """NaN, ±inf and an empty population are ValueErrors naming the problem."""
    with pytest.raises(ValueError, match="fitness"):
        select(np.array(bad), SelectionParams(), np.random.default_rng(0))


def test_fitter_individuals_get_more_children_on_average() -> None:
    """Over 2,000 draws the mean k_i increases with fitness and matches z·o_i."""
    p = np.array([0.1, 3.0, 1.0, 2.0, 0.5])
    params = SelectionParams(size=20, min_size=5, max_size=40, elites=2, gamma=0.5)
    rng = np.random.default_rng(11)
    k = np.array([offspring_counts(p, params, rng) for _ in range(2000)])
    mean = k.mean(axis=0)
    order = np.argsort(p)
    assert np.all(np.diff(mean[order]) > 0)
    z_o = (params.size - params.elites) * offspring_probabilities(p, params.gamma)
    assert np.all(np.abs(mean - z_o) < 5 * np.sqrt(z_o / 2000) + 1e-9)


@FAST
@given(FITNESS, st.integers(0, 2**32 - 1))
def test_same_seed_same_plan(p: np.ndarray, seed: int) -> None:
    """select is a function of (fitness, params, rng state)."""
    params = SelectionParams()
    a = select(p, params, np.random.default_rng(seed))
    b = select(p, params, np.random.default_rng(seed))
    assert a == b


@FAST
@given(FITNESS, st.integers(0, 2**32 - 1), st.integers(0, 5))
def test_plan_follows_the_semantics(p: np.ndarray, seed: int, elites: int) -> None:
    """Within the bounds: survivors = elites ∪ {k ≥ 1}; an elite has k children, others k − 1."""
    params = SelectionParams(size=30, min_size=1, max_size=10_000, elites=elites)
    k = offspring_counts(p, params, np.random.default_rng(seed))
    got = select(p, params, np.random.default_rng(seed))
    best = sorted(range(len(p)), key=lambda i: (-p[i], i))[:elites]
    assert got.survivors[: len(best)] == best
    assert set(got.survivors) == set(best) | {i for i in range(len(p)) if k[i] >= 1}
    assert got.size == max(len(best) + sum(k), params.min_size)
    if len(best) + sum(k) >= params.min_size:  # no filling
        for i in range(len(p)):
            assert got.children.count(i) == (k[i] if i in best else max(k[i] - 1, 0))
    assert all(isinstance(i, int) for i in got.survivors + got.children)


def test_population_size_stays_within_bounds_for_1000_generations() -> None:
    """Iterating select on random fitness keeps every generation in [min_size, max_size]."""
    params = SelectionParams(size=30, min_size=20, max_size=40, elites=2, gamma=3.0)
    rng = np.random.default_rng(5)
    n, sizes = params.size, []
    for _ in range(1000):
        got = select(rng.normal(size=n), params, rng)
        n = got.size
        sizes.append(n)
    assert params.min_size <= min(sizes) and max(sizes) <= params.max_size
    assert abs(np.mean(sizes) - params.size) < 3  # it varies around the target n
    assert len(set(sizes)) > 1


def test_fill_up_to_min_size_goes_to_the_best_first() -> None:
    """All k = 0: the elite survives and children go to the best, second best, ... in turn."""
    params = SelectionParams(size=5, min_size=4, max_size=10, elites=1)
    got = plan(np.array([1.0, 3.0, 2.0]), np.zeros(3, dtype=int), params)
    assert got.survivors == [1]
    assert got.children == [1, 2, 0]


def test_trim_to_max_size_drops_worst_children_then_worst_survivors() -> None:
    """Too many: the worst parents' children go first, then the worst non-elite survivors."""
    params = SelectionParams(size=3, min_size=1, max_size=4, elites=1)
    fitness = np.array([0.0, 5.0, 3.0, 1.0, 4.0])
    got = plan(fitness, np.array([1, 2, 3, 1, 1]), params)
    # rank: 1, 4, 2, 3, 0. survivors 1 (elite), 4, 2, 3, 0; children 1, 1, 2, 2.
    assert got.survivors == [1, 4, 2, 3]
    assert got.children == []
    got = plan(fitness, np.array([0, 2, 3, 0, 0]), SelectionParams(size=3, min_size=1, max_size=5))
    assert got.survivors == [1, 2]
    assert got.children == [1, 1, 2]


def test_ties_are_broken_by_index() -> None:
    """Equal fitness: the lower index ranks higher (elite, survivor order, fill order)."""
    params = SelectionParams(size=4, min_size=4, max_size=8, elites=2)
    got = plan(np.array([1.0, 2.0, 2.0, 2.0]), np.zeros(4, dtype=int), params)
    assert got.survivors == [1, 2]
    assert got.children == [1, 2]


def test_counts_must_fit_the_population() -> None:
    """plan rejects counts of the wrong length or negative counts."""
    with pytest.raises(ValueError, match="counts"):
        plan(np.array([1.0, 2.0]), np.array([1]), SelectionParams())
    with pytest.raises(ValueError, match="counts"):
        plan(np.array([1.0, 2.0]), np.array([1, -1]), SelectionParams())
