"""Algorithms as strategies (docs/design.md §4): the seam between the loop and an algorithm.

The shape is evosax's: ``init`` makes a state, ``ask(state, generation, …, rng)`` returns the
generation's individuals and a new state, ``tell(state, generation, members, fitness)`` returns
the state after scoring. The state is an explicit value the strategy owns; the RNG is passed in
(``breeding_rng(run seed, generation)``), so a strategy is a function of the seed and the
fitness values it was told — nothing else.

The coordinator, store, workers and lineage do not care which strategy runs: every strategy's
individuals are ``ens3.network/1`` genomes (tanh units, eq. (1) dynamics), evaluated by the same
workers, simulator, fitness and episodes.

Resume (a coordinator killed and restarted): the state is **re-derived** from the DB, not
pickled into it. A strategy whose state is more than the last scored generation
(``replays = True``: NEAT's species and innovation numbers, CMA-ES's mean, step size and
covariance) is replayed: ``init``, then ``ask``/``tell`` for every stored generation with the
stored fitness values (SQLite REALs are the very doubles that were told). Why not a pickle:
pickles of third-party objects (neat-python, cma) break across library versions and would make
the DB hold code, while replay needs only what the lineage already stores — and it checks it:
a replayed generation that does not give the stored individuals is an error, not a silent fork.
Replay costs milliseconds per generation (no episodes are run).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from ens3.common.live import LiveParams
from ens3.common.network import Genome
from ens3.coordinator.store.records import MemberInfo, NewIndividual, NewMember


@dataclass(frozen=True)
class Batch:
    """What ``ask`` proposes for one generation.

    ``individuals``: the new individuals (rows to insert); ``roster``: every member of the
    generation, new ones and kept ones (an ENS³ survivor, a NEAT elite) alike.
    """

    individuals: list[NewIndividual]
    roster: list[NewMember]


class Strategy(Protocol):
    """An evolutionary algorithm behind the ask/tell seam."""

    name: str
    replays: bool  # True: resume must replay every stored generation to rebuild the state

    def init(self, params: LiveParams) -> Any: ...

    def ask(
        self, state: Any, generation: int, params: LiveParams, rng: np.random.Generator,
        next_number: int,
    ) -> tuple[Batch, Any]:
        """The individuals of ``generation``; ``next_number`` is the first free number (a
        strategy that replays numbers its individuals itself and ignores it)."""
        ...

    def tell(
        self, state: Any, generation: int, members: Sequence[MemberInfo], fitness: dict[int, float]
    ) -> Any: ...


def new_individual(
    number: int, genome: Genome, parent: int | None, generation: int, mutations: list[str]
) -> NewIndividual:
    """The lineage row of an individual."""
    return NewIndividual(
        number=number,
        genome=genome.model_dump(exclude_none=True),
        parent_number=parent,
        birth_generation=generation,
        mutations=mutations,
        hidden=len(genome.hidden_ids),
        synapses=len(genome.synapses),
    )
