"""Algorithms as strategies (docs/design.md §4): the seam between the loop and an algorithm.

The shape is evosax's and pycma's: ``init(params)`` makes a state; ``ask(state, params, rng)``
returns the generation's :class:`Proposal` list and the next state; ``tell(state, fitnesses)``
returns the state after scoring, ``fitnesses[i]`` being proposal ``i``'s. The state is a value
of the strategy's own type; the RNG is passed in (``breeding_rng(run seed, generation)``), so a
strategy is a function of the seed and the fitness values it was told — nothing else.

A proposal is a genome with its parent and its mutation record; the parent is an *index* into
the proposals of the generation told last. A strategy knows nothing of storage: the loop
(``ens3.coordinator.evolution``) numbers the individuals (a kept proposal keeps its parent's
number, a new one gets the next free number, in proposal order), gives them their roles and
writes the rows. Every strategy's genomes are ``ens3.network/1`` genomes (tanh units, eq. (1)
dynamics), evaluated by the same workers, simulator, fitness and episodes.

Resume (a coordinator killed and restarted): the state is **re-derived** from the DB, not
pickled into it. A strategy whose state is only the generation asked last (``replays =
False``: ENS³) is handed that generation's genomes (``restore``). One whose state is more
(``replays = True``: NEAT's species and innovation numbers, CMA-ES's mean, step size and
covariance) is replayed: ``init``, then ``ask``/``tell`` for every stored generation with the
stored fitness values (SQLite REALs are the very doubles that were told). Why not a pickle:
pickles of third-party objects (neat-python, cma) break across library versions and would make
the DB hold code, while replay needs only what the lineage already stores — and the loop checks
it: a replayed generation that does not give the stored individuals is an error, not a silent
fork. Replay costs milliseconds per generation (no episodes are run).

The peers' libraries keep their own mutable objects (a ``neat.Population``, a
``cma.CMAEvolutionStrategy``) inside the state: a state handed to ``ask`` or ``tell`` is
consumed, and only the returned one may be used again.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar, Protocol, Self, TypeVar

import numpy as np
from pydantic import BaseModel

from ens3.common.errors import Ens3Error
from ens3.common.experiment import Experiment
from ens3.common.live import LiveParams
from ens3.common.network import Genome

S = TypeVar("S")


@dataclass(frozen=True)
class Proposal:
    """One member of the generation ``ask`` proposes.

    ``parent``: index of the parent among the proposals of the generation told last (None: an
    individual made from nothing, as in a first generation). ``kept``: the parent itself,
    unchanged, evaluated again (an ENS³ survivor, a NEAT elite); it keeps its number.
    ``elite``: a kept member that selection protects. ``mutations``: what was done to the
    parent, one record per operation (empty for kept and parentless proposals).
    """

    genome: Genome
    parent: int | None = None
    mutations: tuple[str, ...] = ()
    kept: bool = False
    elite: bool = False


def keep(genome: Genome, index: int, elite: bool = False) -> Proposal:
    """The member ``index`` of the generation told last, kept unchanged."""
    return Proposal(genome, index, (), kept=True, elite=elite)


class Strategy(Protocol[S]):
    """An evolutionary algorithm behind the ask/tell seam, over states of type ``S``."""

    name: str
    replays: bool  # True: resume replays every stored generation to rebuild the state

    def init(self, params: LiveParams) -> S: ...

    def ask(self, state: S, params: LiveParams,
            rng: np.random.Generator) -> tuple[list[Proposal], S]:
        """The next generation's proposals (the first generation's after ``init``)."""
        ...

    def tell(self, state: S, fitnesses: Sequence[float]) -> S:
        """The state once the proposals of the last ``ask`` scored ``fitnesses`` (in order)."""
        ...

    def restore(self, params: LiveParams, population: Sequence[Genome]) -> S:
        """The state right after an ``ask`` that proposed ``population`` (in proposal order);
        asked only of a strategy with ``replays = False``."""
        ...


class StrategyConfig(BaseModel):
    """A strategy's own experiment table (``[neat]``), its model beside the strategy's code; the
    registry adds it to the experiment model under the strategy's name."""

    @classmethod
    def of(cls, exp: Experiment) -> Self:
        """This strategy's table of ``exp`` (its defaults if the file has none)."""
        table = exp.strategy_table(cls.table)
        if not isinstance(table, cls):
            raise Ens3Error(f"{cls.table}: the experiment was read without the strategies' tables")
        return table

    table: ClassVar[str]  # the table's name: the strategy's registered name
