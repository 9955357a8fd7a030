"""The episode loop against a fake Body; preprocessing; the fitness terms of eqs. (2) and (3)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ens3.common.network import Genome, Network, load_genome
from ens3.common.robot import RobotConfig
from ens3.common.task import TaskConfig
from ens3.common.world import load_world
from ens3.worker.episode import preprocess, run_episode
from ens3.worker.evaluate import evaluate_episode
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


@pytest.mark.parametrize(("light", "paid"), [
    (500.0, 3),  # dark: x = 1 … 250 mm crosses cells 0, 1 and 2
    (275.0, 0),  # both front inputs at −0.5 from the first step: the lamp is faced at once
])
def test_the_search_term_in_the_episode_loop(light: float, paid: int) -> None:
    """With k8 the loop adds k8 for each new 100 mm cell the robot's pose enters, until the
    lamp is faced: the FakeBody moves 1 mm a step along x, so 250 dark steps pay 3·k8 on top
    of the same episode without it, and a lamp faced from the start pays nothing."""
    net = Network(constant_drive(0.2, 0.2, inputs=16))
    fitness = {k8: run_episode(net, FakeBody([[0.0] * 8], light=light),
                               TaskConfig(kind="phototaxis", k8=k8), steps=250).fitness
               for k8 in (0.0, 10.0)}
    assert fitness[10.0] - fitness[0.0] == pytest.approx(10.0 * paid)


class _LampFrom(FakeBody):
    """A FakeBody in the dark until step ``lit``, then facing a lamp (light reading 275)."""

    def __init__(self, lit: int):
        super().__init__([[0.0] * 8])
        self.lit = lit

    def read_light(self) -> np.ndarray:
        return np.full(8, 275.0 if self.t >= self.lit else 500.0)


@pytest.mark.parametrize(("lit", "paid"), [
    (10**6, 0),  # never lit: the 3 cells it crosses in the dark are never paid
    (150, 2),  # lit at step 150: the 2 cells entered before it (x < 150 mm), paid then
    (0, 0),  # lit from the start: no cell entered before the lamp is faced
])
def test_the_search_term_paid_at_the_lamp_in_the_episode_loop(lit: int, paid: int) -> None:
    """With ``search_pays = "at_lamp"`` the loop pays k8 for each cell entered before the lamp
    is faced, and nothing for floor crossed in an episode that never faces one (the FakeBody
    moves 1 mm a step along x for 250 steps)."""
    net = Network(constant_drive(0.2, 0.2, inputs=16))
    fitness = {k8: run_episode(net, _LampFrom(lit),
                               TaskConfig(kind="phototaxis", k8=k8, search_pays="at_lamp"),
                               steps=250).fitness
               for k8 in (0.0, 10.0)}
    assert fitness[10.0] - fitness[0.0] == pytest.approx(10.0 * paid)


class _Unplaced(FakeBody):
    def pose(self) -> None:  # type: ignore[override]
        return None  # a real robot: nobody knows where it is


def test_the_search_term_is_refused_where_the_pose_is_unknown() -> None:
    """A body that cannot say where it is (a real robot) cannot be scored by k8: refused
    before the first step, the motors never driven; without k8 the same body runs."""
    net = Network(constant_drive(0.2, 0.2, inputs=16))
    body = _Unplaced([[0.0] * 8])
    with pytest.raises(ValueError, match="search term"):
        run_episode(net, body, TaskConfig(kind="phototaxis", k8=1.0), steps=5)
    assert body.wheels == []
    assert run_episode(net, _Unplaced([[0.0] * 8]), TaskConfig(kind="phototaxis"),
                       steps=5).steps == 5


def test_the_search_term_in_a_simulated_room_is_the_cells_of_its_trace() -> None:
    """In the simulator, k8 adds k8 × the number of distinct 100 mm cells of the episode's
    poses (after each step) up to the first step whose front light inputs both read ≥ 0.5,
    counted here by hand from the trace of the same episode run without k8 (same seed). Paid
    at the lamp instead, an episode that finds it scores the same and drives the same path."""
    world = load_world("experiments/worlds/light_heldout_behind.toml")
    genome = load_genome("experiments/phototaxis_champion.json")  # it searches without bumping
    runs = {k8: evaluate_episode(genome, world, ROBOT, TaskConfig(kind="phototaxis", steps=600,
                                                                  k8=k8), 6, trace=True)
            for k8 in (0.0, 2.5)}
    trace = runs[0.0].trace
    assert trace is not None
    facing = np.minimum(-trace.inputs[:, 10], -trace.inputs[:, 11]) >= 0.5
    found = int(np.argmax(facing))
    assert facing.any() and found < 500  # it faced the lamp, then stayed a while
    cells = {(math.floor(x / 100), math.floor(y / 100)) for x, y, _ in trace.pose[:found]}
    assert len(cells) > 10  # it searched the dark first
    assert runs[2.5].fitness - runs[0.0].fitness == pytest.approx(2.5 * len(cells))
    at_lamp = TaskConfig(kind="phototaxis", steps=600, k8=2.5, search_pays="at_lamp")
    later = evaluate_episode(genome, world, ROBOT, at_lamp, 6, trace=True)
    assert later.fitness == pytest.approx(runs[2.5].fitness)  # found: the same cells, paid later
    assert later.trace is not None and np.array_equal(later.trace.pose, trace.pose)
