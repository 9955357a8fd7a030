"""NEAT (neat-python; Stanley & Miikkulainen 2002) as a strategy, on ens3's networks.

neat-python breeds (speciation, crossover, structural and weight mutation, stagnation); ens3
evaluates. Each NEAT genome is expressed as an ``ens3.network/1`` genome — eq. (1) dynamics,
tanh units, every connection delayed one step, inputs as buffers — and scored by ens3's workers
on the same simulator, fitness and episodes as ENS³. neat-python's own activation functions and
network classes are not used, so its ``activation``/``aggregation``/``response`` genes are fixed
(``tanh``, ``sum``, 1.0) and only weights, biases and structure evolve.

Mapping: NEAT input key ``-i-1`` → ens3 input ``i``; output key ``j`` → ``inputs + j``; hidden
keys in ascending order → ``inputs + outputs + rank``; disabled connections are left out. A
generation's proposals are its NEAT genomes by key: elites (carried over unchanged by
neat-python) are kept proposals and keep their ens3 number; a child's parent is its first NEAT
parent, its record "neat crossover" or "neat mutation".

neat-python runs through its public API: ``neat.Population(config)`` makes the first
generation, and each later one is ``Population.run(fitness_function, 1)`` with a fitness
function that hands over the values ens3 was told (evaluate, reproduce, speciate: one NEAT
generation).

Determinism: neat-python draws from Python's global ``random`` module. Every call into it runs
inside :func:`_seeded` — the global state saved, seeded from the generation's ``breeding_rng``,
restored afterwards — so a generation is a function of (run seed, generation, told fitness)
and the rest of the process never sees the global state move. The configuration text is
:data:`CONFIG` (summarised in docs/campaigns.md, "Algorithms as strategies"), with the
``[neat]`` fields of the experiment.
"""

from __future__ import annotations

import contextlib
import os
import random
import tempfile
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import neat
import numpy as np

from ens3.common.experiment import Experiment
from ens3.common.live import LiveParams
from ens3.common.network import Genome
from ens3.coordinator.algorithms.neat_params import NeatParams
from ens3.coordinator.algorithms.strategy import Proposal, keep

CONFIG = """\
[NEAT]
fitness_criterion     = max
fitness_threshold     = 1e300
no_fitness_termination = True
pop_size              = {pop_size}
reset_on_extinction   = True

[DefaultGenome]
num_inputs            = {inputs}
num_outputs           = {outputs}
num_hidden            = 0
feed_forward          = False
initial_connection    = full_direct
activation_default    = tanh
activation_mutate_rate = 0.0
activation_options    = tanh
aggregation_default   = sum
aggregation_mutate_rate = 0.0
aggregation_options   = sum
bias_init_mean        = 0.0
bias_init_stdev       = 0.5
bias_init_type        = gaussian
bias_max_value        = {limit}
bias_min_value        = -{limit}
bias_mutate_power     = 0.5
bias_mutate_rate      = 0.5
bias_replace_rate     = 0.05
response_init_mean    = 1.0
response_init_stdev   = 0.0
response_init_type    = gaussian
response_max_value    = 1.0
response_min_value    = 1.0
response_mutate_power = 0.0
response_mutate_rate  = 0.0
response_replace_rate = 0.0
weight_init_mean      = 0.0
weight_init_stdev     = 1.0
weight_init_type      = gaussian
weight_max_value      = {limit}
weight_min_value      = -{limit}
weight_mutate_power   = 0.5
weight_mutate_rate    = 0.8
weight_replace_rate   = 0.1
enabled_default       = True
enabled_mutate_rate   = 0.01
enabled_rate_to_true_add = 0.0
enabled_rate_to_false_add = 0.0
compatibility_disjoint_coefficient = 1.0
compatibility_weight_coefficient   = 0.5
conn_add_prob         = {conn_add_prob}
conn_delete_prob      = 0.1
node_add_prob         = {node_add_prob}
node_delete_prob      = 0.05
single_structural_mutation = False
structural_mutation_surer = default

[DefaultSpeciesSet]
compatibility_threshold = {compatibility_threshold}

[DefaultStagnation]
species_fitness_func = max
max_stagnation       = 15
species_elitism      = 1

[DefaultReproduction]
elitism            = {elitism}
survival_threshold = 0.2
min_species_size   = 2
"""


def neat_config(exp: Experiment, inputs: int) -> Any:
    """neat-python's Config for this experiment (it reads only files: a temporary one)."""
    p = NeatParams.of(exp)
    text = CONFIG.format(pop_size=p.pop_size, inputs=inputs, outputs=exp.outputs,
                         limit=exp.variation.weight_limit, conn_add_prob=p.conn_add_prob,
                         node_add_prob=p.node_add_prob,
                         compatibility_threshold=p.compatibility_threshold, elitism=p.elitism)
    fd, path = tempfile.mkstemp(suffix=".ini", prefix="ens3-neat-")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        return neat.Config(neat.DefaultGenome, neat.DefaultReproduction, neat.DefaultSpeciesSet,
                           neat.DefaultStagnation, path)
    finally:
        os.unlink(path)


@contextlib.contextmanager
def _seeded(rng: np.random.Generator) -> Iterator[None]:
    """Run neat-python on a seeded global ``random``, and leave the global state as it was."""
    saved = random.getstate()
    random.seed(int(rng.integers(2**63)))
    try:
        yield
    finally:
        random.setstate(saved)


def to_genome(g: Any, inputs: int, outputs: int) -> Genome:
    """A NEAT genome as an ens3.network/1 genome (module docstring: the mapping)."""
    hidden = sorted(k for k in g.nodes if k >= outputs)
    ids = {k: inputs + outputs + r for r, k in enumerate(hidden)}
    ids.update({j: inputs + j for j in range(outputs)})
    ids.update({-i - 1: i for i in range(inputs)})
    neurons = [{"id": ids[k], "bias": float(g.nodes[k].bias)} for k in [*range(outputs), *hidden]]
    synapses = sorted(({"source": ids[a], "target": ids[b], "weight": float(c.weight)}
                       for (a, b), c in g.connections.items() if c.enabled),
                      key=lambda s: (s["target"], s["source"]))
    return Genome.model_validate({"inputs": inputs, "outputs": outputs, "neurons": neurons,
                                  "synapses": synapses})


@dataclass(frozen=True)
class NeatState:
    """neat-python's population (genomes, species, innovation numbers: mutable, consumed by
    the next call), the NEAT keys of the proposals asked last, in proposal order, and their
    fitness once told."""

    population: Any = None  # a neat.Population; None before the first ask
    config: Any = None
    keys: tuple[int, ...] = ()
    fitness: tuple[float, ...] | None = None


class NeatStrategy:
    name = "neat"
    replays = True

    def __init__(self, exp: Experiment):
        self.exp = exp

    def init(self, params: LiveParams) -> NeatState:
        return NeatState()  # the population is made in the first ask, from that generation's RNG

    def ask(self, state: NeatState, params: LiveParams,
            rng: np.random.Generator) -> tuple[list[Proposal], NeatState]:
        with _seeded(rng):
            if state.population is None:
                config = neat_config(self.exp, params.task.inputs)
                pop = neat.Population(config)
            else:
                config, pop = state.config, state.population
                pop.run(_told(dict(zip(state.keys, _fitness(state), strict=True))), 1)
        index = {key: i for i, key in enumerate(state.keys)}
        keys = tuple(sorted(pop.population))
        proposals = [self._proposal(pop, key, index, params.task.inputs) for key in keys]
        return proposals, NeatState(pop, config, keys)

    def _proposal(self, pop: Any, key: int, told: dict[int, int], inputs: int) -> Proposal:
        genome = to_genome(pop.population[key], inputs, self.exp.outputs)
        if key in told:  # carried over unchanged by neat-python: an elite
            return keep(genome, told[key], elite=True)
        parents = pop.reproduction.ancestors.get(key, ())
        if not parents:  # a first population, or a fresh one after complete extinction
            return Proposal(genome)
        return Proposal(genome, told[parents[0]], _records(parents))

    def tell(self, state: NeatState, fitnesses: Sequence[float]) -> NeatState:
        return NeatState(state.population, state.config, state.keys,
                         tuple(float(f) for f in fitnesses))

    def restore(self, params: LiveParams, population: Sequence[Genome]) -> NeatState:
        raise NotImplementedError("NEAT's state is replayed, not restored")


def _fitness(state: NeatState) -> tuple[float, ...]:
    if state.fitness is None:
        raise ValueError("NEAT: ask before the last generation was told")
    return state.fitness


def _told(fitness: dict[int, float]) -> Callable[[list[tuple[int, Any]], Any], None]:
    """neat-python's fitness function for ``Population.run``: the values ens3's workers
    scored, looked up by NEAT key (evaluation happened outside, before ``tell``)."""

    def evaluate(genomes: list[tuple[int, Any]], config: Any) -> None:
        for key, genome in genomes:
            genome.fitness = fitness[key]

    return evaluate


def _records(parents: tuple[int, ...]) -> tuple[str, ...]:
    if len(parents) == 2 and parents[0] != parents[1]:
        return ("neat crossover",)  # the second parent is another NEAT genome of the generation
    return ("neat mutation",)
