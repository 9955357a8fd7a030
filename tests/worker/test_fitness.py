"""Eqs. (2) and (3) of the paper (ens3/worker/fitness.py) against hand-worked values and identities
that do not restate the implementation's formula."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ens3.common.task import TaskConfig
from ens3.worker.fitness import (
    SearchTerm,
    add_step_terms,
    obstacle_term,
    phototaxis_term,
    reverse_term,
    step_fitness,
    task_terms,
)

OUT = st.floats(-1, 1)
K = st.floats(0, 3)


@pytest.mark.parametrize(("left", "right", "k1", "k2", "term"), [
    (1.0, 1.0, 1.0, 1.0, 2.0),  # full speed straight ahead: the most there is
    (1.0, -1.0, 1.0, 1.0, 0.0),  # spinning on the spot: one wheel counts, and is all turn
    (-1.0, -1.0, 1.0, 1.0, 0.0),  # reversing scores nothing
    (0.5, 0.25, 1.0, 1.0, 0.5),  # 0.75 forward, 0.25 of it turning
    (0.8, 0.2, 2.0, 0.5, 1.7),  # 2·1.0 − 0.5·0.6
])
def test_obstacle_term_worked_by_hand(left: float, right: float, k1: float, k2: float,
                                      term: float) -> None:
    """Eq. (2) on wheel outputs whose score is obvious from the paper's words."""
    assert obstacle_term(left, right, TaskConfig(k1=k1, k2=k2)) == pytest.approx(term)


@given(OUT, OUT, K, K)
def test_obstacle_term_identities(left: float, right: float, k1: float, k2: float) -> None:
    """Symmetric in the wheels; blind to backward motion; with k2 = 0 it is forward speed
    k1·(m1 + m2); with k2 = k1 it is 2·k1·min(m1, m2) — only the straight part counts."""
    task = TaskConfig(k1=k1, k2=k2)
    m1, m2 = max(0.0, left), max(0.0, right)
    assert obstacle_term(left, right, task) == pytest.approx(obstacle_term(right, left, task))
    assert obstacle_term(left, right, task) == pytest.approx(
        obstacle_term(m1, m2, task), abs=1e-12)
    assert obstacle_term(left, right, TaskConfig(k1=k1, k2=0.0)) == pytest.approx(
        k1 * m1 + k1 * m2)
    assert obstacle_term(left, right, TaskConfig(k1=k1, k2=k1)) == pytest.approx(
        2 * k1 * min(m1, m2), abs=1e-12)


@pytest.mark.parametrize(("light", "term"), [
    ([-1, 0, 0, 0, 0, 0, 0, 0], 1.5),  # one front sensor lit: in_f = −1, in_r = 0
    ([0, 0, 0, 0, 0, 0, -1, 0], 0.5),  # one rear sensor lit: contrast only
    ([-0.5] * 8, 2.5),  # even light: in_f = −2, in_r = −1
    ([0, -1, 0, 0, -1, 0, 0, 0], 0.0),  # l1 and l4 are not part of in_f
])
def test_phototaxis_term_worked_by_hand(light: list[float], term: float) -> None:
    """Eq. (3) with the default k3 = −1, k4 = 0.5 on light patterns worked out by hand."""
    assert phototaxis_term(light, TaskConfig(kind="phototaxis")) == pytest.approx(term)


@given(st.lists(st.floats(-1, 0), min_size=8, max_size=8), st.floats(-1, 0), st.floats(-1, 0))
def test_phototaxis_term_identities(light: list[float], a: float, b: float) -> None:
    """Only the sums in_f (l0, l2, l3, l5) and in_r (l6, l7) matter: swapping within a group,
    or changing l1 and l4, leaves the term as it was."""
    task = TaskConfig(kind="phototaxis")
    base = phototaxis_term(light, task)
    swapped = [light[5], light[1], light[3], light[2], light[4], light[0], light[7], light[6]]
    assert phototaxis_term(swapped, task) == pytest.approx(base, abs=1e-12)
    other = list(light)
    other[1], other[4] = a, b
    assert phototaxis_term(other, task) == pytest.approx(base, abs=1e-12)


@pytest.mark.parametrize(("light", "term"), [
    ([0, 0, -0.8, -0.6, 0, 0, 0, 0], 1.4 * 1.5 + 2 * 0.6),  # lamp dead ahead: the dimmer, 0.6
    ([-1, 0, -0.2, 0, 0, -1, 0, 0], 2.2 * 1.5),  # lamp at the side (circling): l3 dark, no bonus
    ([0, 0, 0, 0, 0, 0, -1, -1], 1.0),  # lamp behind: contrast only
])
def test_facing_term_worked_by_hand(light: list[float], term: float) -> None:
    """k5 = 2 adds 2·min(−l2, −l3) to eq. (3): a bonus only when both sensors straight ahead
    are lit, none for a lamp at the side or behind; k5 = 0 (the default) is eq. (3) alone."""
    task = TaskConfig(kind="phototaxis", k5=2.0)
    assert phototaxis_term(light, task) == pytest.approx(term)
    eq3 = phototaxis_term(light, TaskConfig(kind="phototaxis"))
    assert TaskConfig().k5 == 0.0 and eq3 == pytest.approx(term - 2 * min(-light[2], -light[3]))


@pytest.mark.parametrize(("left", "right", "term"), [
    (1.0, 1.0, 0.0),  # straight ahead costs nothing
    (0.0, 0.0, 0.0),  # standing still costs nothing: braking is free
    (0.5, -0.5, -1.0),  # spinning on the spot: the backward wheel, 0.5 of it, at k6 = 2
    (-1.0, -1.0, -4.0),  # full reverse: both wheels
    (-0.25, 0.75, -0.5),
])
def test_reversing_cost_worked_by_hand(left: float, right: float, term: float) -> None:
    """k6 = 2 costs 2 per unit of backward wheel output, nothing for forward motion or
    standing; the default k6 = 0 costs nothing at all."""
    assert reverse_term(left, right, TaskConfig(kind="phototaxis", k6=2.0)) == pytest.approx(term)
    assert TaskConfig().k6 == 0.0
    assert reverse_term(left, right, TaskConfig(kind="phototaxis")) == 0.0


def test_the_phototaxis_step_is_the_light_terms_plus_the_reversing_cost() -> None:
    """The per-step phototaxis fitness adds the reversing cost of the wheel outputs to eq. (3)
    and the facing term of the light inputs (the 8 light inputs follow the 8 proximity ones)."""
    task = TaskConfig(kind="phototaxis", k5=1.0, k6=3.0)
    light = [0, 0, -0.8, -0.6, 0, 0, 0, 0]
    inputs = np.array([[0.0] * 8 + light, [0.0] * 8 + light])
    step = step_fitness(task)(np.array([-0.5, 0.2]), np.array([0.4, 0.2]), inputs)
    light_terms = 1.4 * 1.5 + 0.6
    assert step == pytest.approx([light_terms - 1.5, light_terms])


def test_k7_adds_eq_2_to_the_phototaxis_step_worked_by_hand() -> None:
    """k7 > 0 adds k7 times eq. (2) (with the task's k1, k2) to the phototaxis step, in the
    compiled episode loop and in ``step_fitness`` alike; the default k7 = 0 adds nothing."""
    light = [0, 0, -0.8, -0.6, 0, 0, 0, 0]
    inputs = np.array([[0.0] * 8 + light] * 3)
    left, right = np.array([0.6, 0.9, -0.5]), np.array([0.8, 0.3, 0.5])
    # eq. (2) at k1 = 2, k2 = 1: 2·(m1 + m2) − |m1 − m2|, m = max(0, out)
    eq2 = np.array([2 * 1.4 - 0.2, 2 * 1.2 - 0.6, 2 * 0.5 - 0.5])
    light_terms = 1.4 * 1.5  # eq. (3) at the defaults k3 = −1, k4 = 0.5 (k5 = 0)
    reverse = np.array([0.0, 0.0, -1.5])  # k6 = 3 on the backward wheel
    task = TaskConfig(kind="phototaxis", k1=2.0, k2=1.0, k6=3.0, k7=0.25)
    expected = light_terms + reverse + 0.25 * eq2
    assert step_fitness(task)(left, right, inputs) == pytest.approx(expected)
    summed = np.zeros(3)
    add_step_terms(*task_terms(task), np.stack([left, right], axis=1), inputs, summed)
    assert summed == pytest.approx(expected)
    without = TaskConfig(kind="phototaxis", k1=2.0, k2=1.0, k6=3.0)
    assert without.k7 == 0.0
    assert step_fitness(without)(left, right, inputs) == pytest.approx(light_terms + reverse)


def _dark_then(light_at: int | None, steps: int) -> np.ndarray:
    """(steps, 16) inputs: dark, then from step ``light_at`` on both front light inputs at
    −0.5 (the facing value 0.5 that ends the search)."""
    inputs = np.zeros((steps, 16))
    if light_at is not None:
        inputs[light_at:, 8 + 2] = inputs[light_at:, 8 + 3] = -0.5
    return inputs


def test_the_search_term_pays_each_new_cell_once_until_a_lamp_is_faced() -> None:
    """k8 for each 100 mm cell an episode enters for the first time: a cell entered again
    earns nothing, another episode's cells are its own, and from the step the front light
    inputs first both read the facing value 0.5, nothing more at all (even for new floor)."""
    search = SearchTerm(4.0, episodes=2)
    path = [(50, 50), (150, 50), (150, 150), (50, 50), (250, 50)]  # the 4th is a cell seen before
    a, b = _dark_then(3, 5), _dark_then(None, 5)  # episode 0 faces a lamp at step 3
    paid = [search(np.array([0, 1]), np.array([[x, y, 0.0], [x, y, 0.0]]),
                   np.stack([a[t], b[t]])) for t, (x, y) in enumerate(path)]
    assert [p.tolist() for p in paid] == [[4, 4], [4, 4], [4, 4], [0, 0], [0, 4]]
    assert search.found.tolist() == [True, False]


def test_at_lamp_the_search_term_pays_its_cells_at_the_step_the_lamp_is_faced() -> None:
    """With ``at_lamp`` an episode's new cells are paid together at the step it first faces a
    lamp, the same sum as paying each as it is entered; an episode that never faces a lamp
    earns nothing, whatever floor it covers."""
    search = SearchTerm(4.0, episodes=2, at_lamp=True)
    path = [(50, 50), (150, 50), (150, 150), (50, 50), (250, 50)]
    a, b = _dark_then(3, 5), _dark_then(None, 5)  # episode 0 faces a lamp at step 3
    paid = [search(np.array([0, 1]), np.array([[x, y, 0.0], [x, y, 0.0]]),
                   np.stack([a[t], b[t]])) for t, (x, y) in enumerate(path)]
    assert [p.tolist() for p in paid] == [[0, 0], [0, 0], [0, 0], [12, 0], [0, 0]]


def test_the_search_term_counts_cells_across_the_zero_line() -> None:
    """Cells are floor(x / 100 mm): −50 mm and +50 mm lie in two cells, not one."""
    search = SearchTerm(1.0, episodes=1)
    dark = _dark_then(None, 1)
    first = search(np.array([0]), np.array([[-50.0, 10.0, 0.0]]), dark)
    second = search(np.array([0]), np.array([[50.0, 10.0, 0.0]]), dark)
    assert first.tolist() == second.tolist() == [1.0]


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=2, max_size=2),
       st.lists(st.floats(-1, 0), min_size=8, max_size=8), st.floats(-3, 3), st.floats(0, 3),
       st.sampled_from(["obstacle", "phototaxis"]))
def test_the_compiled_step_is_the_sum_of_the_term_objects(out: list[float], light: list[float],
                                                         k5: float, k: float,
                                                         kind: str) -> None:
    """The worker's compiled step (``add_step_terms``) adds exactly the terms of
    ``ens3.common.terms`` for the task's kind, in their order: the same float, not a near one
    (the search term, stateful, is added by the episode loop on its own)."""
    from ens3.common import terms

    task = TaskConfig(kind=kind, k1=k, k2=k / 2, k5=k5, k6=k, k7=k)  # type: ignore[arg-type]
    weights = task.model_dump()
    expected = sum(t.value(out, light, weights) for t in terms.STEP_TERMS[kind]
                   if t is not terms.Search)  # 0.0 + x is x: the sum's start changes no bit
    fitness = np.zeros(1)
    inputs = np.array([[0.0] * 8 + light])
    add_step_terms(*task_terms(task), np.array([out]), inputs, fitness)
    assert fitness[0] == expected
