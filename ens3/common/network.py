"""The network genome (file format ``ens3.network/1``) and its dynamics, eq. (1) of the paper.

Pasemann et al., "Robot control and the evolution of modular neurodynamics", eq. (1):

    a_i(t+1) = sum_j w_ij * tanh(a_j(t)) + sum_k w'_ik * I_k(t) + theta_i
    out_i(t) = tanh(a_i(t))            (output neurons)

Neuron ids: inputs ``0..m-1`` are linear buffers, outputs ``m..m+k-1``, hidden after.
No synapse may target an input; self-connections and any recurrence are allowed.
The genome is compiled once to dense matrices so one step is two small mat-vecs.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from ens3.common import limits as L
from ens3.common.errors import Ens3Error, read_text, validated

FORMAT: Literal["ens3.network/1"] = "ens3.network/1"
# Module marks (ens3/coordinator/algorithms/variation.py): "structure" never deleted, "all" also
# never varied, "sealed" also never fed by a new synapse (a hand-built generator whose dynamics
# nothing evolved may override).
Frozen = Literal["structure", "all", "sealed"]


class Neuron(BaseModel):
    """A non-input neuron: an output or a hidden unit."""

    model_config = ConfigDict(extra="forbid")
    id: int = Field(ge=0)
    bias: float = 0.0
    frozen: Frozen | None = None


class Synapse(BaseModel):
    """A weighted connection ``source -> target``."""

    model_config = ConfigDict(extra="forbid")
    source: int = Field(ge=0)
    target: int = Field(ge=0)
    weight: float
    frozen: Frozen | None = None


class Genome(BaseModel):
    """A network as stored and sent: the ``ens3.network/1`` document."""

    model_config = ConfigDict(extra="forbid")
    format: Literal["ens3.network/1"] = FORMAT
    inputs: int = Field(ge=1, le=L.MAX_INPUTS)
    outputs: int = Field(ge=1, le=L.MAX_OUTPUTS)
    neurons: list[Neuron]
    synapses: list[Synapse] = []

    @model_validator(mode="before")
    @classmethod
    def _size(cls, data: Any) -> Any:
        """Count before parsing: 1.5 M neurons must fail at once, not allocate terabytes."""
        if isinstance(data, dict):
            problem = (L.count_over(data.get("neurons"), L.MAX_NEURONS, "neurons")
                       or L.count_over(data.get("synapses"), L.MAX_SYNAPSES, "synapses"))
            if problem:
                raise ValueError(problem)
        return data

    @model_validator(mode="after")
    def _check(self) -> Genome:
        _check_genome(self)
        return self

    @property
    def output_ids(self) -> list[int]:
        return list(range(self.inputs, self.inputs + self.outputs))

    @property
    def hidden_ids(self) -> list[int]:
        return [n.id for n in self.neurons if n.id >= self.inputs + self.outputs]

    @classmethod
    def empty(cls, inputs: int, outputs: int) -> Genome:
        """The paper's starting point: inputs and outputs only, no hidden neuron, no synapse."""
        ids = range(inputs, inputs + outputs)
        return cls(inputs=inputs, outputs=outputs, neurons=[Neuron(id=i) for i in ids])


def _check_genome(g: Genome) -> None:
    """Reject what eq. (1) cannot mean: bad ids, synapses into inputs, duplicates, non-finite."""
    seen: set[int] = set()
    for n in g.neurons:
        if n.id < g.inputs:
            raise ValueError(f"neuron {n.id}: ids 0..{g.inputs - 1} are inputs, not neurons")
        if n.id in seen:
            raise ValueError(f"neuron {n.id}: duplicate id")
        if not math.isfinite(n.bias):
            raise ValueError(f"neuron {n.id}: bias is not a finite number")
        seen.add(n.id)
    missing = [i for i in g.output_ids if i not in seen]
    if missing:
        raise ValueError(f"output neuron {missing[0]} is not listed in neurons")
    pairs: set[tuple[int, int]] = set()
    for s in g.synapses:
        name = f"synapse {s.source}->{s.target}"
        if s.target < g.inputs:
            raise ValueError(f"{name}: targets input {s.target}; inputs are buffers")
        if s.target not in seen:
            raise ValueError(f"{name}: unknown target neuron {s.target}")
        if s.source >= g.inputs and s.source not in seen:
            raise ValueError(f"{name}: unknown source neuron {s.source}")
        if (s.source, s.target) in pairs:
            raise ValueError(f"{name}: duplicate synapse")
        if not math.isfinite(s.weight):
            raise ValueError(f"{name}: weight is not a finite number")
        pairs.add((s.source, s.target))


def parse_genome(data: Any, origin: str = "network") -> Genome:
    """Validate a decoded document; raise :class:`Ens3Error` with one line naming the item."""
    return validated(Genome, data, origin)



def load_genome(path: str | Path) -> Genome:
    """Read an ``ens3.network/1`` JSON file."""
    p = Path(path)
    text = read_text(p)
    try:
        data = json.loads(text, parse_constant=_reject_constant)
    except (json.JSONDecodeError, ValueError) as exc:
        raise Ens3Error(f"{p}: not valid JSON: {exc}") from None
    except RecursionError:  # the json module recurses per nesting level
        raise Ens3Error(f"{p}: not valid JSON: nested too deeply") from None
    return parse_genome(data, str(p))


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not a finite number")


def save_genome(genome: Genome, path: str | Path) -> None:
    """Write a genome as pretty JSON (atomically: a crash never leaves half a file)."""
    p = Path(path)
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(json.dumps(genome.model_dump(exclude_none=True), indent=1) + "\n")
    tmp.replace(p)


class Network:
    """Eq. (1) compiled to dense arrays. ``step`` maps inputs ``I(t)`` to ``tanh`` of the outputs.

    Row/column order of the state vector: outputs first, then hidden neurons, in genome order.
    """

    def __init__(self, genome: Genome):
        self.genome = genome
        self.n_inputs = genome.inputs
        self.n_outputs = genome.outputs
        order = genome.output_ids + genome.hidden_ids
        self.neuron_ids = order
        index = {nid: k for k, nid in enumerate(order)}
        n = len(order)
        self.w = np.zeros((n, n))  # w[i, j]: from neuron j to neuron i
        self.w_in = np.zeros((n, genome.inputs))  # w'[i, k]: from input k to neuron i
        biases = {x.id: x.bias for x in genome.neurons}
        self.bias = np.array([biases[i] for i in order])
        for s in genome.synapses:
            if s.source < genome.inputs:
                self.w_in[index[s.target], s.source] = s.weight
            else:
                self.w[index[s.target], index[s.source]] = s.weight
        self.activity = np.zeros(n)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Network:
        return cls(parse_genome(data))

    @classmethod
    def load(cls, path: str | Path) -> Network:
        return cls(load_genome(path))

    def to_dict(self) -> dict[str, Any]:
        return self.genome.model_dump(exclude_none=True)

    def reset(self) -> None:
        """All activities to zero, as at the start of an episode."""
        self.activity = np.zeros(len(self.neuron_ids))

    def step(self, inputs: np.ndarray) -> np.ndarray:
        """One update of eq. (1); returns ``tanh`` of the output neurons' new activities."""
        a = self.w @ np.tanh(self.activity) + self.w_in @ inputs + self.bias
        self.activity = a
        return np.tanh(a[: self.n_outputs])

    def activities(self) -> dict[int, float]:
        """Current activity by neuron id (for traces and plots)."""
        return {nid: float(a) for nid, a in zip(self.neuron_ids, self.activity, strict=True)}
