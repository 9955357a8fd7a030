"""CMA-ES (the ``cma`` package; Hansen & Ostermeier 2001) over the weights of a fixed network.

The network is fixed and fully recurrent at the output layer: every input and every output
feeds every output, self-loops included — for 8 inputs and 2 outputs, 8·2 + 2·2 = 20 weights,
no hidden neurons, biases 0 (ENS³'s default). CMA-ES searches those weights (a vector, in the
order of :func:`synapse_pairs`); each candidate is written as an ``ens3.network/1`` genome and
evaluated by ens3's workers like any individual. ``cma`` minimises, so it is told −fitness.

Every candidate is a new individual (the loop numbers them ``generation·λ + i``), with no
parent: CMA-ES has a distribution, not parents. Determinism: ``cma`` samples through its ``randn`` option, which
here draws from the generation's ``breeding_rng`` (:class:`_Randn`), never from numpy's global
state; its own ``seed`` option is therefore unused.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cma
import numpy as np

from ens3.common.experiment import Experiment
from ens3.common.live import LiveParams
from ens3.common.network import Genome
from ens3.coordinator.algorithms.cmaes_params import CmaesParams
from ens3.coordinator.algorithms.strategy import Proposal


def synapse_pairs(inputs: int, outputs: int) -> list[tuple[int, int]]:
    """(source, target) of every weight: all inputs and outputs into every output."""
    return [(s, inputs + o) for o in range(outputs) for s in range(inputs + outputs)]


def to_genome(x: np.ndarray, inputs: int, outputs: int) -> Genome:
    synapses = [{"source": s, "target": t, "weight": float(w)}
                for (s, t), w in zip(synapse_pairs(inputs, outputs), x, strict=True)]
    neurons = [{"id": inputs + o} for o in range(outputs)]
    return Genome.model_validate({"inputs": inputs, "outputs": outputs, "neurons": neurons,
                                  "synapses": synapses})


class _Randn:
    """``cma``'s ``randn(lam, n)`` option, drawing from the generator set for this ask."""

    def __init__(self) -> None:
        self.rng = np.random.default_rng(0)

    def __call__(self, *shape: int) -> np.ndarray:
        return self.rng.standard_normal(shape)


@dataclass(frozen=True)
class CmaesState:
    """``cma``'s strategy object (mean, step size, covariance: mutable, consumed by the next
    call), its sampler, and the candidates asked last."""

    es: Any
    randn: _Randn
    asked: tuple[np.ndarray, ...] = ()


class CmaesStrategy:
    name = "cmaes"
    replays = True

    def __init__(self, exp: Experiment):
        self.exp = exp

    def init(self, params: LiveParams) -> CmaesState:
        p = CmaesParams.of(self.exp)
        n = len(synapse_pairs(params.task.inputs, self.exp.outputs))
        randn = _Randn()
        opts = {"popsize": p.popsize, "randn": randn, "bounds": [-p.weight_limit, p.weight_limit],
                "verbose": -9, "verb_disp": 0, "verb_log": 0, "verb_filenameprefix": "",
                "tolfun": 0, "tolx": 0, "tolfunhist": 0, "tolstagnation": 10**9,
                "tolflatfitness": 10**9, "tolconditioncov": False}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # cma warns about options it will not use
            es = cma.CMAEvolutionStrategy(np.zeros(n), p.sigma0, opts)
        return CmaesState(es, randn)

    def ask(self, state: CmaesState, params: LiveParams,
            rng: np.random.Generator) -> tuple[list[Proposal], CmaesState]:
        state.randn.rng = rng
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            asked = tuple(np.asarray(x, dtype=float) for x in state.es.ask())
        inputs, outputs = params.task.inputs, self.exp.outputs
        return ([Proposal(to_genome(x, inputs, outputs)) for x in asked],
                CmaesState(state.es, state.randn, asked))

    def tell(self, state: CmaesState, fitnesses: Sequence[float]) -> CmaesState:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            state.es.tell(list(state.asked), [-float(f) for f in fitnesses])  # cma minimises
        return CmaesState(state.es, state.randn)

    def restore(self, params: LiveParams, population: Sequence[Genome]) -> CmaesState:
        raise NotImplementedError("CMA-ES's state is replayed, not restored")
