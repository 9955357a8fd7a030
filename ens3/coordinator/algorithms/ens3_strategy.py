"""ENS³ as a strategy: p(t+1) = S·E·V p(t) (Pasemann et al., section 2; docs/design.md §4).

``ask(0)``: empty networks, or copies of the expanded seed module (section 2.1). ``ask(g+1)``:
selection S (Poisson ranking) on the generation told last, then variation V on copies of the
parents. Survivors keep their number and are evaluated again. The state is the last told
generation (its members and their fitness) and nothing else, so a resumed coordinator needs no
replay: the loop tells it the stored generation before it asks for the next one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ens3.common.experiment import Experiment
from ens3.common.network import Genome
from ens3.coordinator.algorithms.modules import initial_population
from ens3.coordinator.algorithms.selection import select
from ens3.coordinator.algorithms.strategy import Batch, new_individual
from ens3.coordinator.algorithms.variation import mutate
from ens3.coordinator.store.records import MemberInfo, NewIndividual, NewMember

if TYPE_CHECKING:
    from ens3.common.live import LiveParams


@dataclass(frozen=True)
class Told:
    """The ENS³ state: the last scored generation."""

    members: Sequence[MemberInfo]
    fitness: dict[int, float]


class Ens3Strategy:
    name = "ens3"
    replays = False

    def __init__(self, exp: Experiment, module: Genome | None):
        self.exp, self.module = exp, module

    def init(self, params: LiveParams) -> Told | None:
        return None

    def ask(
        self, state: Told | None, generation: int, params: LiveParams, rng: np.random.Generator,
        next_number: int,
    ) -> tuple[Batch, Told | None]:
        if state is None:  # generation 0 (nothing told yet)
            mode = self.exp.module.mode if self.exp.module else "free"
            genomes = initial_population(params.selection.size, params.task.inputs,
                                         self.exp.outputs, self.module, mode)
            inds = [new_individual(i, g, None, 0, []) for i, g in enumerate(genomes)]
            return Batch(inds, [NewMember(i.number, "initial") for i in inds]), None
        children, roster = breed(state.members, state.fitness, params, rng, next_number,
                                 generation)
        return Batch(children, roster), state

    def tell(
        self, state: Told | None, generation: int, members: Sequence[MemberInfo],
        fitness: dict[int, float],
    ) -> Told:
        return Told(members, fitness)


def breed(
    members: Sequence[MemberInfo],
    fitness: dict[int, float],
    params: LiveParams,
    rng: np.random.Generator,
    next_number: int,
    generation: int,
) -> tuple[list[NewIndividual], list[NewMember]]:
    """Select survivors and parents (S), make mutated copies (V). Survivors keep their number."""
    values = np.array([fitness[m.number] for m in members])
    plan = select(values, params.selection, rng)
    elites = set(plan.survivors[: params.selection.elites])
    roster = [NewMember(members[i].number, "elite" if i in elites else "survivor")
              for i in plan.survivors]
    children: list[NewIndividual] = []
    for parent_index in plan.children:
        parent = members[parent_index]
        genome, mutations = mutate(Genome.model_validate(parent.genome), params.variation, rng)
        child = new_individual(next_number + len(children), genome, parent.number, generation,
                               mutations)
        children.append(child)
        roster.append(NewMember(child.number, "child"))
    return children, roster
