"""The episode loop against a fake Body; preprocessing; the fitness terms of eqs. (2) and (3)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ens3.common.network import Genome, Network
from ens3.common.robot import RobotConfig
from ens3.common.task import TaskConfig
from ens3.worker.episode import preprocess, run_episode
from ens3.worker.fitness import cost, phototaxis_term, total_fitness

from .networks import constant_drive

ROBOT = RobotConfig()


class FakeBody:
    """A Body whose readings come from a script; it records what it was told."""

    def __init__(self, proximity: list[list[float]], light: float = 500.0,
                 touch_at: int | None = None, fail_at: int | None = None):
        self.config = ROBOT
        self.script = proximity
        self.light = light
        self.touch_at, self.fail_at = touch_at, fail_at
        self.t = 0
        self.wheels: list[tuple[float, float]] = []
        self.stopped = 0

    def read_proximity(self) -> np.ndarray:
        return np.array(self.script[min(self.t, len(self.script) - 1)], dtype=float)

    def read_light(self) -> np.ndarray:
        return np.full(8, self.light)

    def set_wheel_speeds(self, left: float, right: float) -> None:
        self.wheels.append((left, right))

    def advance(self) -> None:
        if self.t == self.fail_at:
            raise RuntimeError("serial link lost")
        self.t += 1

    def touching(self) -> bool:
        return self.touch_at is not None and self.t >= self.touch_at

    def pose(self) -> tuple[float, float, float]:
        return (float(self.t), 0.0, 0.0)

    def stop(self) -> None:
        self.stopped += 1


def test_preprocess_proximity_and_light() -> None:
    """prox → 2·raw/1023 − 1; light → (raw − 500)/450 clipped to [−1, 0], after the proximity."""
    prox = np.array([0, 1023, 511.5, 100, 0, 0, 0, 0], dtype=float)
    light = np.array([500, 50, 275, 600, 0, 500, 500, 500], dtype=float)
    assert preprocess(prox, None, ROBOT).tolist() == pytest.approx(2 * prox / 1023 - 1)
    both = preprocess(prox, light, ROBOT)
    assert both.shape == (16,)
    assert both[8:].tolist() == pytest.approx([0, -1, -0.5, 0, -1, 0, 0, 0])


def test_phototaxis_defaults_reward_facing_the_light() -> None:
    """With k3 = −1, k4 = 0.5: facing a lamp > lamp behind > darkness (0)."""
    task = TaskConfig(kind="phototaxis")
    facing = phototaxis_term([-1, -1, -1, -1, -1, -1, 0, 0], task)
    behind = phototaxis_term([0, 0, 0, 0, 0, 0, -1, -1], task)
    assert facing == 6.0 and behind == 1.0 and phototaxis_term([0.0] * 8, task) == 0.0


def test_cost_and_total() -> None:
    """total = mean of the episodes − c_n·hidden − c_s·synapses."""
    g = Genome.model_validate({"inputs": 8, "outputs": 2,
                               "neurons": [{"id": 8}, {"id": 9}, {"id": 10}, {"id": 11}],
                               "synapses": [{"source": 0, "target": 10, "weight": 1},
                                            {"source": 10, "target": 8, "weight": 1},
                                            {"source": 11, "target": 9, "weight": 1}]})
    task = TaskConfig(cost_neuron=2.0, cost_synapse=0.5)
    assert cost(g, task) == 2 * 2.0 + 3 * 0.5
    assert total_fitness([10.0, 20.0], g, task) == pytest.approx(15.0 - 5.5)
    with pytest.raises(ValueError):
        total_fitness([], g, task)


def test_runs_all_steps_and_sums_fitness() -> None:
    """Without a bump the episode runs T steps; fitness is the sum of eq. (2) terms."""
    body = FakeBody([[0.0] * 8])
    result = run_episode(Network(constant_drive(1.0, 0.5)), body, TaskConfig(), steps=50)
    left, right = math.tanh(1.0), math.tanh(0.5)
    assert (result.steps, result.bumped) == (50, False)
    assert result.fitness == pytest.approx(50 * ((left + right) - abs(left - right)))
    assert body.wheels[0] == pytest.approx((left, right)) and body.stopped == 1
    assert result.start == (0.0, 0.0, 0.0) and result.trace is None


def test_ir_bump_ends_the_episode() -> None:
    """A raw IR reading ≥ bump_ir ends the episode in the step it was read."""
    body = FakeBody([[0.0] * 8] * 10 + [[0, 0, 999, 1000, 0, 0, 0, 0]])
    result = run_episode(Network(constant_drive(1.0, 1.0)), body, TaskConfig(), steps=100)
    assert (result.steps, result.bumped) == (11, True)


def test_contact_ends_the_episode() -> None:
    """Body contact after a step ends the episode; the step counts."""
    body = FakeBody([[0.0] * 8], touch_at=7)
    result = run_episode(Network(constant_drive(1.0, 1.0)), body, TaskConfig(), steps=100)
    assert (result.steps, result.bumped) == (7, True)


def test_stop_on_error() -> None:
    """body.stop() runs even when the body fails mid-episode."""
    body = FakeBody([[0.0] * 8], fail_at=3)
    with pytest.raises(RuntimeError):
        run_episode(Network(constant_drive(1.0, 1.0)), body, TaskConfig(), steps=100)
    assert body.stopped == 1


def test_phototaxis_reads_light_and_trace_records_it() -> None:
    """A phototaxis episode reads 16 inputs; the trace holds T rows of everything."""
    body = FakeBody([[0.0] * 8], light=275.0)
    task = TaskConfig(kind="phototaxis")
    net = Network(constant_drive(0.2, 0.2, inputs=16))
    result = run_episode(net, body, task, steps=12, trace=True)
    tr = result.trace
    assert tr is not None and len(tr) == 12
    assert tr.inputs.shape == (12, 16) and np.allclose(tr.inputs[:, 8:], -0.5)
    assert np.allclose(tr.light, 275.0) and tr.activity.shape == (12, 2)
    assert tr.pose[:, 0].tolist() == list(range(1, 13))  # pose after each step
    # in_f = −2, in_r = −1: per step 2 + 0.5
    assert result.fitness == pytest.approx(12 * 2.5)
