"""Fitness functions of the paper (Pasemann et al., eqs. 2 and 3) and the network cost terms,
compiled from the term objects of ``ens3.common.terms`` (formula, weights, per-step range).

* obstacle avoidance, eq. (2), per step: ``k1·(m1 + m2) − k2·|m1 − m2|``, ``m_i = max(0, out_i)``
  — fast straight forward motion scores, turning and reversing do not.
* phototropism, eq. (3), per step: ``k3·in_f + k4·|in_f − in_r|`` with ``in_f = l0+l2+l3+l5`` and
  ``in_r = l6+l7`` on the light inputs ``l0..l7`` (network inputs 8..15, in [−1, 0], more
  negative when brighter). With k3 < 0 and k4 > 0 (the defaults −1 and 0.5), light in front
  scores positive, and more so when the rear is dark: facing a lamp scores highest.
* the facing term (ens3's, not the paper's; ``k5``, default 0 = eq. (3) alone), per step:
  ``k5·min(−l2, −l3)`` — the dimmer of the two sensors straight ahead, so it pays only with a lamp
  near and dead ahead: nothing for circling a lamp with it at the side or for passing by
  (docs/phototaxis.md says why). It reads the sensors only, so a real robot can be scored by it.
* the reversing cost (ens3's; ``k6``, default 0), per step: ``k6·(min(0, out_1) + min(0, out_2))``
  on the wheel outputs — ≤ 0, and 0 unless a wheel turns backwards. It makes a robot brake at a
  lamp rather than rock back and forth in front of it (docs/phototaxis.md).
* eq. (2) inside a phototaxis task (``k7``, default 0), per step: ``k7`` times eq. (2) with the
  task's k1 and k2 — pays straight, fast motion, the paper's obstacle-avoiding "random walk",
  while the light terms pay for finding the lamp and staying (docs/phototaxis.md).
* the search term (ens3's; ``k8``, default 0): ``k8`` for each cell of ``SEARCH_CELL`` mm the
  robot enters for the first time in the episode, until its two front light inputs first both
  read ``FOUND`` (a lamp ~110 mm dead ahead). A loop that covers the same floor over and over
  earns nothing more; a search that reaches new floor does, and finding the lamp is what ends
  it, so it never pays to leave a lamp (docs/phototaxis.md, ninth round). With
  ``search_pays = "at_lamp"`` the cells are paid together at the step the lamp is first faced,
  so a robot that never faces one earns nothing by it (eleventh round). It reads the robot's
  position: only a simulated robot can be scored by it.
* total = mean over an individual's episodes (or its worst ``worst_share`` of them) −
  cost_neuron·hidden − cost_synapse·synapses.

Episode sums are raw (no cost); the cost is taken once per individual by
``TaskConfig.total_fitness``, the one place the total is written.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from ens3.common.network import Genome
from ens3.common.task import TaskConfig
from ens3.common.terms import Facing, Light, Motion, Reversing
from ens3.worker.jit import jit

LIGHT_OFFSET = 8  # light inputs follow the 8 proximity inputs
FRONT = (0, 2, 3, 5)  # in_f: four of the six front light sensors, as in the paper
REAR = (6, 7)  # in_r: the two rear light sensors

StepFitness = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""(left (K,), right (K,), inputs (K, m)) -> the step's term for each of K robots."""

OBSTACLE, PHOTOTAXIS = 0, 1  # the task kinds as the compiled loop takes them
SEARCH_CELL = 100.0  # mm: the floor's grid for the search term, about a robot's length
FOUND = 0.5  # facing value min(−l2, −l3) that ends the search: a lamp ~110 mm dead ahead


class SearchTerm:
    """The search term of K episodes: which cells each has entered, and whether it has found
    a lamp yet. Rows are named by episode index, so robots that end drop out of nothing.

    ``at_lamp`` pays an episode's cells together at the step its lamp is first faced, so a
    search that never reaches a lamp earns nothing (docs/phototaxis.md, eleventh round)."""

    def __init__(self, k8: float, episodes: int, at_lamp: bool = False):
        self.k8 = k8
        self.at_lamp = at_lamp
        self.found = np.zeros(episodes, dtype=bool)
        self.owed = np.zeros(episodes)  # at_lamp: cells entered, not paid yet
        self.entered: set[tuple[int, int, int]] = set()

    def forget(self, episodes: np.ndarray) -> None:
        """These rows begin new episodes (a vector env restarts them in place): nothing found,
        owed or entered."""
        self.found[episodes], self.owed[episodes] = False, 0.0
        gone = set(np.asarray(episodes).tolist())
        self.entered = {key for key in self.entered if key[0] not in gone}

    def __call__(self, episodes: np.ndarray, poses: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """The step's term of each row: ``episodes`` (K,) their episode indices, ``poses``
        (K, 3) where the robots are now, ``inputs`` (K, 16) what they sensed this step."""
        light = inputs[:, LIGHT_OFFSET:]
        before = self.found[episodes]
        self.found[episodes] |= np.minimum(-light[:, 2], -light[:, 3]) >= FOUND
        cells = np.floor(poses[:, :2] / SEARCH_CELL).astype(np.int64)
        terms = np.zeros(len(episodes))
        for row in np.flatnonzero(~self.found[episodes]).tolist():  # still searching
            key = (int(episodes[row]), int(cells[row, 0]), int(cells[row, 1]))
            if key not in self.entered:
                self.entered.add(key)
                terms[row] = self.k8
        if not self.at_lamp:
            return terms
        self.owed[episodes] += terms
        faced_now = self.found[episodes] & ~before
        return np.where(faced_now, self.owed[episodes], 0.0)


# The terms' formulas, compiled as ``ens3.common.terms`` writes them (one source for the
# worker, the plausibility bound and the tests).
obstacle_term_at = jit(Motion.at)
"""Eq. (2) for one step of one robot, from its two wheel outputs."""
light_term_at = jit(Light.at)
facing_term_at = jit(Facing.at)
reverse_term_at = jit(Reversing.at)
"""The reversing cost for one step of one robot: ``k6`` times the backward part of each
wheel output."""


@jit
def phototaxis_term_at(light: np.ndarray, k3: float, k4: float, k5: float) -> float:
    """Eq. (3) plus the facing term for one step of one robot, from its 8 preprocessed light
    inputs ``l0..l7``."""
    return light_term_at(light, k3, k4) + facing_term_at(light, k5)


@jit
def add_step_terms(kind: int, k: np.ndarray, out: np.ndarray, inputs: np.ndarray,
                   fitness: np.ndarray) -> None:
    """Add each robot's step term to its episode sum, ``k`` being (k1, …, k7): eq. (2) from the
    wheel outputs ``out`` (K, 2), or eq. (3), the facing term and the reversing cost, plus k7
    times eq. (2)."""
    for r in range(len(fitness)):
        motion = obstacle_term_at(out[r, 0], out[r, 1], k[0], k[1])
        if kind == OBSTACLE:
            fitness[r] += motion
        else:
            fitness[r] += (phototaxis_term_at(inputs[r, LIGHT_OFFSET:], k[2], k[3], k[4])
                           + reverse_term_at(out[r, 0], out[r, 1], k[5]) + k[6] * motion)


KERNEL_WEIGHTS = ("k1", "k2", "k3", "k4", "k5", "k6", "k7")  # add_step_terms's k, in order


def task_terms(task: TaskConfig) -> tuple[int, np.ndarray]:
    """The task as ``add_step_terms`` takes it: kind and its constants k1 … k7."""
    k = np.array([getattr(task, name) for name in KERNEL_WEIGHTS])
    return (OBSTACLE if task.kind == "obstacle" else PHOTOTAXIS), k


def obstacle_term(left: np.ndarray | float, right: np.ndarray | float,
                  task: TaskConfig) -> np.ndarray:
    """Eq. (2) for one step, elementwise over robots (:func:`obstacle_term_at`)."""
    return np.asarray(_obstacle(left, right, task.k1, task.k2))


def phototaxis_term(light: np.ndarray | Sequence[float], task: TaskConfig) -> np.ndarray:
    """Eq. (3) and the facing term for one step, from the 8 preprocessed light inputs (last
    axis)."""
    lt = np.ascontiguousarray(light, dtype=float)
    flat = lt.reshape(-1, 8)
    terms = np.array([phototaxis_term_at(row, task.k3, task.k4, task.k5) for row in flat])
    return terms.reshape(lt.shape[:-1]) if lt.ndim > 1 else terms[0]


def reverse_term(left: np.ndarray | float, right: np.ndarray | float,
                 task: TaskConfig) -> np.ndarray:
    """The reversing cost for one step, elementwise over robots (:func:`reverse_term_at`)."""
    return np.asarray(_reverse(left, right, task.k6))


def step_fitness(task: TaskConfig) -> StepFitness:
    """The per-step term of the task, as a function of (left, right, inputs) of K robots."""
    if task.kind == "obstacle":
        return lambda left, right, _inputs: obstacle_term(left, right, task)
    return lambda left, right, inputs: phototaxis_term(
        inputs[:, LIGHT_OFFSET : LIGHT_OFFSET + 8], task
    ) + reverse_term(left, right, task) + task.k7 * obstacle_term(left, right, task)


_obstacle = np.vectorize(obstacle_term_at, otypes=[float])
_reverse = np.vectorize(reverse_term_at, otypes=[float])


def cost(genome: Genome, task: TaskConfig) -> float:
    """Network cost of a genome (``TaskConfig.network_cost``)."""
    return task.network_cost(len(genome.hidden_ids), len(genome.synapses))


def total_fitness(episode_fitnesses: Sequence[float], genome: Genome, task: TaskConfig) -> float:
    """A genome's fitness over its episodes (``TaskConfig.total_fitness``)."""
    return task.total_fitness(episode_fitnesses, len(genome.hidden_ids), len(genome.synapses))
