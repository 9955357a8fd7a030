"""The network genome (ens3.network/1) and eq. (1) of the paper."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ens3.common.errors import Ens3Error
from ens3.common.network import Genome, Network, load_genome, parse_genome, save_genome


def literal_step(genome: Genome, activity: dict[int, float], inputs: np.ndarray) -> dict[int, float]:
    """Eq. (1) written out neuron by neuron, as in the paper (plus the optional bias)."""
    new = {}
    for n in genome.neurons:
        a = n.bias
        for s in genome.synapses:
            if s.target != n.id:
                continue
            if s.source < genome.inputs:
                a += s.weight * inputs[s.source]
            else:
                a += s.weight * math.tanh(activity[s.source])
        new[n.id] = a
    return new


@st.composite
def genomes(draw: st.DrawFn) -> Genome:
    m = draw(st.integers(1, 6))
    k = draw(st.integers(1, 3))
    h = draw(st.integers(0, 4))
    ids = list(range(m, m + k + h))
    weight = st.floats(-3, 3, allow_nan=False)
    neurons = [{"id": i, "bias": draw(weight)} for i in ids]
    pairs = [(s, t) for s in range(m + k + h) for t in ids]
    chosen = draw(st.lists(st.sampled_from(pairs), unique=True, max_size=30))
    synapses = [{"source": s, "target": t, "weight": draw(weight)} for s, t in chosen]
    return Genome.model_validate(
        {"inputs": m, "outputs": k, "neurons": neurons, "synapses": synapses}
    )


@settings(max_examples=150, deadline=None)
@given(genomes(), st.integers(0, 2**32 - 1))
def test_step_matches_literal_equation(genome: Genome, seed: int) -> None:
    """Network.step equals a literal per-neuron loop of eq. (1) over 20 steps, and returns tanh of outputs."""
    rng = np.random.default_rng(seed)
    net = Network(genome)
    activity = {n.id: 0.0 for n in genome.neurons}
    for _ in range(20):
        x = rng.uniform(-1, 1, genome.inputs)
        out = net.step(x)
        activity = literal_step(genome, activity, x)
        want = [math.tanh(activity[i]) for i in genome.output_ids]
        np.testing.assert_allclose(out, want, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(
        [net.activities()[i] for i in activity], list(activity.values()), atol=1e-12
    )


def test_self_loop_above_one_is_hysteresis() -> None:
    """An output with self-weight w^s > 1 keeps its state after the input is gone (the paper's hysteresis element)."""
    g = parse_genome({"inputs": 1, "outputs": 1, "neurons": [{"id": 1}],
                      "synapses": [{"source": 0, "target": 1, "weight": 2.0},
                                   {"source": 1, "target": 1, "weight": 1.5}]})
    net = Network(g)
    for _ in range(5):
        net.step(np.array([1.0]))
    high = [net.step(np.array([0.0]))[0] for _ in range(20)][-1]
    net.reset()
    for _ in range(5):
        net.step(np.array([-1.0]))
    low = [net.step(np.array([0.0]))[0] for _ in range(20)][-1]
    assert high > 0.5 and low < -0.5


def test_reset_restores_initial_state() -> None:
    """reset() zeroes all activities, so an episode replays identically."""
    g = parse_genome({"inputs": 2, "outputs": 1, "neurons": [{"id": 2}],
                      "synapses": [{"source": 0, "target": 2, "weight": 0.7},
                                   {"source": 2, "target": 2, "weight": 0.9}]})
    net = Network(g)
    xs = [np.array([1.0, 0.0]), np.array([0.3, -1.0])]
    first = [net.step(x).copy() for x in xs]
    net.reset()
    assert all(np.array_equal(a, net.step(x)) for a, x in zip(first, xs, strict=True))


BASE = {"format": "ens3.network/1", "inputs": 8, "outputs": 2,
        "neurons": [{"id": 8, "bias": 0.0}, {"id": 9, "bias": 0.0}],
        "synapses": [{"source": 0, "target": 8, "weight": -1.2},
                     {"source": 9, "target": 9, "weight": 1.09}]}


@pytest.mark.parametrize(
    ("patch", "message"),
    [
        ({"synapses": [{"source": 9, "target": 3, "weight": 1.0}]}, "synapse 9->3: targets input 3"),
        ({"synapses": [{"source": 12, "target": 8, "weight": 1.0}]}, "unknown source neuron 12"),
        ({"synapses": [{"source": 0, "target": 12, "weight": 1.0}]}, "unknown target neuron 12"),
        ({"neurons": [{"id": 8}, {"id": 9}, {"id": 9}]}, "neuron 9: duplicate id"),
        ({"neurons": [{"id": 8}]}, "output neuron 9 is not listed"),
        ({"neurons": [{"id": 3}, {"id": 8}, {"id": 9}]}, "neuron 3: ids 0..7 are inputs"),
        ({"synapses": [{"source": 0, "target": 8, "weight": 1.0}] * 2}, "duplicate synapse"),
        ({"synapses": [{"source": 0, "target": 8, "weight": float("inf")}]}, "not a finite"),
        ({"neurons": [{"id": 8, "bias": float("nan")}, {"id": 9}]}, "bias is not a finite"),
        ({"format": "ens3.network/2"}, "format"),
        ({"extra": 1}, "extra"),
    ],
)
def test_invalid_genomes_name_the_item(patch: dict, message: str) -> None:
    """Each invalid document is rejected with an error naming the offending item."""
    with pytest.raises(Ens3Error, match=message.replace(".", r"\.").replace("(", r"\(")):
        parse_genome({**BASE, **patch})


def test_file_round_trip(tmp_path) -> None:
    """save then load gives the same genome, and to_dict is the file content."""
    g = parse_genome(BASE)
    p = tmp_path / "net.json"
    save_genome(g, p)
    assert load_genome(p) == g
    assert Network.load(p).to_dict() == json.loads(p.read_text())


def test_bad_files_are_clear_errors(tmp_path) -> None:
    """A missing file, bad JSON, or NaN literal each give one line naming the file."""
    with pytest.raises(Ens3Error, match="cannot read"):
        load_genome(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(Ens3Error, match=r"bad\.json: not valid JSON"):
        load_genome(bad)
    nan = tmp_path / "nan.json"
    nan.write_text(json.dumps(BASE).replace("-1.2", "NaN"))
    with pytest.raises(Ens3Error, match=r"NaN is not a finite number"):
        load_genome(nan)


def test_empty_genome_is_the_papers_start() -> None:
    """Genome.empty has inputs and outputs only: no hidden neuron, no synapse, zero output."""
    g = Genome.empty(8, 2)
    assert g.hidden_ids == [] and g.synapses == [] and g.output_ids == [8, 9]
    assert np.array_equal(Network(g).step(np.ones(8)), np.zeros(2))
