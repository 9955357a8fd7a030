"""The contract every registered strategy keeps (``registry.STRATEGIES``): ask/tell, the same
generations under the same seed, and resume — replayed or restored — as if never stopped.

Each test runs for every entry of the registry: a strategy added there is held to it at once.
Fitness is a fixed function of the genome (its summed positive weights), no episodes run.
"""

from __future__ import annotations

from typing import Any

import pytest

from ens3.common.live import LiveParams
from ens3.common.network import Genome
from ens3.common.seeding import breeding_rng
from ens3.coordinator.algorithms.registry import STRATEGIES, make_strategy
from ens3.coordinator.algorithms.strategy import Proposal, Strategy
from tests.coordinator.test_evolution import experiment

SMALL: dict[str, dict[str, Any]] = {  # smaller than the defaults, to stay fast
    "neat": {"neat": {"pop_size": 10}}, "cmaes": {"cmaes": {"popsize": 8}}}
GENERATIONS = 4
SEED = 11


def _fitness(genome: Genome) -> float:
    return sum(max(0.0, s.weight) for s in genome.synapses) - 0.1 * len(genome.hidden_ids)


def _setup(name: str) -> tuple[Strategy[Any], LiveParams]:
    exp = experiment(algorithm=name, **SMALL.get(name, {}))
    return make_strategy(exp, None), LiveParams.initial(exp)


def _shape(proposals: list[Proposal]) -> list[tuple[Any, ...]]:
    return [(p.genome.model_dump(), p.parent, p.mutations, p.kept, p.elite) for p in proposals]


def _evolve(strategy: Strategy[Any], params: LiveParams, generations: int,
            state: Any = None, start: int = 0, seed: int = SEED
            ) -> tuple[list[list[Proposal]], Any]:
    """``generations`` ask/tell rounds from ``state`` (``init`` if None); the proposals of each
    and the state after the last tell."""
    state = strategy.init(params) if state is None else state
    asked = []
    for g in range(start, start + generations):
        proposals, state = strategy.ask(state, params, breeding_rng(seed, g))
        asked.append(proposals)
        state = strategy.tell(state, [_fitness(p.genome) for p in proposals])
    return asked, state


@pytest.mark.parametrize("name", sorted(STRATEGIES))
def test_ask_proposes_networks_the_workers_can_run_and_tell_takes_their_fitness(
        name: str) -> None:
    """Each ask proposes a non-empty generation of genomes with the task's inputs and the
    experiment's outputs, parents naming members of the generation told last (none at first);
    each tell takes one fitness per proposal."""
    strategy, params = _setup(name)
    asked, _ = _evolve(strategy, params, GENERATIONS)
    assert strategy.name == name
    for g, proposals in enumerate(asked):
        assert proposals
        before = len(asked[g - 1]) if g else 0
        for p in proposals:
            assert (p.genome.inputs, p.genome.outputs) == (params.task.inputs, 2)
            assert p.parent is None if g == 0 else p.parent is None or 0 <= p.parent < before
            assert not p.kept or p.parent is not None


@pytest.mark.parametrize("name", sorted(STRATEGIES))
def test_the_same_seed_proposes_the_same_generations(name: str) -> None:
    """Two strategies built from the same experiment, asked with the same generators and told
    the same fitness values, propose the very same generations; another seed's differ (from
    its first generation on, or, where that one is fixed — ENS³'s empty networks — later)."""
    first, _ = _evolve(*_setup(name), GENERATIONS)
    again, _ = _evolve(*_setup(name), GENERATIONS)
    other, _ = _evolve(*_setup(name), GENERATIONS, seed=SEED + 1)
    assert [_shape(a) for a in first] == [_shape(a) for a in again]
    assert [_shape(a) for a in first] != [_shape(a) for a in other]


@pytest.mark.parametrize("name", sorted(STRATEGIES))
def test_a_resumed_strategy_goes_on_as_if_never_stopped(name: str) -> None:
    """Stopped after two generations and rebuilt as the loop rebuilds it — replayed from the
    stored fitness values (``replays``) or restored from the last generation's genomes — a
    fresh strategy object proposes the generations the uninterrupted one proposes."""
    whole, _ = _evolve(*_setup(name), GENERATIONS)
    strategy, params = _setup(name)  # a new process: nothing of the first object survives
    if strategy.replays:
        _, state = _evolve(strategy, params, 2)  # init, then ask/tell with the stored values
    else:
        state = strategy.restore(params, [p.genome for p in whole[1]])
        state = strategy.tell(state, [_fitness(p.genome) for p in whole[1]])
    rest, _ = _evolve(strategy, params, GENERATIONS - 2, state, start=2)
    assert [_shape(a) for a in rest] == [_shape(a) for a in whole[2:]]
