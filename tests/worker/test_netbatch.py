"""Eq. (1) for a lockstep batch (ens3/worker/netbatch.py) against the literal equation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ens3.common.network import Genome, Network
from ens3.worker.netbatch import NetworkBatch
from tests.common.test_network import literal_step

INPUTS = 4


@st.composite
def genomes(draw: st.DrawFn) -> Genome:
    k = draw(st.integers(2, 3))
    h = draw(st.integers(0, 4))
    ids = list(range(INPUTS, INPUTS + k + h))
    weight = st.floats(-3, 3, allow_nan=False)
    pairs = [(s, t) for s in range(INPUTS + k + h) for t in ids]
    chosen = draw(st.lists(st.sampled_from(pairs), unique=True, max_size=30))
    return Genome.model_validate({
        "inputs": INPUTS, "outputs": k,
        "neurons": [{"id": i, "bias": draw(weight)} for i in ids],
        "synapses": [{"source": s, "target": t, "weight": draw(weight)} for s, t in chosen]})


@settings(max_examples=60, deadline=None)
@given(st.lists(genomes(), min_size=1, max_size=5), st.integers(0, 2**32 - 1))
def test_batch_step_is_eq1_for_each_network_whatever_the_batch(batch: list[Genome],
                                                                seed: int) -> None:
    """Over 15 steps, each network of a batch of different sizes gives the literal eq. (1)
    (outputs 0 and 1 to 1e-12) and exactly what it gives in a batch of its own."""
    rng = np.random.default_rng(seed)
    together = NetworkBatch([Network(g) for g in batch])
    alone = [NetworkBatch([Network(g)]) for g in batch]
    literal = [{n.id: 0.0 for n in g.neurons} for g in batch]
    for _ in range(15):
        x = rng.uniform(-1, 1, (len(batch), INPUTS))
        out = together.step(x)
        for i, g in enumerate(batch):
            mine = alone[i].step(x[i : i + 1])
            assert np.array_equal(out[i], mine[0])
            literal[i] = literal_step(g, literal[i], x[i])
            want = [math.tanh(literal[i][j]) for j in g.output_ids[:2]]
            np.testing.assert_allclose(out[i], want, rtol=1e-12, atol=1e-12)


def test_dropping_rows_keeps_the_others_state() -> None:
    """``keep`` removes finished networks; the kept ones go on from their own activities."""
    g = Genome.model_validate({"inputs": INPUTS, "outputs": 2, "neurons": [
        {"id": 4}, {"id": 5}], "synapses": [{"source": 4, "target": 4, "weight": 1.1},
                                            {"source": 0, "target": 4, "weight": 0.5},
                                            {"source": 4, "target": 5, "weight": -1.0}]})
    two, one = NetworkBatch([Network(g), Network(g)]), NetworkBatch([Network(g)])
    x = np.full((2, INPUTS), 0.3)
    two.step(x)
    one.step(x[:1])
    two.keep(np.array([1]))
    assert np.array_equal(two.step(x[:1]), one.step(x[:1]))


def test_a_network_with_one_output_is_refused() -> None:
    """The batch drives two wheels from outputs 0 and 1: one output is an error, not garbage."""
    g = Genome.model_validate({"inputs": INPUTS, "outputs": 1, "neurons": [{"id": 4}]})
    with pytest.raises(ValueError, match="two outputs"):
        NetworkBatch([Network(g)])
