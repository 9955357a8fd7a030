"""What an episode is scored by: the paper's fitness functions (eqs. 2, 3) and cost terms."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from ens3.common import limits as L
from ens3.common.terms import NeuronCost, SynapseCost, Weight, weights

TaskKind = Literal["obstacle", "phototaxis"]
SearchPays = Literal["always", "at_lamp"]


def _weight(weight: str | Weight) -> Any:
    """A weight's field: default, bounds and description as its term states them."""
    w = weights()[weight] if isinstance(weight, str) else weight
    return Field(w.default, ge=-L.MAX_PARAM if w.low is None else w.low, le=L.MAX_PARAM,
                 description=w.description)


class TaskConfig(BaseModel):
    """Fitness parameters; each weight's default, bounds and formula are its term's
    (``ens3.common.terms``).

    * obstacle (eq. 2): F = Σ_t k1·(m1+m2) − k2·|m1−m2|, m_i = max(0, out_i).
    * phototaxis (eq. 3): F = Σ_t k3·in_f + k4·|in_f − in_r|, in_f = l0+l2+l3+l5,
      in_r = l6+l7 on the light inputs, which lie in [−1, 0] and are more negative when
      brighter. k3 < 0 turns "bright in front" into a positive score; k4 > 0 adds the
      front-rear contrast, so facing a lamp scores highest.
    * phototaxis facing term (not the paper's): + k5·min(−l2, −l3) per step; k5 = 0 (the
      default) is eq. (3) alone (ens3/worker/fitness.py, docs/phototaxis.md).
    * phototaxis reversing cost (not the paper's): + k6·(min(0, out_1) + min(0, out_2)) per
      step on the wheel outputs; k6 = 0 (the default) leaves it out.
    * phototaxis with eq. (2) (not the paper's combination): + k7·(k1·(m1+m2) − k2·|m1−m2|) per
      step — straight, fast motion while searching; k7 = 0 (the default) leaves it out.
    * phototaxis search term (not the paper's): + k8 for each 100 mm cell of the floor the robot
      enters for the first time in the episode, until it first faces a lamp; k8 = 0 (the
      default) leaves it out. It reads the robot's position, so only a simulated robot has it.
      ``search_pays = "at_lamp"`` pays those cells together at the step the lamp is first
      faced, so a search that never reaches a lamp earns nothing ("always", the default, pays
      each cell as it is entered).
    * total = mean over episodes − cost_neuron·hidden − cost_synapse·synapses; with
      ``worst_share`` s < 1 (not the paper's) the mean is over the worst ⌈s·n⌉ of the n
      episodes only, so a controller is paid for the starts it handles worst.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    kind: TaskKind = "obstacle"
    steps: int = Field(2000, ge=1, le=L.MAX_STEPS, description="episode length T, control steps")
    episodes: int = Field(1, ge=1, le=L.MAX_EPISODES, description="episodes per individual and generation")
    k1: float = _weight("k1")
    k2: float = _weight("k2")
    k3: float = _weight("k3")
    k4: float = _weight("k4")
    k5: float = _weight("k5")
    k6: float = _weight("k6")
    k7: float = _weight("k7")
    k8: float = _weight("k8")
    search_pays: SearchPays = Field(
        "always", description="search term: pay each cell as it is entered (always) or all "
        "of them when the lamp is first faced (at_lamp: a search that finds nothing earns 0)")
    worst_share: float = Field(
        1.0, gt=0.0, le=1.0, description="total fitness: the mean over the worst ⌈share·n⌉ "
        "of an individual's n episodes; 1 = the mean of all (the paper's)")
    cost_neuron: float = _weight(NeuronCost.weight)
    cost_synapse: float = _weight(SynapseCost.weight)

    @property
    def inputs(self) -> int:
        """Network inputs: 8 proximity, plus 8 light for phototaxis."""
        return 8 if self.kind == "obstacle" else 16

    def network_cost(self, hidden: int, synapses: int) -> float:
        """``cost_neuron·hidden + cost_synapse·synapses`` (``terms.NeuronCost``, ``SynapseCost``)."""
        return (NeuronCost.of(self.cost_neuron, hidden)
                + SynapseCost.of(self.cost_synapse, synapses))

    def total_fitness(self, episodes: Sequence[float], hidden: int, synapses: int) -> float:
        """An individual's fitness: the mean of its episodes' fitness (of the worst
        ``worst_share`` of them) minus its network cost.

        The one place this formula is written: the coordinator scores with it, the worker
        and analysis use it through ``worker.fitness.total_fitness``.
        """
        if len(episodes) == 0:
            raise ValueError("total fitness needs at least one episode")
        return float(np.mean(self.counted(episodes))) - self.network_cost(hidden, synapses)

    def counted(self, episodes: Sequence[float]) -> Sequence[float]:
        """The episodes the total is the mean of: all of them, or the worst ⌈share·n⌉."""
        if self.worst_share >= 1.0:
            return episodes  # the paper's mean, summed in the given order
        # the 1e-9: 0.28 · 25 is 7.000000000000001 in floats, and must keep 7 episodes
        keep = max(1, math.ceil(self.worst_share * len(episodes) - 1e-9))
        return sorted(episodes)[:keep]
