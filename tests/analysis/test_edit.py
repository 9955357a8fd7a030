"""Hand edits of networks (ens3/analysis/edit.py): semantics, validation, clear errors, round trips."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from ens3.analysis.edit import (
    Edits,
    add_synapse,
    apply_edits,
    delete_synapse,
    parse_edits,
    parse_weighted,
    remove_neuron,
    set_weight,
)
from ens3.common.errors import Ens3Error
from ens3.common.network import Genome, Neuron, Synapse, load_genome, save_genome


def net() -> Genome:
    """8 inputs, outputs 8 and 9, hidden 10; a self-loop on 9 and a frozen synapse."""
    syn = [(0, 8, -1.2), (3, 9, 0.7), (9, 9, 1.09), (8, 9, -0.4), (2, 10, 0.5), (10, 8, 0.9)]
    return Genome(inputs=8, outputs=2, neurons=[Neuron(id=8), Neuron(id=9), Neuron(id=10)],
                  synapses=[Synapse(source=s, target=t, weight=w) for s, t, w in syn[:-1]]
                  + [Synapse(source=10, target=8, weight=0.9, frozen="all")])


def weights(g: Genome) -> dict[tuple[int, int], float]:
    return {(s.source, s.target): s.weight for s in g.synapses}


def test_set_changes_one_weight_and_keeps_the_rest() -> None:
    """--set 9->9=1.5 changes exactly that weight (the paper's w^s experiment)."""
    before = net()
    after = set_weight(before, (9, 9), 1.5)
    assert weights(after) == {**weights(before), (9, 9): 1.5}
    assert weights(before)[(9, 9)] == 1.09  # the input is not modified


def test_set_keeps_a_frozen_mark() -> None:
    """Changing a frozen synapse by hand keeps it marked frozen (module parts stay marked)."""
    after = set_weight(net(), (10, 8), -0.3)
    assert [s.frozen for s in after.synapses if (s.source, s.target) == (10, 8)] == ["all"]


def test_remove_neuron_takes_its_synapses() -> None:
    """Removing hidden neuron 10 removes it and every synapse from or to it."""
    after = remove_neuron(net(), 10)
    assert after.hidden_ids == []
    assert all(10 not in edge for edge in weights(after))
    assert len(after.synapses) == len(net().synapses) - 2


@pytest.mark.parametrize(("edit", "message"), [
    (lambda g: set_weight(g, (1, 9), 1.0), "synapse 1->9 does not exist"),
    (lambda g: delete_synapse(g, (9, 8)), "synapse 9->8 does not exist"),
    (lambda g: add_synapse(g, (3, 9), 1.0), "synapse 3->9 already exists"),
    (lambda g: add_synapse(g, (3, 12), 1.0), "there is no neuron 12"),
    (lambda g: add_synapse(g, (9, 2), 1.0), "2 is an input"),
    (lambda g: remove_neuron(g, 9), "9: an output"),
    (lambda g: remove_neuron(g, 3), "3: an input"),
])
def test_edits_of_absent_or_forbidden_items_are_errors(edit, message) -> None:
    """An edit naming what is not there (or cannot be) is an Ens3Error naming it, not a no-op."""
    with pytest.raises(Ens3Error, match=message) as err:
        edit(net())
    assert "\n" not in str(err.value)


@pytest.mark.parametrize(("flag", "spec", "message"), [
    ("--set", "3->9", "expected SRC->DST=WEIGHT"),
    ("--set", "3->9=abc", "weight 'abc' is not a number"),
    ("--set", "3->9=inf", "finite"),
    ("--add", "a->9=1", "expected SRC->DST"),
    ("--delete", "3-9", "expected SRC->DST"),
    ("--remove-neuron", "x", "expected a neuron id"),
])
def test_bad_specs_name_flag_and_spec(flag: str, spec: str, message: str) -> None:
    """A malformed spec is refused with the flag and the spec in the message."""
    kwargs = {"--set": "set_", "--add": "add", "--delete": "delete",
              "--remove-neuron": "remove_neuron"}
    with pytest.raises(Ens3Error, match=message) as err:
        parse_edits(**{kwargs[flag]: [spec]})
    assert flag in str(err.value) and repr(spec) in str(err.value)


def test_apply_order_remove_delete_set_add() -> None:
    """All flags together apply in the documented order, and the result validates."""
    edits = parse_edits(set_=["9->9=2.0"], delete=["0->8"], add=["0->9=0.25", "8->8=1.1"],
                        remove_neuron=["10"])
    out = apply_edits(net(), edits)
    assert weights(out) == {(3, 9): 0.7, (9, 9): 2.0, (8, 9): -0.4, (0, 9): 0.25, (8, 8): 1.1}


def test_edit_file_round_trip(tmp_path: Path) -> None:
    """An edited network saved and loaded again is the same network."""
    out = apply_edits(net(), Edits(set=[((3, 9), -0.5)], add=[((1, 8), 0.3)]))
    save_genome(out, tmp_path / "e.json")
    assert load_genome(tmp_path / "e.json") == out


def test_parse_weighted_reads_spaces_and_signs() -> None:
    """Specs tolerate spaces and signs: ' 9 -> 9 = -1.5e0'."""
    assert parse_weighted(" 9 -> 9 = -1.5e0", "--set") == ((9, 9), -1.5)


edges = st.sampled_from([(0, 8), (3, 9), (9, 9), (8, 9), (2, 10), (10, 8)])


@given(edge=edges, w=st.floats(-5, 5, allow_nan=False))
def test_delete_then_add_is_set(edge: tuple[int, int], w: float) -> None:
    """Deleting a synapse and adding it back with weight w gives the same weights as --set."""
    g = net()
    via_delete = add_synapse(delete_synapse(g, edge), edge, w)
    assert weights(via_delete) == weights(set_weight(g, edge, w))
