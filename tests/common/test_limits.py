"""Bounds at the door: `ens3 set` values, experiment files, job specs, wire messages, leases."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ens3.common import limits
from ens3.common.errors import Ens3Error
from ens3.common.experiment import load_experiment, parse_experiment
from ens3.common.live import LiveParams
from ens3.common.messages import JobSpec, SubmitRequest, decode
from ens3.common.task import TaskConfig
from ens3.coordinator.dispatch.leases import LeaseBook
from ens3.coordinator.steering import apply_changes
from ens3.worker import fitness

TINY = Path(__file__).parents[1] / "integration" / "tiny.toml"


@pytest.fixture
def params() -> dict:
    return LiveParams.initial(load_experiment(TINY), None).to_dict()


@pytest.mark.parametrize("key, value", [
    ("task.k1", "NaN"), ("task.k1", "Infinity"), ("task.k1", "1e308"), ("task.k1", "1e999"),
    ("task.episodes", "100000000"), ("task.steps", "1000000000"),
    ("selection.max_size", "100000000"), ("variation.max_hidden", "1500000"),
    ("variation.weight_step", "[-1e300, 1]"), ("generations", "1e999"),
    ("selection.gamma", "[[[[1]]]]"),
])
def test_set_refuses_absurd_and_non_finite_values(params: dict, key: str, value: str) -> None:
    """Every value that would ruin the run is refused with a line naming the key; no NaN
    ever reaches the stored parameters (it used to come back as null)."""
    with pytest.raises(Ens3Error, match=key.split(".")[-1]):
        apply_changes(params, {key: value}, 2)


def test_set_values_survive_the_json_round_trip(params: dict) -> None:
    """What is stored reads back as what was validated."""
    new, applied = apply_changes(params, {"task.k1": "2.5", "selection.gamma": "3"}, 2)
    assert json.loads(json.dumps(new, allow_nan=False)) == new
    assert [(k, v) for k, _, v in applied] == [("task.k1", 2.5), ("selection.gamma", 3.0)]


def test_experiment_file_with_absurd_episodes_is_refused(tmp_path: Path) -> None:
    """The same episodes value in an experiment file fails at load, before any run starts."""
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY.read_text().replace("episodes = 2", "episodes = 100000000"))
    with pytest.raises(Ens3Error, match=r"task\.episodes"):
        load_experiment(bad)


@pytest.mark.parametrize("weights, error", [
    ({"steps": 5}, "steps is not a weight"), ({"k9": 1.0}, "k9 is not a weight"),
    ({"k6": -1.0}, "k6"), ({"k5": float("nan")}, "k5"), ({"k8": 1e308}, "k8"),
])
def test_a_stages_task_names_only_weights_within_their_bounds(weights: dict, error: str) -> None:
    """A stage's ``task`` may set only k1…k8, each within [task]'s bounds, finite: anything
    else is refused at load with the stage's index and the key."""
    data = {"name": "x", "stages": [{"world": "a", "until_generation": 2},
                                    {"world": "b", "task": weights}]}
    with pytest.raises(Ens3Error, match=rf"stages\.1\.task.*{error}"):
        parse_experiment(data)


def test_added_phototaxis_terms_widen_the_fitness_range_by_what_they_reach() -> None:
    """Each term of phototaxis beside eq. (3), alone, scores exactly the per-step range the
    lease book allows, sampled through the worker's own functions: the facing term k5, the
    reversing cost k6, k7 × eq. (2) and the search term k8 (at most one new cell a step).
    Before this, the shipped recipe's every positive result was refused over zenoh."""
    lights = np.linspace(-1.0, 0.0, 5)
    wheels = np.linspace(-1.0, 1.0, 9)
    for name, k, per_step in (
        ("k5", 6.0, [fitness.phototaxis_term_at(np.array([0, 0, a, b, 0, 0, 0, 0.0]), 0, 0, 6.0)
                     for a in lights for b in lights]),
        ("k5", -2.0, [fitness.phototaxis_term_at(np.array([0, 0, a, a, 0, 0, 0, 0.0]), 0, 0,
                                                 -2.0) for a in lights]),
        ("k6", 3.0, [fitness.reverse_term_at(a, b, 3.0) for a in wheels for b in wheels]),
        ("k7", 2.0, [2.0 * fitness.obstacle_term_at(a, b, 1.0, 1.0) for a in wheels
                     for b in wheels]),
    ):
        task = {"kind": "phototaxis", "k3": 0.0, "k4": 0.0, name: k}
        assert limits.step_range(task) == pytest.approx((min(per_step), max(per_step))), name
    search = fitness.SearchTerm(5.0, 1)
    walk = [search(np.array([0]), np.array([[150.0 * t, 40.0, 0.0]]), np.full((1, 16), -0.0))[0]
            for t in range(4)]  # dark, a new cell each step
    assert max(walk) == limits.step_range({"kind": "phototaxis", "k3": 0, "k4": 0, "k8": 5})[1]
    shipped = {"kind": "phototaxis", "k3": 0.0, "k4": 0.0, "k5": 6.0, "k6": 3.0}
    assert limits.check_fitness(3600.0, 1000, 1000, shipped) is None
    assert limits.check_fitness(6000.1, 1000, 1000, shipped) is not None


weights = st.floats(-50, 50, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(k=st.tuples(*[weights] * 5), costs=st.tuples(*[st.floats(0, 50)] * 3),
       light=st.lists(st.floats(-1, 0), min_size=8, max_size=8),
       wheels=st.tuples(st.floats(-1, 1), st.floats(-1, 1)), new_cell=st.booleans())
def test_every_step_the_worker_scores_lies_in_the_lease_books_range(
    k: tuple, costs: tuple, light: list, wheels: tuple, new_cell: bool,
) -> None:
    """Whatever the weights k1 … k8, one step as the worker scores it (all of its terms: eq.
    (3), facing, reversing, k7 × eq. (2), the search term) lies in ``limits.step_range``: a
    term added to the worker but not to the range would have every result refused."""
    task = TaskConfig(kind="phototaxis", k1=k[0], k2=k[1], k3=k[2], k4=k[3], k5=k[4],
                      k6=costs[0], k7=costs[1], k8=costs[2])
    kind, constants = fitness.task_terms(task)
    inputs = np.zeros((1, 16))
    inputs[0, 8:] = light
    step = np.zeros(1)
    fitness.add_step_terms(kind, constants, np.array([wheels]), inputs, step)
    step += task.k8 * new_cell  # the search term: one new cell, or none, a step
    low, high = limits.step_range(task.model_dump())
    assert low - 1e-9 <= step[0] <= high + 1e-9


@settings(max_examples=50, deadline=None)
@given(moves=st.lists(st.tuples(st.floats(-120, 120), st.floats(-120, 120)), min_size=1,
                      max_size=60), found_at=st.integers(0, 70))
def test_a_search_paid_at_the_lamp_stays_in_the_episode_range(moves: list, found_at: int) -> None:
    """Paid at the lamp, the search term pays many cells at one step, but never more in an
    episode than paying each as entered, so the episode range (k8 a step) still holds it: a
    lease book that checked steps one by one would refuse it."""
    poses = np.cumsum(np.array([[0.0, 0.0], *moves]), axis=0)[1:]
    steps = len(poses)
    inputs = np.zeros((steps, 16))
    inputs[found_at:, 8 + 2] = inputs[found_at:, 8 + 3] = -0.5
    totals = []
    for at_lamp in (False, True):
        search = fitness.SearchTerm(7.0, 1, at_lamp=at_lamp)
        totals.append(sum(float(search(np.array([0]), np.array([[x, y, 0.0]]), inputs[t:t + 1])[0])
                          for t, (x, y) in enumerate(poses)))
    task = {"kind": "phototaxis", "k3": 0.0, "k4": 0.0, "k8": 7.0, "search_pays": "at_lamp"}
    assert totals[1] == (totals[0] if found_at < steps else 0.0)
    assert limits.check_fitness(totals[1], steps, steps, task) is None


def test_job_spec_and_submit_bounds() -> None:
    """A job of 10**9 steps or 1.5 M neurons, a job id of 2^63 and a payload over the cap
    are refused at decoding."""
    spec = {"genome": {}, "world": {}, "robot": {}, "task": {}, "seed": 1, "steps": 10**9}
    with pytest.raises(ValueError, match="steps"):
        JobSpec.model_validate(spec)
    neurons = [{"id": i} for i in range(limits.MAX_NEURONS + 1)]
    with pytest.raises(ValueError, match="neurons"):
        JobSpec.model_validate({**spec, "steps": 10, "genome": {"neurons": neurons}})
    with pytest.raises(Ens3Error, match="job_id"):
        decode(SubmitRequest, '{"schema":1,"worker_id":"w","results":[{"job_id":' + str(2**63) + '}]}')
    with pytest.raises(Ens3Error, match="bytes"):
        decode(SubmitRequest, b" " * (limits.MAX_MESSAGE_BYTES + 1))


def test_fitness_range_is_the_tasks_real_range() -> None:
    """Eq. (2) scores in [min, max] of (0, 2·k1, k1 − k2) per step, eq. (3) in the range of
    its corners: a result outside what ``steps`` steps can score is refused, and the range is
    the one the per-step terms really reach (sampled over their inputs)."""
    obstacle = {"kind": "obstacle", "k1": 1.0, "k2": 1.0}
    assert limits.fitness_range(obstacle, 250)[1] == pytest.approx(500.0)
    assert limits.check_fitness(500.0, 250, 250, obstacle) is None
    assert "outside" in (limits.check_fitness(500.1, 250, 250, obstacle) or "")
    assert "outside" in (limits.check_fitness(-0.1, 250, 250, obstacle) or "")
    assert "steps" in (limits.check_fitness(1.0, 101, 100, obstacle) or "")
    assert "finite" in (limits.check_fitness(float("inf"), 1, 100, obstacle) or "")
    photo = {"kind": "phototaxis", "k3": -1.0, "k4": 0.5}
    assert limits.check_fitness(600.0, 100, 100, photo) is None
    assert limits.check_fitness(-1.0, 100, 100, photo) is not None
    grid = np.linspace(-1.0, 1.0, 21)  # the wheel outputs are tanh
    for k1, k2 in ((1.0, 1.0), (1.0, 3.0), (-2.0, 0.5), (0.5, -1.0)):
        terms = [k1 * (max(0, a) + max(0, b)) - k2 * abs(max(0, a) - max(0, b))
                 for a in grid for b in grid]
        low, high = limits.step_range({"k1": k1, "k2": k2})
        assert (min(terms), max(terms)) == pytest.approx((low, high))
    lights = np.linspace(-1.0, 0.0, 5)
    for k3, k4 in ((-1.0, 0.5), (2.0, -1.0)):
        terms = [k3 * (a + b + c + d) + k4 * abs(a + b + c + d - e - f)
                 for a in lights for b in lights for c in lights for d in lights
                 for e in lights for f in lights]
        low, high = limits.step_range({"kind": "phototaxis", "k3": k3, "k4": k4})
        assert (min(terms), max(terms)) == pytest.approx((low, high))


def test_lease_book_tokens_and_blame() -> None:
    """Only the latest lease's token is taken; a liar's errors quarantine no job, and once
    others do its jobs fine it is quarantined; a lone worker's bad job still is quarantined."""
    book = LeaseBook(max_attempts=3, max_strikes=2)
    payload = {"steps": 10, "task": {"kind": "obstacle"}}
    old = book.issue(1, "a", payload)
    new = book.issue(1, "b", payload)
    assert book.refuse(1, old, 1.0, 10, None) is not None
    assert book.refuse(1, "", 1.0, 10, None) == "no lease token"
    assert book.refuse(1, new, 1.0, 10, None) is None
    assert book.refuse(2, new, 1.0, 10, None) is not None  # another job's token
    for job in (1, 2):
        for _ in range(3):
            book.issue(job, "liar", payload)
            assert not book.failed(job, "liar", able=2)  # one liar among two workers
    assert book.accepted(1, "b") == []
    assert book.accepted(2, "b") == ["liar"]
    assert "liar" in book.quarantined
    for _ in range(2):
        assert not book.failed(3, "lone", able=1, target="robot")
    assert book.failed(3, "lone", able=1, target="robot")  # the only robot-worker there is
    for _ in range(3):  # a liar alone while the honest workers restart: no quarantine
        book.issue(4, "liar", payload)
        assert not book.failed(4, "liar", able=0)


def test_each_lease_is_checked_against_its_own_tasks_fitness_range() -> None:
    """The lease book keeps one per-step range per task object, yet every result is held to
    the range of its own job's task: two stages' tasks in one book do not mix, and a task
    dict changed after its lease does not widen the bound (it was read at the lease)."""
    book = LeaseBook()
    obstacle = {"kind": "obstacle", "k1": 1.0, "k2": 1.0}  # [0, 2] a step
    light = {"kind": "phototaxis", "k3": -1.0, "k4": 0.5}  # [0, 5] a step (limits.step_range)
    a = book.issue(1, "w", {"steps": 10, "task": obstacle})
    b = book.issue(2, "w", {"steps": 10, "task": light})
    c = book.issue(3, "w", {"steps": 10, "task": obstacle})
    obstacle["k1"] = 100.0  # too late: job 1 and 3 were leased with k1 = 1
    assert book.refuse(1, a, 40.0, 10, None) is not None  # 40 > 10 steps · 2
    assert book.refuse(2, b, 40.0, 10, None) is None  # 40 ≤ 10 steps · 5
    assert book.refuse(3, c, 20.0, 10, None) is None
    assert book.refuse(3, c, 20.5, 10, None) is not None
    assert book.refuse(2, b, -0.5, 10, None) is not None  # below the light task's 0
