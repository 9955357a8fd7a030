"""TaskConfig's total fitness: the paper's mean over episodes, or the mean of the worst share."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pydantic import ValidationError

from ens3.common.task import TaskConfig

finite = st.floats(-1e6, 1e6, allow_nan=False)


def test_default_total_is_the_mean_of_every_episode() -> None:
    """worst_share defaults to 1: the total is the plain mean minus the network cost."""
    task = TaskConfig(cost_neuron=0.5)
    assert task.worst_share == 1.0
    assert task.total_fitness([4.0, 1.0, 7.0], hidden=2, synapses=9) == 4.0 - 1.0


@pytest.mark.parametrize(("share", "expected"), [
    (0.5, (1 + 2 + 3) / 3),      # ⌈0.5·6⌉ = 3: the worst three
    (0.34, (1 + 2 + 3) / 3),     # ⌈2.04⌉ = 3
    (1 / 3, (1 + 2) / 2),        # ⌈2⌉ = 2
    (0.01, 1.0),                 # never fewer than one episode: the worst
    (0.99, (1 + 2 + 3 + 4 + 5 + 6) / 6),
])
def test_worst_share_keeps_the_worst_ceil_share_n_episodes(share: float, expected: float) -> None:
    """With worst_share s the total is the mean of the ⌈s·n⌉ lowest episode scores (hand-worked)."""
    task = TaskConfig(worst_share=share)
    assert task.total_fitness([5.0, 1.0, 4.0, 2.0, 6.0, 3.0], 0, 0) == pytest.approx(expected)


def test_worst_share_counts_a_whole_product_as_whole() -> None:
    """0.28 · 25 is 7.000000000000001 in floats: the total still keeps 7 episodes, not 8."""
    assert 0.28 * 25 > 7
    assert TaskConfig(worst_share=0.28).total_fitness([float(k) for k in range(25)], 0, 0) == 3.0


@given(st.lists(finite, min_size=1, max_size=30), st.floats(0.01, 1.0))
def test_worst_share_total_lies_between_the_worst_episode_and_the_mean(
        episodes: list[float], share: float) -> None:
    """The worst-share total is never below the worst episode nor above the plain mean, and a
    smaller share never pays more."""
    total = TaskConfig(worst_share=share).total_fitness(episodes, 0, 0)
    assert min(episodes) - 1e-6 <= total <= float(np.mean(episodes)) + 1e-6
    assert TaskConfig(worst_share=share / 2).total_fitness(episodes, 0, 0) <= total + 1e-6


@pytest.mark.parametrize("share", [0.0, -0.5, 1.5, math.nan, math.inf])
def test_worst_share_outside_0_1_is_refused(share: float) -> None:
    """worst_share must lie in (0, 1]: 0, negatives, > 1, NaN and inf are refused at the door."""
    with pytest.raises(ValidationError, match="worst_share"):
        TaskConfig(worst_share=share)
