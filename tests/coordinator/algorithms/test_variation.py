"""V = V_s · V_p (ens3/coordinator/algorithms/variation.py): the rules of the paper's variation operator."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ens3.common.network import Genome
from ens3.common.params import VariationParams
from ens3.coordinator.algorithms.variation import MutationRecord, mutate, parse_record

FROZEN = st.sampled_from([None, None, "structure", "all", "sealed"])


@st.composite
def genomes(draw: st.DrawFn) -> Genome:
    """Random valid genomes with gaps in the hidden ids and random frozen marks."""
    m, k = draw(st.integers(1, 5)), draw(st.integers(1, 3))
    hidden = sorted(draw(st.sets(st.integers(m + k, m + k + 12), max_size=6)))
    non_input = list(range(m, m + k)) + hidden
    pairs = [(s, t) for s in list(range(m)) + non_input for t in non_input]
    chosen = draw(st.sets(st.sampled_from(pairs), max_size=25))
    neurons = [{"id": i, "bias": draw(st.floats(-2, 2)), "frozen": draw(FROZEN)} for i in non_input]
    synapses = [
        {"source": s, "target": t, "weight": draw(st.floats(-3, 3)), "frozen": draw(FROZEN)}
        for s, t in sorted(chosen)
    ]
    return Genome.model_validate(
        {"inputs": m, "outputs": k, "neurons": neurons, "synapses": synapses}
    )


PROB = st.floats(0, 1)
params_st = st.builds(
    VariationParams,
    insert_neuron=PROB,
    delete_neuron=PROB,
    insert_synapse=st.floats(0, 0.5),
    delete_synapse=PROB,
    weight_change=PROB,
    bias_change=PROB,
    max_hidden=st.integers(0, 8),
    max_synapses=st.integers(0, 40),
    weight_limit=st.floats(0.5, 5),
)
seeds = st.integers(0, 2**32 - 1)
FAST = settings(max_examples=60, deadline=None)


def dump(g: Genome) -> dict[str, Any]:
    return g.model_dump()


@FAST
@given(genomes(), params_st, seeds)
def test_offspring_validates_and_never_targets_an_input(
    g: Genome, p: VariationParams, seed: int
) -> None:
    """The offspring is a valid genome (unique ids, known ends) and no synapse targets an input."""
    child, _ = mutate(g, p, np.random.default_rng(seed))
    Genome.model_validate(dump(child))
    assert all(s.target >= child.inputs for s in child.synapses)
    assert (child.inputs, child.outputs) == (g.inputs, g.outputs)
    assert child.output_ids == [n.id for n in child.neurons[: child.outputs]]


@FAST
@given(genomes(), params_st, seeds)
def test_input_genome_is_not_modified(g: Genome, p: VariationParams, seed: int) -> None:
    """mutate works on a copy: the parent is identical before and after."""
    before = dump(g)
    mutate(g, p, np.random.default_rng(seed))
    assert dump(g) == before


@FAST
@given(genomes(), params_st, seeds)
def test_same_seed_same_offspring(g: Genome, p: VariationParams, seed: int) -> None:
    """The same rng state gives exactly the same offspring and records."""
    a = mutate(g, p, np.random.default_rng(seed))
    b = mutate(g, p, np.random.default_rng(seed))
    assert dump(a[0]) == dump(b[0])
    assert a[1] == b[1]


@FAST
@given(genomes(), params_st, seeds)
def test_caps_respected(g: Genome, p: VariationParams, seed: int) -> None:
    """No insertion beyond max_hidden / max_synapses (a genome above a cap is not shrunk to it)."""
    child, _ = mutate(g, p, np.random.default_rng(seed))
    assert len(child.hidden_ids) <= max(p.max_hidden, len(g.hidden_ids))
    assert len(child.synapses) <= max(p.max_synapses, len(g.synapses))
    grown = {(s.source, s.target) for s in child.synapses} - {
        (s.source, s.target) for s in g.synapses
    }
    assert not grown or len(child.synapses) <= p.max_synapses


@FAST
@given(genomes(), params_st, seeds)
def test_new_neurons_are_fresh_and_connected(g: Genome, p: VariationParams, seed: int) -> None:
    """A new hidden neuron has an id above every parent id, one synapse in and one out."""
    child, _ = mutate(g, p, np.random.default_rng(seed))
    old = {n.id for n in g.neurons}
    top = max(old | {g.inputs - 1})
    for h in set(child.hidden_ids) - old:
        assert h > top
        assert any(s.target == h and s.source != h for s in child.synapses)
        assert any(s.source == h and s.target != h for s in child.synapses)


@settings(max_examples=25, deadline=None)
@given(genomes(), params_st, seeds)
def test_frozen_parts_never_change(g: Genome, p: VariationParams, seed: int) -> None:
    """Over 40 mutations: frozen items are never deleted; "all" and "sealed" items keep weight
    and bias; a sealed neuron is fed by the synapses it had and no other."""
    rng = np.random.default_rng(seed)
    child = g
    for _ in range(40):
        child, _ = mutate(child, p, rng)
    neurons = {n.id: n for n in child.neurons}
    synapses = {(s.source, s.target): s for s in child.synapses}
    for n in g.neurons:
        if n.frozen:
            assert neurons[n.id].frozen == n.frozen
        if n.frozen in ("all", "sealed"):
            assert neurons[n.id].bias == n.bias
        if n.frozen == "sealed":
            fed = {s.source for s in child.synapses if s.target == n.id}
            assert fed <= {s.source for s in g.synapses if s.target == n.id}
    for s in g.synapses:
        if s.frozen:
            assert synapses[(s.source, s.target)].frozen == s.frozen
        if s.frozen in ("all", "sealed"):
            assert synapses[(s.source, s.target)].weight == s.weight


@FAST
@given(genomes(), params_st, seeds)
def test_records_describe_the_change(g: Genome, p: VariationParams, seed: int) -> None:
    """Every record parses, and +/- records are exactly the set difference parent -> child."""
    child, records = mutate(g, p, np.random.default_rng(seed))
    parsed = [parse_record(r) for r in records]
    ns = {(r.kind, r.source) for r in parsed if r.kind.endswith("neuron")}
    ss = {(r.kind, r.source, r.target) for r in parsed if r.kind.endswith("synapse")}
    old_n, new_n = set(g.hidden_ids), set(child.hidden_ids)
    old_s = {(s.source, s.target) for s in g.synapses}
    new_s = {(s.source, s.target) for s in child.synapses}
    assert ns == {("+neuron", i) for i in new_n - old_n} | {("-neuron", i) for i in old_n - new_n}
    assert ss == {("+synapse", *e) for e in new_s - old_s} | {
        ("-synapse", *e) for e in old_s - new_s
    }
    biased = {r.source: r.value or 0.0 for r in parsed if r.kind == "b"}
    old_b = {n.id: n.bias for n in g.neurons}
    for n in child.neurons:
        change = n.bias - old_b.get(n.id, 0.0)
        assert change == 0.0 if n.id not in biased else abs(change - biased[n.id]) <= 0.005 + 1e-9
    moved = {(r.source, r.target) for r in parsed if r.kind == "w"}
    weights = {(s.source, s.target): s.weight for s in g.synapses}
    for s in child.synapses:
        kept = (s.source, s.target) in weights and (s.source, s.target) not in moved
        assert not kept or s.weight == weights[(s.source, s.target)]


@FAST
@given(genomes(), params_st, seeds)
def test_new_and_perturbed_weights_are_clipped(g: Genome, p: VariationParams, seed: int) -> None:
    """Every weight that V inserts or changes satisfies |w| ≤ weight_limit."""
    child, _ = mutate(g, p, np.random.default_rng(seed))
    before = {(s.source, s.target): s.weight for s in g.synapses}
    for s in child.synapses:
        if before.get((s.source, s.target)) != s.weight:
            assert abs(s.weight) <= p.weight_limit


def test_zero_probabilities_change_nothing() -> None:
    """With every probability 0 the offspring equals the parent and no record is written."""
    g = Genome.model_validate(
        {
            "inputs": 2,
            "outputs": 1,
            "neurons": [{"id": 2, "bias": 0.5}, {"id": 5}],
            "synapses": [
                {"source": 0, "target": 5, "weight": 1.0},
                {"source": 5, "target": 2, "weight": -2.0},
            ],
        }
    )
    p = VariationParams(
        insert_neuron=0, delete_neuron=0, insert_synapse=0, delete_synapse=0, weight_change=0
    )
    child, records = mutate(g, p, np.random.default_rng(0))
    assert dump(child) == dump(g)
    assert records == []


def test_certain_deletion_spares_frozen_and_pinned_items() -> None:
    """delete_* = 1 removes every unfrozen hidden neuron and synapse, but never a frozen one,
    nor a hidden neuron that carries a frozen synapse; a deleted neuron's synapses are recorded."""
    g = Genome.model_validate(
        {
            "inputs": 1,
            "outputs": 1,
            "neurons": [{"id": 1}, {"id": 2}, {"id": 3, "frozen": "structure"}, {"id": 4}],
            "synapses": [
                {"source": 0, "target": 2, "weight": 1.0},
                {"source": 3, "target": 1, "weight": 1.0},
                {"source": 4, "target": 1, "weight": 1.0, "frozen": "all"},
            ],
        }
    )
    p = VariationParams(delete_neuron=1, delete_synapse=1, insert_neuron=0, insert_synapse=0)
    child, records = mutate(g, p, np.random.default_rng(3))
    assert child.hidden_ids == [3, 4]
    assert [(s.source, s.target) for s in child.synapses] == [(4, 1)]
    assert records[:2] == ["-synapse 0->2", "-neuron 2"]
    assert "-synapse 3->1" in records


def test_neuron_insertion_feeds_the_chosen_neuron() -> None:
    """insert_neuron = 1 on an empty network: each output gets a new hidden neuron feeding it,
    ids max+1, max+2, ..., each with a synapse from an input or existing neuron."""
    p = VariationParams(insert_neuron=1, insert_synapse=0, weight_change=0, bias_change=0)
    child, records = mutate(Genome.empty(3, 2), p, np.random.default_rng(7))
    assert child.hidden_ids == [5, 6]
    assert {(s.source, s.target) for s in child.synapses} >= {(5, 3), (6, 4)}
    assert all(s.source in range(5) for s in child.synapses if s.target in (5, 6))
    assert [parse_record(r).kind for r in records] == ["+neuron", "+synapse", "+synapse"] * 2


def test_nothing_new_feeds_a_sealed_neuron() -> None:
    """With every insertion certain, an unsealed neuron gains synapses and a feeding neuron, a
    sealed one (an oscillator's) neither, though its output may feed new synapses."""
    g = Genome.model_validate(
        {
            "inputs": 2,
            "outputs": 1,
            "neurons": [{"id": 2}, {"id": 3, "frozen": "sealed"}, {"id": 4, "frozen": "all"}],
            "synapses": [{"source": 3, "target": 3, "weight": 1.05, "frozen": "all"}],
        }
    )
    p = VariationParams(insert_neuron=1, insert_synapse=1, weight_change=1, bias_change=1,
                        max_synapses=40)
    child, _ = mutate(g, p, np.random.default_rng(5))
    fed = {t: {s.source for s in child.synapses if s.target == t} for t in (2, 3, 4)}
    assert fed[3] == {3} and len(fed[2]) > 1 and len(fed[4]) > 1
    assert any(s.source == 3 and s.target != 3 for s in child.synapses)
    assert {n.id: n.bias for n in child.neurons}[3] == 0.0


def test_full_insertion_stops_at_the_synapse_cap() -> None:
    """insert_synapse = 1 fills the network up to max_synapses and no further."""
    p = VariationParams(insert_synapse=1, insert_neuron=0, max_synapses=7)
    child, _ = mutate(Genome.empty(4, 2), p, np.random.default_rng(1))
    assert len(child.synapses) == 7
    p = VariationParams(insert_synapse=1, insert_neuron=0)
    child, _ = mutate(Genome.empty(4, 2), p, np.random.default_rng(1))
    assert len(child.synapses) == 6 * 2  # every source (4 inputs, 2 outputs) to every output


@pytest.mark.parametrize(
    ("text", "parsed"),
    [
        ("+neuron 12", MutationRecord("+neuron", 12, None, None)),
        ("-neuron 11", MutationRecord("-neuron", 11, None, None)),
        ("+synapse 3->9 w=0.42", MutationRecord("+synapse", 3, 9, 0.42)),
        ("+synapse 3->9 w=-0.42", MutationRecord("+synapse", 3, 9, -0.42)),
        ("-synapse 8->8", MutationRecord("-synapse", 8, 8, None)),
        ("w 3->9 +0.12", MutationRecord("w", 3, 9, 0.12)),
        ("b 12 -0.30", MutationRecord("b", 12, None, -0.3)),
    ],
)
def test_parse_record_reads_the_grammar(text: str, parsed: MutationRecord) -> None:
    """Each documented record form parses to its kind, ids and value."""
    assert parse_record(text) == parsed


@pytest.mark.parametrize(
    "text", ["", "+neuron", "+neuron 3->4", "w 3->9 0.12", "b 12", "-synapse 3->9 w=0.1", "x 1"]
)
def test_parse_record_rejects_malformed(text: str) -> None:
    """Anything outside the grammar is a ValueError (unsigned deltas, missing parts)."""
    with pytest.raises(ValueError, match="not a mutation record"):
        parse_record(text)


def test_default_variation_perturbs_biases() -> None:
    """Paper §2: V_p perturbs "weight and bias terms". With the default parameters, 50
    mutations of a network with two outputs move some bias, each move recorded as "b ID ±x"
    and within the default bias_step (±0.5, docs/experiment.md)."""
    p = VariationParams()
    assert p.bias_change > 0 and p.bias_step == (-0.5, 0.5)
    g, rng, moves = Genome.empty(3, 2), np.random.default_rng(5), []
    for _ in range(50):
        g, records = mutate(g, p, rng)
        moves += [parse_record(r) for r in records if r.startswith("b ")]
    assert moves and all(abs(m.value or 0) <= 0.5 for m in moves)
    assert any(n.bias != 0.0 for n in g.neurons)
