"""NEAT (neat-python; Stanley & Miikkulainen 2002) as a strategy, on ens3's networks.

neat-python breeds (speciation, crossover, structural and weight mutation, stagnation); ens3
evaluates. Each NEAT genome is expressed as an ``ens3.network/1`` genome — eq. (1) dynamics,
tanh units, every connection delayed one step, inputs as buffers — and scored by ens3's workers
on the same simulator, fitness and episodes as ENS³. neat-python's own activation functions and
network classes are not used, so its ``activation``/``aggregation``/``response`` genes are fixed
(``tanh``, ``sum``, 1.0) and only weights, biases and structure evolve.

Mapping: NEAT input key ``-i-1`` → ens3 input ``i``; output key ``j`` → ``inputs + j``; hidden
keys in ascending order → ``inputs + outputs + rank``; disabled connections are left out. The
ens3 individual number is the NEAT genome key, so elites (carried over unchanged by
neat-python) keep their number, and a child's ``parent_number`` is its first NEAT parent.

Determinism: neat-python draws from Python's global ``random`` module. Every call into it runs
inside :func:`_seeded` — the global state saved, seeded from the generation's ``breeding_rng``,
restored afterwards — so a generation is a function of (run seed, generation, told fitness)
and the rest of the process never sees the global state move. The configuration text is
:data:`CONFIG` (printed in docs/peers.md), with the ``[neat]`` fields of the experiment.
"""

from __future__ import annotations

import contextlib
import os
import random
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import neat
import numpy as np

from ens3.common.experiment import Experiment
from ens3.common.network import Genome
from ens3.coordinator.algorithms.strategy import Batch, new_individual
from ens3.coordinator.store.records import MemberInfo, NewIndividual, NewMember

if TYPE_CHECKING:
    from ens3.common.live import LiveParams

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
    p = exp.neat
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


@dataclass
class NeatState:
    """neat-python's population object (genomes, species, innovation numbers), mutable."""

    population: Any
    config: Any
    told: set[int] = field(default_factory=set)  # keys already scored: kept ones are no news


class NeatStrategy:
    name = "neat"
    replays = True

    def __init__(self, exp: Experiment):
        self.exp = exp

    def init(self, params: LiveParams) -> NeatState | None:
        return None  # the population is made in ask(0), from that generation's RNG

    def ask(
        self, state: NeatState | None, generation: int, params: LiveParams,
        rng: np.random.Generator, next_number: int,
    ) -> tuple[Batch, NeatState]:
        inputs = params.task.inputs
        with _seeded(rng):
            if state is None:
                config = neat_config(self.exp, inputs)
                state = NeatState(neat.Population(config), config)
            else:
                _reproduce(state, generation)
        pop = state.population
        ancestors = pop.reproduction.ancestors
        individuals: list[NewIndividual] = []
        roster: list[NewMember] = []
        for key in sorted(pop.population):
            if key in state.told:
                roster.append(NewMember(key, "elite"))
                continue
            parents = ancestors.get(key, ())
            genome = to_genome(pop.population[key], inputs, self.exp.outputs)
            individuals.append(new_individual(key, genome, parents[0] if parents else None,
                                              generation, _records(parents)))
            roster.append(NewMember(key, "child" if parents else "initial"))
        return Batch(individuals, roster), state

    def tell(
        self, state: NeatState, generation: int, members: Sequence[MemberInfo],
        fitness: dict[int, float],
    ) -> NeatState:
        pop = state.population
        for key, g in pop.population.items():
            g.fitness = fitness[key]
        state.told = set(pop.population)
        return state


def _reproduce(state: NeatState, generation: int) -> None:
    """neat-python's Population.run body after the evaluation, for one generation."""
    pop, config = state.population, state.config
    pop.population = pop.reproduction.reproduce(config, pop.species, config.pop_size,
                                                generation - 1)
    if not pop.species.species:  # complete extinction: neat-python starts afresh
        pop.population = pop.reproduction.create_new(config.genome_type, config.genome_config,
                                                     config.pop_size)
    pop.species.speciate(config, pop.population, generation)
    pop.generation = generation


def _records(parents: tuple[int, ...]) -> list[str]:
    if not parents:
        return []
    if len(parents) == 2 and parents[0] != parents[1]:
        return [f"neat crossover {parents[0]}x{parents[1]}"]
    return [f"neat mutation of {parents[0]}"]
