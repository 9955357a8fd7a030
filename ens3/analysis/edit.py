"""Editing a network by hand: set, delete and add synapses, remove hidden neurons.

The paper's analysis tool lets "synaptic weights be changed and connections be deleted or added
by hand", and the manipulated network is loaded again (section 4; the w^s > 1 experiment of
section 3.1). ``ens3 edit`` does that on ``ens3.network/1`` files. Every edit names a synapse
as ``SRC->DST`` (neuron ids, as ``ens3 plot net`` shows them) and, for ``--set``/``--add``, a
weight ``SRC->DST=W``. Edits apply in a fixed order — remove neurons, delete, set, add — and
the result is validated like any network file, so an edit can never produce a file that
``ens3 evaluate`` would refuse. An edit that names something absent is an error, not a no-op:
a typo must not silently leave the network unchanged.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field

from ens3.common.errors import Ens3Error
from ens3.common.network import Genome, Synapse, parse_genome

_EDGE = re.compile(r"\s*(\d+)\s*->\s*(\d+)\s*")
_WEIGHTED = re.compile(r"(?P<edge>[^=]+)=(?P<w>.+)")

Edge = tuple[int, int]


@dataclass(frozen=True)
class Edits:
    """What to change, already parsed."""

    remove_neurons: list[int] = field(default_factory=list)
    delete: list[Edge] = field(default_factory=list)
    set: list[tuple[Edge, float]] = field(default_factory=list)
    add: list[tuple[Edge, float]] = field(default_factory=list)


def parse_edge(spec: str, flag: str = "synapse", whole: str | None = None) -> Edge:
    """``"3->9"`` → (3, 9); Ens3Error naming the flag and the spec (``whole``, if this is a
    part of it) otherwise."""
    m = _EDGE.fullmatch(spec)
    if m is None:
        shown = spec if whole is None else whole
        raise Ens3Error(f"{flag} {shown!r}: expected SRC->DST (two neuron ids), e.g. 3->9")
    return int(m[1]), int(m[2])


def parse_weighted(spec: str, flag: str) -> tuple[Edge, float]:
    """``"3->9=1.5"`` → ((3, 9), 1.5)."""
    m = _WEIGHTED.fullmatch(spec)
    if m is None:
        raise Ens3Error(f"{flag} {spec!r}: expected SRC->DST=WEIGHT, e.g. 9->9=1.5")
    edge = parse_edge(m["edge"], flag, whole=spec)
    try:
        w = float(m["w"])
    except ValueError:
        raise Ens3Error(f"{flag} {spec!r}: weight {m['w'].strip()!r} is not a number") from None
    if not math.isfinite(w):
        raise Ens3Error(f"{flag} {spec!r}: weight must be a finite number")
    return edge, w


def parse_neuron(spec: str, flag: str = "--remove-neuron") -> int:
    if not spec.strip().isdigit():
        raise Ens3Error(f"{flag} {spec!r}: expected a neuron id")
    return int(spec)


def parse_edits(
    set_: Sequence[str] = (), delete: Sequence[str] = (), add: Sequence[str] = (),
    remove_neuron: Sequence[str] = (),
) -> Edits:
    """The command-line specs, parsed (each flag may be given many times)."""
    return Edits(
        remove_neurons=[parse_neuron(s) for s in remove_neuron],
        delete=[parse_edge(s, "--delete") for s in delete],
        set=[parse_weighted(s, "--set") for s in set_],
        add=[parse_weighted(s, "--add") for s in add],
    )


def apply_edits(genome: Genome, edits: Edits, origin: str = "edited network") -> Genome:
    """A new genome with ``edits`` applied (the input is not modified), validated."""
    g = genome
    for n in edits.remove_neurons:
        g = remove_neuron(g, n)
    for e in edits.delete:
        g = delete_synapse(g, e)
    for e, w in edits.set:
        g = set_weight(g, e, w)
    for e, w in edits.add:
        g = add_synapse(g, e, w)
    return parse_genome(g.model_dump(exclude_none=True), origin)


def find_synapse(genome: Genome, edge: Edge) -> int:
    """Index of synapse ``edge`` in ``genome.synapses``; Ens3Error if there is none."""
    for k, s in enumerate(genome.synapses):
        if (s.source, s.target) == edge:
            return k
    raise Ens3Error(f"synapse {edge[0]}->{edge[1]} does not exist in the network")


def delete_synapse(genome: Genome, edge: Edge) -> Genome:
    """The network without synapse ``edge``."""
    k = find_synapse(genome, edge)
    return genome.model_copy(update={"synapses": genome.synapses[:k] + genome.synapses[k + 1:]})


def set_weight(genome: Genome, edge: Edge, weight: float) -> Genome:
    """The network with synapse ``edge`` at ``weight`` (its frozen mark kept)."""
    k = find_synapse(genome, edge)
    synapses = list(genome.synapses)
    synapses[k] = synapses[k].model_copy(update={"weight": float(weight)})
    return genome.model_copy(update={"synapses": synapses})


def scale_weight(genome: Genome, edge: Edge, factor: float) -> Genome:
    """The network with synapse ``edge``'s weight multiplied by ``factor``."""
    w = genome.synapses[find_synapse(genome, edge)].weight * factor
    return set_weight(genome, edge, w + 0.0)  # + 0.0: a negative weight times 0 is 0, not -0


def add_synapse(genome: Genome, edge: Edge, weight: float) -> Genome:
    """The network with a new synapse ``edge``; Ens3Error if it exists or cannot exist."""
    src, dst = edge
    if any((s.source, s.target) == edge for s in genome.synapses):
        raise Ens3Error(f"synapse {src}->{dst} already exists (use --set to change its weight)")
    known = set(range(genome.inputs)) | {n.id for n in genome.neurons}
    for nid in edge:
        if nid not in known:
            raise Ens3Error(f"synapse {src}->{dst}: there is no neuron {nid}")
    if dst < genome.inputs:
        raise Ens3Error(f"synapse {src}->{dst}: {dst} is an input (inputs are buffers)")
    new = Synapse(source=src, target=dst, weight=float(weight))
    return genome.model_copy(update={"synapses": [*genome.synapses, new]})


def remove_neuron(genome: Genome, nid: int) -> Genome:
    """The network without hidden neuron ``nid`` and every synapse from or to it."""
    if nid not in genome.hidden_ids:
        what = ("an input" if nid < genome.inputs else
                "an output" if nid in genome.output_ids else "not a neuron of the network")
        raise Ens3Error(f"--remove-neuron {nid}: {what}; only hidden neurons can be removed")
    return genome.model_copy(update={
        "neurons": [n for n in genome.neurons if n.id != nid],
        "synapses": [s for s in genome.synapses if nid not in (s.source, s.target)],
    })
