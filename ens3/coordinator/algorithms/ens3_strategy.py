"""ENS³ as a strategy: p(t+1) = S·E·V p(t) (Pasemann et al., section 2; docs/design.md §4).

``ask(0)``: empty networks, or copies of the expanded seed module (section 2.1). ``ask(g+1)``:
selection S (Poisson ranking) on the generation told last, then variation V on copies of the
parents. Survivors keep their number and are evaluated again. The state is the last told
generation (its genomes and their fitness) and nothing else, so a resumed coordinator needs no
replay: the loop restores it from the stored generation and tells it the stored fitness.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ens3.common.experiment import Experiment
from ens3.common.live import LiveParams
from ens3.common.network import Genome
from ens3.coordinator.algorithms.modules import initial_population
from ens3.coordinator.algorithms.selection import select
from ens3.coordinator.algorithms.strategy import Proposal, keep
from ens3.coordinator.algorithms.variation import mutate


@dataclass(frozen=True)
class Ens3State:
    """The last generation asked (its genomes, in proposal order, which is the loop's number
    order: kept members first by their old order, then the new ones) and, once told, its
    fitness. Empty before the first ``ask``."""

    population: tuple[Genome, ...] = ()
    fitness: tuple[float, ...] | None = None


class Ens3Strategy:
    name = "ens3"
    replays = False

    def __init__(self, exp: Experiment, module: Genome | None):
        self.exp, self.module = exp, module

    def init(self, params: LiveParams) -> Ens3State:
        return Ens3State()

    def ask(self, state: Ens3State, params: LiveParams,
            rng: np.random.Generator) -> tuple[list[Proposal], Ens3State]:
        if not state.population:  # generation 0: empty networks or copies of the module
            mode = self.exp.module.mode if self.exp.module else "free"
            genomes = initial_population(params.selection.size, params.task.inputs,
                                         self.exp.outputs, self.module, mode)
            proposals = [Proposal(g) for g in genomes]
        else:
            if state.fitness is None:
                raise ValueError("ENS³: ask before the last generation was told")
            proposals = breed(state.population, state.fitness, params, rng)
        return proposals, Ens3State(tuple(_canonical(p.genome) for p in proposals))

    def tell(self, state: Ens3State, fitnesses: Sequence[float]) -> Ens3State:
        return Ens3State(state.population, tuple(float(f) for f in fitnesses))

    def restore(self, params: LiveParams, population: Sequence[Genome]) -> Ens3State:
        return Ens3State(tuple(population))


def breed(population: Sequence[Genome], fitness: Sequence[float], params: LiveParams,
          rng: np.random.Generator) -> list[Proposal]:
    """Select survivors and parents (S), make mutated copies (V): the survivors, in their old
    order (they keep their numbers), then the children, in the order selection drew them."""
    plan = select(np.array(fitness), params.selection, rng)
    elites = set(plan.survivors[: params.selection.elites])
    kept = [keep(population[i], i, elite=i in elites) for i in sorted(plan.survivors)]
    children = []
    for parent in plan.children:
        genome, mutations = mutate(population[parent], params.variation, rng)
        children.append(Proposal(genome, parent, tuple(mutations)))
    return kept + children


def _canonical(genome: Genome) -> Genome:
    """The genome as the store gives it back (a resumed run must breed from the very same
    values an uninterrupted one does)."""
    return Genome.model_validate(genome.model_dump(exclude_none=True))
