"""``ens3.evaluate_many``: a population evaluated in one lockstep batch.

Rules checked: for 32 different networks (different weights, biases, a hidden neuron in some)
each result equals ``ens3.evaluate`` of that network alone, bit for bit — seeds, fitness,
steps, bumps, starts, costs; the task is inferred as ``evaluate`` infers it; networks that
do not fit one task, or an empty population, are one-line errors.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import ens3

ROOT = Path(__file__).resolve().parents[1]


def population(base: ens3.Genome, n: int, seed: int) -> list[ens3.Genome]:
    """n variants of ``base``: every weight and bias jittered, every third with a hidden
    neuron wired in (so the batch mixes network sizes)."""
    rng = np.random.default_rng(seed)
    doc = base.model_dump()
    out = []
    for i in range(n):
        d = {**doc, "neurons": [{**x, "bias": x["bias"] + rng.normal(0, 0.5)}
                                for x in doc["neurons"]],
             "synapses": [{**x, "weight": x["weight"] + rng.normal(0, 0.5)}
                          for x in doc["synapses"]]}
        if i % 3 == 0:
            h = max(x["id"] for x in d["neurons"]) + 1
            d["neurons"] = [*d["neurons"], {"id": h, "bias": 0.1}]
            d["synapses"] = [*d["synapses"], {"source": 0, "target": h, "weight": 1.0},
                             {"source": h, "target": base.inputs, "weight": -0.7}]
        out.append(ens3.Genome.model_validate(d))
    return out


def test_evaluate_many_is_evaluate_for_each_network() -> None:
    """32 different networks, 2 episodes each: every Evaluation equals evaluate's."""
    nets = population(ens3.load_network(ROOT / "experiments" / "braitenberg.json"), 32, 0)
    many = ens3.evaluate_many(nets, "challenging", episodes=2, seed=5, steps=150)
    assert len({m.episodes[0].fitness for m in many}) > 16  # they do differ
    assert any(e.bumped for m in many for e in m.episodes)
    for net, got in zip(nets, many, strict=True):
        want = ens3.evaluate(net, "challenging", episodes=2, seed=5, steps=150)
        assert got.seeds == want.seeds and got.task == want.task
        assert got.episodes == want.episodes  # fitness, steps, bump, start: exact
        assert got.fitness == want.fitness and got.network == net


def test_phototaxis_population_with_an_inferred_task() -> None:
    """16-input networks get the phototaxis task, as evaluate gives them."""
    champion = ens3.load_network(ROOT / "experiments" / "phototaxis_champion.json")
    nets = population(champion, 4, 1)
    many = ens3.evaluate_many(nets, "light_obstacles", episodes=2, seed=0, steps=120)
    for net, got in zip(nets, many, strict=True):
        want = ens3.evaluate(net, "light_obstacles", episodes=2, seed=0, steps=120)
        assert got.task.kind == "phototaxis" and got.episodes == want.episodes


def test_bad_populations_are_one_line_errors() -> None:
    """Mixed input counts, nothing to evaluate, or a bad episode count: clear errors."""
    avoid = ens3.load_network(ROOT / "experiments" / "braitenberg.json")
    seek = ens3.load_network(ROOT / "experiments" / "phototaxis_champion.json")
    with pytest.raises(ens3.Ens3Error, match=r"networks\[1\]: 16 inputs"):
        ens3.evaluate_many([avoid, seek], "light_open")
    with pytest.raises(ens3.Ens3Error, match="networks: expected"):
        ens3.evaluate_many([], "simple")
    with pytest.raises(ens3.Ens3Error, match="episodes"):
        ens3.evaluate_many([avoid], "simple", episodes=0)
