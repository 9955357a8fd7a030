"""Module expansion (ens3/coordinator/algorithms/modules.py, paper 2.1): renumbering, frozen marks, generation 0."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ens3.common.errors import Ens3Error
from ens3.common.experiment import ModuleMode
from ens3.common.network import Genome, Network
from ens3.common.params import VariationParams
from ens3.coordinator.algorithms.modules import expand_module, initial_population
from ens3.coordinator.algorithms.variation import mutate
from tests.coordinator.algorithms.test_variation import genomes

MODES = st.sampled_from(["restricted", "semi-restricted", "free"])

MODULE = Genome.model_validate(
    {
        "inputs": 2,
        "outputs": 1,
        "neurons": [{"id": 2, "bias": 0.1}, {"id": 3, "bias": -0.2}, {"id": 5}],
        "synapses": [
            {"source": 0, "target": 3, "weight": 1.5},
            {"source": 3, "target": 5, "weight": -1.0},
            {"source": 5, "target": 2, "weight": 0.7},
            {"source": 2, "target": 2, "weight": 1.09},
        ],
    }
)


def test_renumbering_example() -> None:
    """2 in / 1 out grown to 4 in / 2 out: output 2 → 4, new output 5, hidden 3, 5 → 6, 8."""
    g = expand_module(MODULE, 4, 2, "free")
    assert [n.id for n in g.neurons] == [4, 5, 6, 8]
    assert [(n.id, n.bias) for n in g.neurons if n.id != 5] == [(4, 0.1), (6, -0.2), (8, 0.0)]
    edges = [(s.source, s.target, s.weight) for s in g.synapses]
    assert edges == [(0, 6, 1.5), (6, 8, -1.0), (8, 4, 0.7), (4, 4, 1.09)]


@settings(max_examples=60, deadline=None)
@given(genomes(), st.integers(0, 4), st.integers(0, 3), MODES, st.integers(0, 2**32 - 1))
def test_expansion_keeps_the_dynamics(
    module: Genome, more_in: int, more_out: int, mode: ModuleMode, seed: int
) -> None:
    """Fed zeros on the new inputs, the expanded network's old outputs and hidden activities
    follow the module exactly, and the new outputs stay at 0."""
    m, k = module.inputs + more_in, module.outputs + more_out
    big = expand_module(module, m, k, mode)
    small_net, big_net = Network(module), Network(big)
    shift = m + k - module.inputs - module.outputs
    rng = np.random.default_rng(seed)
    for _ in range(15):
        x = rng.uniform(-1, 1, module.inputs)
        a = small_net.step(x)
        b = big_net.step(np.concatenate([x, np.zeros(more_in)]))
        np.testing.assert_allclose(b[: module.outputs], a)
        assert not b[module.outputs :].any()
    hidden = {h + shift: v for h, v in small_net.activities().items() if h in module.hidden_ids}
    assert {h: big_net.activities()[h] for h in hidden} == pytest.approx(hidden)


@settings(max_examples=40, deadline=None)
@given(genomes(), st.integers(0, 3), st.integers(0, 2), MODES)
def test_mode_sets_every_module_mark(
    module: Genome, more_in: int, more_out: int, mode: ModuleMode
) -> None:
    """restricted → "all", semi-restricted → "structure", free → none, on every module item,
    except that semi-restricted keeps an "all" the module file gave an item (a part of the
    module that must not drift) and both restricted modes keep a "sealed" (nothing new may feed
    it); new outputs are never frozen."""
    mark = {"restricted": "all", "semi-restricted": "structure", "free": None}[mode]

    def expected(carried: str | None) -> str | None:
        if carried == "sealed" and mode != "free":
            return "sealed"
        return "all" if mode == "semi-restricted" and carried == "all" else mark

    m, k = module.inputs + more_in, module.outputs + more_out
    g = expand_module(module, m, k, mode)
    new_outputs = set(g.output_ids[module.outputs :])
    assert all(n.frozen is None for n in g.neurons if n.id in new_outputs)
    carried = {n.id: n.frozen for n in module.neurons}
    for n in g.neurons:
        if n.id not in new_outputs:
            old = n.id if n.id < m else next(o for o in carried if _moved(o, module, m, k) == n.id)
            assert n.frozen == expected(carried[old])
    assert [s.frozen for s in g.synapses] == [expected(s.frozen) for s in module.synapses]
    assert len(g.synapses) == len(module.synapses)


def _moved(old: int, module: Genome, m: int, k: int) -> int:
    """Where the docstring's renumbering sends a module neuron id."""
    if old < module.inputs + module.outputs:
        return old + (m - module.inputs)
    return old + (m + k) - (module.inputs + module.outputs)


def test_restricted_module_survives_variation() -> None:
    """A restricted module stays whole over 200 mutations (frozen "all") while the network
    around it grows new synapses, some of them into module neurons."""
    g = expand_module(MODULE, 3, 2, "restricted")
    frozen = {(s.source, s.target, s.weight) for s in g.synapses}
    module_neurons = {(n.id, n.bias) for n in g.neurons if n.frozen}
    assert module_neurons == {(3, 0.1), (5, -0.2), (7, 0.0)}
    rng = np.random.default_rng(4)
    params = VariationParams(delete_neuron=0.3, delete_synapse=0.3, bias_change=0.5)
    into_module = False
    for _ in range(200):
        g, _ = mutate(g, params, rng)
        assert frozen <= {(s.source, s.target, s.weight) for s in g.synapses}
        assert module_neurons <= {(n.id, n.bias) for n in g.neurons}
        into_module |= any(s.target in (5, 7) and not s.frozen for s in g.synapses)
    assert into_module


@pytest.mark.parametrize("mode", ["restricted", "semi-restricted"])
def test_module_induced_subgraph_never_grows(mode: ModuleMode) -> None:
    """Paper 2.1: A's architecture stays fixed. Over 300 mutations with a high insertion rate,
    no synapse appears between two of A's neurons (its neurons and the input it uses: 0 → id 0,
    module ids 3, 5, 7 after growing to 3 inputs), not even a self-connection; synapses from
    outside A into A (from inputs 1 and 2, from new hidden neurons) and out of A do appear."""
    g = expand_module(MODULE, 3, 2, mode)
    members = {0, 3, 5, 7}
    inside = {(s.source, s.target) for s in g.synapses}
    assert inside == {(0, 5), (5, 7), (7, 3), (3, 3)}
    rng = np.random.default_rng(19)
    params = VariationParams(insert_synapse=0.3, insert_neuron=0.1, delete_synapse=0.2)
    into, out_of = False, False
    for _ in range(300):
        g, records = mutate(g, params, rng)
        pairs = {(s.source, s.target) for s in g.synapses}
        assert {(a, b) for a, b in pairs if a in members and b in members} == inside, records
        into |= any(a not in members and b in members for a, b in pairs)
        out_of |= any(a in members and b not in members for a, b in pairs)
    assert into and out_of


def test_too_large_a_module_names_both_numbers() -> None:
    """A module with more inputs or outputs than the task is an Ens3Error with both counts."""
    with pytest.raises(Ens3Error, match=r"2 inputs and 1 outputs.*1 inputs and 1 outputs"):
        expand_module(MODULE, 1, 1, "free")
    with pytest.raises(Ens3Error, match=r"2 inputs and 1 outputs.*8 inputs and 0 outputs"):
        expand_module(MODULE, 8, 0, "free")


def test_module_input_is_not_modified() -> None:
    """expand_module returns a new genome; the module is unchanged."""
    before = MODULE.model_dump()
    expand_module(MODULE, 5, 3, "restricted")
    assert MODULE.model_dump() == before


def test_initial_population_of_empty_networks() -> None:
    """Without a module: size empty networks (inputs and outputs only)."""
    pop = initial_population(30, 8, 2, None, "free")
    assert len(pop) == 30
    assert all(g == Genome.empty(8, 2) for g in pop)


def test_initial_population_of_module_copies_are_independent() -> None:
    """With a module: size equal copies of the expanded module that share no mutable state."""
    pop = initial_population(4, 16, 2, MODULE, "semi-restricted")
    assert all(g == expand_module(MODULE, 16, 2, "semi-restricted") for g in pop)
    pop[0].synapses[0].weight = 99.0
    assert pop[1].synapses[0].weight == 1.5


def test_initial_population_needs_one_individual() -> None:
    """A population of 0 is an Ens3Error naming the field."""
    with pytest.raises(Ens3Error, match="size"):
        initial_population(0, 8, 2, None, "free")
