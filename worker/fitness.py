"""Fitness functions of the paper (Pasemann et al., eqs. 2 and 3) and the network cost terms.

* obstacle avoidance, eq. (2), per step: ``k1·(m1 + m2) − k2·|m1 − m2|``, ``m_i = max(0, out_i)``
  — fast straight forward motion scores, turning and reversing do not.
* phototropism, eq. (3), per step: ``k3·in_f + k4·|in_f − in_r|`` with ``in_f = l0+l2+l3+l5`` and
  ``in_r = l6+l7`` on the light inputs ``l0..l7`` (network inputs 8..15, in [−1, 0], more
  negative when brighter). With k3 < 0 and k4 > 0 (the defaults −1 and 0.5), light in front
  scores positive, and more so when the rear is dark: facing a lamp scores highest.
* total = mean over an individual's episodes − cost_neuron·hidden − cost_synapse·synapses.

Episode sums are raw (no cost); the cost is taken once per individual by
``TaskConfig.total_fitness``, the one place the total is written.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from ens3.common.network import Genome
from ens3.common.task import TaskConfig

LIGHT_OFFSET = 8  # light inputs follow the 8 proximity inputs
FRONT = (0, 2, 3, 5)  # in_f: four of the six front light sensors, as in the paper
REAR = (6, 7)  # in_r: the two rear light sensors

StepFitness = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""(left (K,), right (K,), inputs (K, m)) -> the step's term for each of K robots."""


def obstacle_term(left: np.ndarray | float, right: np.ndarray | float,
                  task: TaskConfig) -> np.ndarray:
    """Eq. (2) for one step, from the two wheel outputs (elementwise over robots)."""
    m1, m2 = np.maximum(0.0, left), np.maximum(0.0, right)
    return task.k1 * (m1 + m2) - task.k2 * np.abs(m1 - m2)


def phototaxis_term(light: np.ndarray | Sequence[float], task: TaskConfig) -> np.ndarray:
    """Eq. (3) for one step, from the 8 preprocessed light inputs ``l0..l7`` (last axis)."""
    lt = np.asarray(light, dtype=float)
    in_f = lt[..., FRONT[0]] + lt[..., FRONT[1]] + lt[..., FRONT[2]] + lt[..., FRONT[3]]
    in_r = lt[..., REAR[0]] + lt[..., REAR[1]]
    return task.k3 * in_f + task.k4 * np.abs(in_f - in_r)


def step_fitness(task: TaskConfig) -> StepFitness:
    """The per-step term of the task, as a function of (left, right, inputs) of K robots."""
    if task.kind == "obstacle":
        return lambda left, right, _inputs: obstacle_term(left, right, task)
    return lambda _left, _right, inputs: phototaxis_term(
        inputs[:, LIGHT_OFFSET : LIGHT_OFFSET + 8], task
    )


def cost(genome: Genome, task: TaskConfig) -> float:
    """Network cost of a genome (``TaskConfig.network_cost``)."""
    return task.network_cost(len(genome.hidden_ids), len(genome.synapses))


def total_fitness(episode_fitnesses: Sequence[float], genome: Genome, task: TaskConfig) -> float:
    """A genome's fitness over its episodes (``TaskConfig.total_fitness``)."""
    return task.total_fitness(episode_fitnesses, len(genome.hidden_ids), len(genome.synapses))
