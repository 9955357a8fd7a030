"""The ENS³ variation operator V = V_s · V_p, applied to a copy of a parent genome.

Source: Pasemann et al., "Robot control and the evolution of modular neurodynamics", section 2:
"The operator V_s acts by insertion and deletion of neurons and connections according to fixed
per-neuron and per-connection probabilities. Parametric mutations V_p are realized by perturbing
the values of weight and bias terms with random numbers drawn from a user defined interval due
again to fixed probabilities." docs/design.md §4; parameters in :class:`common.params.VariationParams`.

Order of one call (V_s first, then V_p, so new synapses may also be perturbed):

1. delete hidden neurons, each with ``delete_neuron`` (its synapses go with it);
2. delete synapses, each with ``delete_synapse``;
3. insert neurons: each non-input neuron ``j`` (output or hidden), with ``insert_neuron``,
   gets a new hidden neuron ``h`` feeding it: synapses ``s->h`` (``s`` drawn uniformly among the
   inputs and the non-input neurons present before this step) and ``h->j``, both weights from
   ``initial_weight``. So a new neuron is never inert (ENS³ inserts neurons with random
   connections, not by splitting a synapse as NEAT does). Its id is the parent's largest id + 1
   (then + 2, ...): ids stay unique and an id deleted in this call is never reused in it;
4. insert synapses: each absent, allowed pair ``source->target`` (any source, a non-input
   target, self-connections allowed, not both in a module A: below), with ``insert_synapse``;
   weight from ``initial_weight``;
5. perturb each weight with ``weight_change`` by a draw from ``weight_step``, and each bias
   (outputs and hidden) with ``bias_change`` by a draw from ``bias_step``. New and perturbed
   weights are clipped to ``|w| ≤ weight_limit``; untouched weights are left as they are.

Rules: deletions happen before insertions, so nothing inserted is deleted in the same call, and
a synapse deleted in a call is not re-inserted in it (the records are a plain difference). No
synapse ever targets an input. Caps: a neuron is inserted only while ``hidden < max_hidden`` and
two synapse slots are free (``synapses + 2 ≤ max_synapses``); synapse insertions beyond the cap
are dropped at random. A genome already above a cap is never shrunk to fit it.

Frozen parts (module expansion, paper 2.1; ``Neuron.frozen`` / ``Synapse.frozen``):

* ``"structure"``: the item is never deleted; its weight or bias still varies (V_p applies);
* ``"all"``: the item is never deleted and its weight or bias never changes;
* ``"sealed"`` (a neuron): as ``"all"``, and no synapse is ever inserted into it, nor a new
  neuron feeding it: a hand-built generator (an oscillator) whose dynamics nothing evolved can
  drive to a fixed point; evolution may still use its output. On a synapse it means ``"all"``;
* a hidden neuron that is not frozen but carries a frozen synapse is not deleted either (that
  would delete the synapse);
* A's induced subgraph stays as it was: no synapse is inserted whose source and target are
  both A's (its frozen neurons, and the inputs that feed one of its frozen synapses) — "the
  architecture ... of modules A stay fixed". New synapses from outside A into it, from A to
  outside it, and new neurons between A's neurons (step 3) are allowed: a module is a fixed
  *subnetwork* of a larger network that "may use additional connections and internal
  neurons". Not being frozen, they may later vary or be deleted.

Determinism: the offspring is a function of (parent, params, rng state) only; the draws are
vectorised (one ``rng.random(n) < p`` per operator).

Mutation records (stored in the lineage and shown by ``ens3 lineage``), one string per change,
in the order above. Grammar (``ID`` a decimal neuron id, ``NUM`` a float with two decimals,
``SIGNED`` a ``NUM`` with an explicit ``+`` or ``-``)::

    record  := "+neuron " ID                      a hidden neuron was inserted (bias 0)
             | "-neuron " ID                      a hidden neuron was deleted
             | "+synapse " ID "->" ID " w=" NUM   a synapse was inserted with this weight
             | "-synapse " ID "->" ID             a synapse was deleted
             | "w " ID "->" ID " " SIGNED         a weight changed by this amount
             | "b " ID " " SIGNED                 a bias changed by this amount

A deleted neuron's synapses are recorded (``-synapse``) before its ``-neuron``; an inserted
neuron's ``+neuron`` comes before its two ``+synapse``. :func:`parse_record` reads them back.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from ens3.common.network import Frozen, Genome
from ens3.common.params import VariationParams

_NONE, _STRUCTURE, _ALL, _SEALED = 0, 1, 2, 3  # from _ALL up, a weight or bias never varies
_CODE: dict[Frozen | None, int] = {None: _NONE, "structure": _STRUCTURE, "all": _ALL,
                                   "sealed": _SEALED}
_MARK: dict[int, Frozen | None] = {v: k for k, v in _CODE.items()}


def mutate(
    genome: Genome, params: VariationParams, rng: np.random.Generator
) -> tuple[Genome, list[str]]:
    """Apply V = V_s · V_p to a copy of ``genome``; return the offspring and its mutation records.

    The input genome is never modified.
    """
    d = _Draft.of(genome)
    records: list[str] = []
    _delete_neurons(d, params.delete_neuron, rng, records)
    _delete_synapses(d, params.delete_synapse, rng, records)
    _insert_neurons(d, params, rng, records)
    _insert_synapses(d, params, rng, records)
    _perturb_weights(d, params, rng, records)
    _perturb_biases(d, params, rng, records)
    return d.genome(), records


@dataclass
class _Draft:
    """A genome as parallel arrays, so each operator is a few vectorised steps."""

    inputs: int
    outputs: int
    next_id: int
    ids: np.ndarray  # non-input neuron ids, genome order (outputs first)
    bias: np.ndarray
    nfz: np.ndarray  # frozen codes of the neurons
    src: np.ndarray
    tgt: np.ndarray
    w: np.ndarray
    sfz: np.ndarray  # frozen codes of the synapses
    dropped: list[tuple[int, int]] = field(default_factory=list)  # deleted in this call

    @classmethod
    def of(cls, g: Genome) -> _Draft:
        syn = g.synapses
        ids = np.array([n.id for n in g.neurons], dtype=np.int64)
        return cls(
            inputs=g.inputs,
            outputs=g.outputs,
            next_id=int(max(g.inputs + g.outputs - 1, ids.max())) + 1,
            ids=ids,
            bias=np.array([n.bias for n in g.neurons], dtype=float),
            nfz=np.array([_CODE[n.frozen] for n in g.neurons], dtype=np.int8),
            src=np.array([s.source for s in syn], dtype=np.int64),
            tgt=np.array([s.target for s in syn], dtype=np.int64),
            w=np.array([s.weight for s in syn], dtype=float),
            sfz=np.array([_CODE[s.frozen] for s in syn], dtype=np.int8),
        )

    def keep_neurons(self, mask: np.ndarray) -> None:
        self.ids, self.bias, self.nfz = self.ids[mask], self.bias[mask], self.nfz[mask]

    def keep_synapses(self, mask: np.ndarray) -> None:
        self.src, self.tgt = self.src[mask], self.tgt[mask]
        self.w, self.sfz = self.w[mask], self.sfz[mask]

    def add_synapses(self, src: np.ndarray, tgt: np.ndarray, w: np.ndarray) -> None:
        self.src = np.concatenate([self.src, src])
        self.tgt = np.concatenate([self.tgt, tgt])
        self.w = np.concatenate([self.w, w])
        self.sfz = np.concatenate([self.sfz, np.zeros(len(src), dtype=np.int8)])

    def module_members(self) -> np.ndarray:
        """Ids of a module A's neurons: the frozen ones and the inputs feeding a frozen synapse.

        An input of A that A never used is not told apart from a new input (the genome does not
        record A's input count), so it counts as outside A.
        """
        frozen = self.sfz != _NONE
        used_inputs = self.src[frozen & (self.src < self.inputs)]
        return np.union1d(self.ids[self.nfz != _NONE], used_inputs)

    def hidden_mask(self) -> np.ndarray:
        return self.ids >= self.inputs + self.outputs

    def genome(self) -> Genome:
        """Validate once at the end (measured: faster than ``model_construct`` of every item)."""
        neurons = [_item({"id": i, "bias": b}, f) for i, b, f in self._rows_n()]
        synapses = [
            _item({"source": s, "target": t, "weight": w}, f) for s, t, w, f in self._rows_s()
        ]
        doc = {"inputs": self.inputs, "outputs": self.outputs, "neurons": neurons}
        return Genome.model_validate({**doc, "synapses": synapses})

    def _rows_n(self) -> zip[tuple[int, float, int]]:
        return zip(self.ids.tolist(), self.bias.tolist(), self.nfz.tolist(), strict=True)

    def _rows_s(self) -> zip[tuple[int, int, float, int]]:
        cols = (self.src.tolist(), self.tgt.tolist(), self.w.tolist(), self.sfz.tolist())
        return zip(*cols, strict=True)


def _item(fields: dict[str, Any], code: int) -> dict[str, Any]:
    if code != _NONE:
        fields["frozen"] = _MARK[code]
    return fields


def _clip(w: np.ndarray, limit: float) -> np.ndarray:
    return np.clip(w, -limit, limit)


def _delete_neurons(d: _Draft, p: float, rng: np.random.Generator, records: list[str]) -> None:
    """V_s: each deletable hidden neuron goes with probability ``p``, with all its synapses."""
    hidden = np.flatnonzero(d.hidden_mask())
    hit = hidden[rng.random(len(hidden)) < p]
    pinned = np.concatenate([d.src[d.sfz != _NONE], d.tgt[d.sfz != _NONE]])
    doomed = d.ids[hit[(d.nfz[hit] == _NONE) & ~np.isin(d.ids[hit], pinned)]]
    if len(doomed) == 0:
        return
    for nid in doomed.tolist():
        touch = np.flatnonzero((d.src == nid) | (d.tgt == nid))
        records.extend(f"-synapse {d.src[k]}->{d.tgt[k]}" for k in touch)
        records.append(f"-neuron {nid}")
    d.keep_synapses(~(np.isin(d.src, doomed) | np.isin(d.tgt, doomed)))
    d.keep_neurons(~np.isin(d.ids, doomed))


def _delete_synapses(d: _Draft, p: float, rng: np.random.Generator, records: list[str]) -> None:
    """V_s: each synapse that is not frozen goes with probability ``p``."""
    gone = (rng.random(len(d.src)) < p) & (d.sfz == _NONE)
    d.dropped = list(zip(d.src[gone].tolist(), d.tgt[gone].tolist(), strict=True))
    records.extend(f"-synapse {s}->{t}" for s, t in d.dropped)
    d.keep_synapses(~gone)


def _insert_neurons(
    d: _Draft, params: VariationParams, rng: np.random.Generator, records: list[str]
) -> None:
    """V_s: each non-input neuron, with ``insert_neuron``, gets a new hidden neuron feeding it
    (a sealed one never)."""
    targets = d.ids[(rng.random(len(d.ids)) < params.insert_neuron) & (d.nfz != _SEALED)]
    room = min(
        params.max_hidden - int(d.hidden_mask().sum()),
        (params.max_synapses - len(d.src)) // 2,
    )
    targets = targets[: max(room, 0)]
    if len(targets) == 0:
        return
    pool = np.concatenate([np.arange(d.inputs), d.ids])
    sources = pool[rng.integers(0, len(pool), size=len(targets))]
    weights = rng.uniform(*params.initial_weight, size=(len(targets), 2))
    weights = _clip(weights, params.weight_limit)
    new = np.arange(d.next_id, d.next_id + len(targets))
    d.next_id += len(targets)
    d.ids = np.concatenate([d.ids, new])
    d.bias = np.concatenate([d.bias, np.zeros(len(new))])
    d.nfz = np.concatenate([d.nfz, np.zeros(len(new), dtype=np.int8)])
    d.add_synapses(
        np.concatenate([sources, new]),
        np.concatenate([new, targets]),
        np.concatenate([weights[:, 0], weights[:, 1]]),
    )
    for h, s, j, (w_in, w_out) in zip(new, sources, targets, weights.tolist(), strict=True):
        records.append(f"+neuron {h}")
        records.append(f"+synapse {s}->{h} w={w_in:.2f}")
        records.append(f"+synapse {h}->{j} w={w_out:.2f}")


def _insert_synapses(
    d: _Draft, params: VariationParams, rng: np.random.Generator, records: list[str]
) -> None:
    """V_s: each absent pair ``source->non-input`` is added with ``insert_synapse``."""
    sources = np.concatenate([np.arange(d.inputs), np.sort(d.ids)])
    targets = np.sort(d.ids)
    present = np.zeros((len(sources), len(targets)), dtype=bool)
    present[np.searchsorted(sources, d.src), np.searchsorted(targets, d.tgt)] = True
    if d.dropped:  # a synapse deleted in this call is not re-inserted in it
        src, tgt = np.array(d.dropped).T
        present[np.searchsorted(sources, src), np.searchsorted(targets, tgt)] = True
    inside = d.module_members()  # A's induced subgraph gets no new synapse (paper 2.1)
    present |= np.isin(sources, inside)[:, None] & np.isin(targets, inside)[None, :]
    present[:, np.isin(targets, d.ids[d.nfz == _SEALED])] = True  # nothing new into a sealed one
    chosen = np.argwhere((rng.random(present.shape) < params.insert_synapse) & ~present)
    room = max(params.max_synapses - len(d.src), 0)
    if len(chosen) > room:
        chosen = chosen[np.sort(rng.permutation(len(chosen))[:room])]
    if len(chosen) == 0:
        return
    src, tgt = sources[chosen[:, 0]], targets[chosen[:, 1]]
    w = _clip(rng.uniform(*params.initial_weight, size=len(chosen)), params.weight_limit)
    d.add_synapses(src, tgt, w)
    records.extend(
        f"+synapse {s}->{t} w={x:.2f}" for s, t, x in zip(src, tgt, w.tolist(), strict=True)
    )


def _perturb_weights(
    d: _Draft, params: VariationParams, rng: np.random.Generator, records: list[str]
) -> None:
    """V_p: each weight not frozen "all" or "sealed" moves by a ``weight_step`` draw w.p.
    ``weight_change``."""
    n = len(d.w)
    hit = (rng.random(n) < params.weight_change) & (d.sfz < _ALL)
    step = rng.uniform(*params.weight_step, size=n)
    new = _clip(d.w[hit] + step[hit], params.weight_limit)
    delta = new - d.w[hit]
    d.w[hit] = new
    for s, t, x in zip(d.src[hit], d.tgt[hit], delta.tolist(), strict=True):
        if x != 0.0:
            records.append(f"w {s}->{t} {x:+.2f}")


def _perturb_biases(
    d: _Draft, params: VariationParams, rng: np.random.Generator, records: list[str]
) -> None:
    """V_p: each bias not frozen "all" or "sealed" moves, w.p. ``bias_change``, by a
    ``bias_step`` draw."""
    n = len(d.bias)
    hit = rng.random(n) < params.bias_change
    step = rng.uniform(*params.bias_step, size=n)
    hit &= (d.nfz < _ALL) & (step != 0.0)
    d.bias[hit] += step[hit]
    records.extend(f"b {i} {x:+.2f}" for i, x in zip(d.ids[hit], step[hit].tolist(), strict=True))


class MutationRecord(NamedTuple):
    """A parsed mutation record; ``kind`` is its first word."""

    kind: str  # "+neuron" | "-neuron" | "+synapse" | "-synapse" | "w" | "b"
    source: int  # the neuron id, for neuron and bias records
    target: int | None
    value: float | None  # weight of a new synapse, or the change of a weight or bias


_ID, _NUM, _SIGNED = r"(?P<a>\d+)", r"(?P<v>-?\d+\.\d+)", r"(?P<v>[+-]\d+\.\d+)"
_PAIR = _ID + r"->(?P<b>\d+)"
_GRAMMAR = {
    "+neuron": re.compile(rf"\+neuron {_ID}"),
    "-neuron": re.compile(rf"-neuron {_ID}"),
    "+synapse": re.compile(rf"\+synapse {_PAIR} w={_NUM}"),
    "-synapse": re.compile(rf"-synapse {_PAIR}"),
    "w": re.compile(rf"w {_PAIR} {_SIGNED}"),
    "b": re.compile(rf"b {_ID} {_SIGNED}"),
}


def parse_record(text: str) -> MutationRecord:
    """Read one mutation record back (grammar in the module docstring); ValueError if malformed."""
    kind = text.split(" ", 1)[0]
    pattern = _GRAMMAR.get(kind)
    m = pattern.fullmatch(text) if pattern else None
    if m is None:
        raise ValueError(f"not a mutation record: {text!r}")
    found = m.groupdict()
    target = int(found["b"]) if found.get("b") else None
    value = float(found["v"]) if found.get("v") else None
    return MutationRecord(kind, int(found["a"]), target, value)
