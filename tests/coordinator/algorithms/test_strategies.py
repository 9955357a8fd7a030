"""The ask/tell seam: NEAT and CMA-ES through the same loop, store and lineage as ENS³."""

from __future__ import annotations

import random
from pathlib import Path

import neat
import numpy as np
import pytest

from ens3.common.errors import Ens3Error
from ens3.common.live import LiveParams
from ens3.common.network import Network, load_genome
from ens3.common.seeding import breeding_rng
from ens3.coordinator.algorithms.cmaes_strategy import CmaesStrategy, synapse_pairs
from ens3.coordinator.algorithms.ens3_strategy import Ens3Strategy
from ens3.coordinator.algorithms.neat_strategy import NeatStrategy, neat_config, to_genome
from ens3.coordinator.algorithms.strategy import Proposal, keep
from ens3.coordinator.evolution import Evolution
from ens3.coordinator.evolution import number as number_proposals
from ens3.coordinator.store.memory import MemoryStore
from tests.coordinator.test_evolution import (
    WORLDS,
    FakeDispatcher,
    experiment,
    lineage,
    run_to_end,
)

PEERS = {
    "neat": {"algorithm": "neat", "neat": {"pop_size": 10}},
    "cmaes": {"algorithm": "cmaes", "cmaes": {"popsize": 8}},
}


@pytest.mark.parametrize("algorithm", sorted(PEERS))
def test_peer_lineage_is_seed_determined_and_survives_a_crash(algorithm: str) -> None:
    """Same seed → same lineage; a coordinator killed after 3 generations and resumed (state
    replayed from the store) ends with the uninterrupted lineage; another seed differs."""
    exp = experiment(**PEERS[algorithm])
    whole = lineage(*run_to_end(exp))
    assert whole == lineage(*run_to_end(exp))
    assert whole != lineage(*run_to_end(experiment(seed=8, **PEERS[algorithm])))
    store = MemoryStore()
    run_id = store.create_run(exp.name, {}, exp.seed, "test", LiveParams.initial(exp).to_dict())
    with pytest.raises(KeyboardInterrupt):
        run_to_end(exp, store, run_id, crash_after=3)
    run_to_end(exp, store, run_id)
    assert lineage(store, run_id) == whole


@pytest.mark.parametrize("algorithm", sorted(PEERS))
def test_peers_improve_on_a_fitness_they_can_climb(algorithm: str) -> None:
    """The fake fitness rewards excitatory weights: the last generation's best beats the first's."""
    store, run_id = run_to_end(experiment(generations=12, **PEERS[algorithm]))
    first = max(m.fitness for m in store.members(run_id, 0))
    last = max(m.fitness for m in store.members(run_id, 11))
    assert last > first


def test_neat_elites_keep_their_number_and_children_name_a_parent() -> None:
    """A NEAT elite is the same individual (no new row); a child's parent is in the previous
    generation."""
    store, run_id = run_to_end(experiment(**PEERS["neat"]))
    for g, _, members in lineage(store, run_id)[1:]:
        previous = {m.number for m in store.members(run_id, g - 1)}
        for number, parent, role, _, _ in members:
            assert (number in previous) if role == "elite" else (parent in previous)


def test_a_replay_that_disagrees_with_the_store_is_an_error() -> None:
    """Resuming a run whose stored generations another algorithm made refuses, loudly."""
    neat_exp = experiment(**PEERS["neat"])
    store = MemoryStore()
    params = LiveParams.initial(neat_exp).to_dict()
    run_id = store.create_run(neat_exp.name, {}, neat_exp.seed, "test", params)
    with pytest.raises(KeyboardInterrupt):
        run_to_end(neat_exp, store, run_id, crash_after=2)
    with pytest.raises(Ens3Error, match="replaying cmaes"):
        run_to_end(experiment(**PEERS["cmaes"]), store, run_id)


def test_neat_genome_becomes_an_ens3_network_with_the_same_connections() -> None:
    """Inputs -i-1 → i, outputs j → m+j, hidden after; disabled connections are dropped."""
    exp = experiment(**PEERS["neat"])
    config = neat_config(exp, 8)
    random.seed(3)
    g = next(iter(neat.Population(config).population.values()))
    g.mutate_add_node(config.genome_config)
    (a, b), first = next(iter(g.connections.items()))
    first.enabled = False
    genome = to_genome(g, 8, 2)
    enabled = sum(c.enabled for c in g.connections.values())
    assert len(genome.synapses) == enabled and genome.hidden_ids == [10]
    ids = {-i - 1: i for i in range(8)} | {0: 8, 1: 9}
    pairs = {(s.source, s.target) for s in genome.synapses}
    assert (ids.get(a, 10), ids.get(b, 10)) not in pairs
    Network(genome).step(np.zeros(8))  # a valid network


def test_neat_leaves_the_global_random_state_alone() -> None:
    """neat-python's draws come from a seeded, saved-and-restored global random."""
    exp = experiment(**PEERS["neat"])
    strategy = NeatStrategy(exp)
    p = LiveParams.initial(exp)
    before = random.getstate()
    proposals, state = strategy.ask(strategy.init(p), p, breeding_rng(1, 0))
    strategy.ask(strategy.tell(state, [1.0] * len(proposals)), p, breeding_rng(1, 1))
    assert random.getstate() == before


def test_cmaes_network_is_fully_recurrent_at_the_outputs() -> None:
    """8→2: every input and both outputs feed both outputs, self-loops included (20 weights)."""
    pairs = synapse_pairs(8, 2)
    assert len(pairs) == 20 and (8, 8) in pairs and (9, 8) in pairs and (9, 9) in pairs
    exp = experiment(**PEERS["cmaes"])
    p = LiveParams.initial(exp)
    strategy = CmaesStrategy(exp)
    proposals, _ = strategy.ask(strategy.init(p), p, breeding_rng(1, 0))
    assert len(proposals) == 8
    assert all(len(q.genome.synapses) == 20 and not q.genome.hidden_ids for q in proposals)


MODULE_A = Path(__file__).resolve().parents[3] / "experiments" / "modular" / "module_a.json"


@pytest.mark.parametrize("mode", ["restricted", "semi-restricted", "free"])
def test_module_expansion_runs_end_to_end_through_the_loop(mode: str) -> None:
    """The shipped module A seeds a 16-input phototaxis run: every individual of every
    generation keeps A's synapses (restricted: with A's weights; semi-restricted: the
    structure), while free runs may lose or change them; light inputs get connected."""
    module = load_genome(MODULE_A)
    exp = experiment(task={"kind": "phototaxis", "steps": 10}, generations=8,
                     module={"network": str(MODULE_A), "mode": mode},
                     variation={"insert_synapse": 0.05, "weight_change": 0.5,
                                "delete_synapse": 0.3})
    store = MemoryStore()
    run_id = store.create_run(exp.name, {}, exp.seed, "test", LiveParams.initial(exp).to_dict())
    evo = Evolution(store, FakeDispatcher(store), run_id, exp, WORLDS,
                    lambda: LiveParams.from_dict(store.run(run_id).params), module)
    evo.run()
    new = lambda i: i + 8 if i >= 8 else i  # noqa: E731  # outputs 8, 9 -> 16, 17
    a = {(new(s.source), new(s.target)): s.weight for s in module.synapses}
    kept_weights = kept_structure = True
    grew = False
    for g in range(8):
        for m in store.members(run_id, g):
            syn = {(s["source"], s["target"]): s["weight"] for s in m.genome["synapses"]}
            kept_structure &= set(a) <= set(syn)
            kept_weights &= all(syn.get(k) == w for k, w in a.items())
            grew |= any(k[0] >= 8 for k in syn)  # a light input got connected
    assert m.genome["inputs"] == 16 and grew
    assert kept_structure == (mode != "free")
    assert kept_weights == (mode == "restricted")


def test_the_loop_numbers_proposals_kept_ones_keep_their_parents_number() -> None:
    """The loop, not the strategy, numbers: a kept proposal is its parent (same number, role
    elite or survivor, no new row); new ones count on from the first free number in proposal
    order, naming their parent's number; parentless ones are initial in generation 0."""
    g = load_genome(Path(__file__).resolve().parents[3] / "experiments" / "braitenberg.json")
    first = number_proposals([Proposal(g), Proposal(g)], [], 0, 0)
    assert first.numbers == [0, 1] and [m.role for m in first.roster] == ["initial"] * 2
    proposals = [keep(g, 1, elite=True), keep(g, 0), Proposal(g, 1, ("w 0->8 +0.1",))]
    rows = number_proposals(proposals, [4, 7], 9, 3)
    assert rows.numbers == [7, 4, 9]
    assert [(m.number, m.role) for m in rows.roster] == [(7, "elite"), (4, "survivor"),
                                                         (9, "child")]
    (child,) = rows.individuals
    assert (child.number, child.parent_number, child.birth_generation, child.mutations) == (
        9, 7, 3, ["w 0->8 +0.1"])


def test_ens3_ask_is_a_function_of_state_params_and_rng() -> None:
    """ENS³'s state is a value: asking twice from the same state with equal RNGs proposes the
    same generation, and neither ask nor tell changes the state it was given."""
    exp = experiment()
    strategy = Ens3Strategy(exp, None)
    p = LiveParams.initial(exp)
    proposals, asked = strategy.ask(strategy.init(p), p, breeding_rng(1, 0))
    told = strategy.tell(asked, [float(i % 5) for i in range(len(proposals))])
    assert asked.fitness is None
    a, _ = strategy.ask(told, p, breeding_rng(1, 1))
    b, _ = strategy.ask(told, p, breeding_rng(1, 1))
    assert a == b and any(q.kept for q in a) and any(not q.kept for q in a)
