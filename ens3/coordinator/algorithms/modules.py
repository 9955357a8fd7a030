"""Module expansion and the initial population of an ENS³ run.

Source: Pasemann et al., section 2.1. The initial population is either the standard one ("networks
with no internal neurons and no connections") or copies of an evolved module A "with an extended
number of unconnected input and output neurons if task β is demanding it", in one of three modes:

* ``restricted``: "the architecture and parameters of modules A stay fixed" → every module
  neuron and synapse is marked ``frozen="all"`` (never deleted, weight and bias never change);
* ``semi-restricted``: "only the architecture of A is fixed" → ``frozen="structure"``
  (never deleted; weights and biases vary under V_p);
* ``free``: nothing fixed → no frozen marks at all (marks the module carried are cleared).

The mode sets the marks of every module item, with one exception: under semi-restricted, an item
the module file itself marks ``"all"`` stays ``"all"`` — a module may hold a part that must not
drift while the rest of A is tuned (a hand-built oscillator, docs/phototaxis.md, whose rotation
angle a weight step of ±0.5 would destroy); and under both restricted modes a neuron the file
marks ``"sealed"`` stays sealed (nothing new may feed it). Restricted marks everything else
``"all"``; free clears every mark. What stays fixed in both restricted modes is A's architecture: "modules A will be
fixed subnetworks of evolving larger networks B which now may use additional connections and
internal neurons", so variation adds no synapse between two of A's neurons (A's induced subgraph
is unchanged), only synapses and neurons from or to outside A
(ens3/coordinator/algorithms/variation.py).

Renumbering (ids: inputs ``0..m-1``, outputs ``m..m+k-1``, hidden after). Growing a module of
``m0`` inputs and ``k0`` outputs to ``m`` inputs and ``k`` outputs maps:

* input ``i`` → ``i`` (the new inputs are ``m0..m-1``);
* output ``m0 + j`` → ``m + j`` (the new outputs are ``m + k0 .. m + k - 1``, bias 0);
* hidden ``h`` → ``h + (m + k) − (m0 + k0)``, a constant shift that keeps the hidden order and
  any gaps in the ids, so a module neuron is easy to recognise in the expanded network.

New inputs and outputs are unconnected, so with the new inputs fed zeros the expanded network's
old outputs follow exactly the module's dynamics.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ens3.common.errors import Ens3Error
from ens3.common.experiment import ModuleMode
from ens3.common.network import Frozen, Genome

_MARK: dict[str, Frozen | None] = {
    "restricted": "all",
    "semi-restricted": "structure",
    "free": None,
}


def expand_module(module: Genome, inputs: int, outputs: int, mode: ModuleMode) -> Genome:
    """A copy of ``module`` with ``inputs`` inputs and ``outputs`` outputs, marked for ``mode``."""
    if module.inputs > inputs or module.outputs > outputs:
        raise Ens3Error(
            f"module: has {module.inputs} inputs and {module.outputs} outputs, "
            f"but the task has {inputs} inputs and {outputs} outputs; a module can only grow"
        )
    if mode not in _MARK:
        raise Ens3Error(f"module: mode {mode!r} is not one of {', '.join(_MARK)}")
    new_id = _renumbering(module, inputs, outputs)
    neurons = [_marked({"id": new_id(n.id), "bias": n.bias}, _mark(mode, n.frozen))
               for n in module.neurons]
    neurons += [{"id": i} for i in range(inputs + module.outputs, inputs + outputs)]
    synapses = [
        _marked({"source": new_id(s.source), "target": new_id(s.target), "weight": s.weight},
                _mark(mode, s.frozen))
        for s in module.synapses
    ]
    # outputs first, then hidden: new outputs go between the module's outputs and its hidden ones
    neurons.sort(key=lambda n: n["id"] >= inputs + outputs)
    return Genome.model_validate(
        {"inputs": inputs, "outputs": outputs, "neurons": neurons, "synapses": synapses}
    )


def _renumbering(module: Genome, inputs: int, outputs: int) -> Callable[[int], int]:
    """Old id → new id, as in the module docstring."""
    m0, k0 = module.inputs, module.outputs
    shift_out, shift_hidden = inputs - m0, (inputs + outputs) - (m0 + k0)

    def new_id(old: int) -> int:
        if old < m0:
            return old
        return old + (shift_out if old < m0 + k0 else shift_hidden)

    return new_id


def _mark(mode: ModuleMode, carried: Frozen | None) -> Frozen | None:
    """The mark of a module item under ``mode``, given the mark the module file gave it."""
    if mode != "free" and carried == "sealed":
        return "sealed"
    if mode == "semi-restricted" and carried == "all":
        return "all"
    return _MARK[mode]


def _marked(fields: dict[str, Any], mark: Frozen | None) -> dict[str, Any]:
    if mark is not None:
        fields["frozen"] = mark
    return fields


def initial_population(
    size: int, inputs: int, outputs: int, module: Genome | None, mode: ModuleMode
) -> list[Genome]:
    """Generation 0: ``size`` empty networks, or ``size`` copies of the expanded ``module``."""
    if size < 1:
        raise Ens3Error(f"selection.size: need at least 1 individual, got {size}")
    if module is None:
        return [Genome.empty(inputs, outputs) for _ in range(size)]
    seed = expand_module(module, inputs, outputs, mode)
    return [seed.model_copy(deep=True) for _ in range(size)]
