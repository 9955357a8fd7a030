"""Lesion studies (ens3/analysis/lesion.py): which variants, same seeds, effects sorted."""

from __future__ import annotations

import pytest

from ens3.analysis.lesion import SELF_SCALES, Setting, episode_seeds, lesions, score, study
from ens3.common.errors import Ens3Error
from ens3.common.network import Genome, Neuron, Synapse
from ens3.common.robot import RobotConfig
from ens3.common.task import TaskConfig
from ens3.common.world import load_world


def avoider() -> Genome:
    """A small obstacle avoider: forward bias, front sensors cross-inhibit, one self-loop, and
    one synapse of weight 0 (removing it must change nothing)."""
    syn = [(2, 9, -1.5), (3, 8, -1.5), (0, 9, -0.8), (5, 8, -0.8), (8, 8, 0.6), (4, 9, 0.0)]
    return Genome(inputs=8, outputs=2, neurons=[Neuron(id=8, bias=0.6), Neuron(id=9, bias=0.6)],
                  synapses=[Synapse(source=s, target=t, weight=w) for s, t, w in syn])


def setting(episodes: int = 2, steps: int = 80) -> Setting:
    return Setting(load_world("simple"), RobotConfig(), TaskConfig(steps=steps),
                   episode_seeds(3, episodes))


def test_variants_remove_each_synapse_and_scale_self_loops() -> None:
    """One removal per ordinary synapse; three scalings (0, 0.5, 1.5) per self-connection."""
    g = avoider()
    found = lesions(g)
    assert len(found) == 5 + len(SELF_SCALES)
    removed = [v for v in found if v.new_weight is None]
    assert {(v.source, v.target) for v in removed} == {(2, 9), (3, 8), (0, 9), (5, 8), (4, 9)}
    for v in removed:
        assert len(v.genome.synapses) == len(g.synapses) - 1
        assert all((s.source, s.target) != (v.source, v.target) for s in v.genome.synapses)
    loops = [v for v in found if v.new_weight is not None]
    assert [v.new_weight for v in loops] == pytest.approx([0.0, 0.3, 0.9])
    assert [v.name for v in loops] == ["8->8 x0", "8->8 x0.5", "8->8 x1.5"]


def test_same_seeds_make_a_null_lesion_exactly_null() -> None:
    """Intact and lesioned networks run on the same episode seeds, so removing a weight-0
    synapse changes the fitness by exactly nothing; rows come largest |effect| first."""
    intact, rows = study(avoider(), setting())
    null = next(r for r in rows if (r.source, r.target) == (4, 9))
    assert null.delta == 0.0 and null.fitness == intact.fitness
    assert [abs(r.delta) for r in rows] == sorted((abs(r.delta) for r in rows), reverse=True)


def test_intact_score_and_deltas_are_consistent() -> None:
    """The intact row is the network's own score; each delta is its fitness minus that."""
    s = setting()
    intact, rows = study(avoider(), s)
    assert intact == score(avoider(), s)
    for r in rows:
        assert r.delta == pytest.approx(r.fitness - intact.fitness)


def test_processes_do_not_change_the_numbers() -> None:
    """--jobs 2 gives the same table as one process."""
    s = setting(episodes=1, steps=40)
    assert study(avoider(), s, jobs=2) == study(avoider(), s, jobs=1)


def test_only_some_synapses_and_an_absent_one_is_an_error() -> None:
    """--synapse limits the study; a synapse the network does not have is a clear error."""
    _, rows = study(avoider(), setting(1, 30), only=[(8, 8)])
    assert sorted(r.lesion for r in rows) == ["8->8 x0", "8->8 x0.5", "8->8 x1.5"]
    with pytest.raises(Ens3Error, match="synapse 1->9 does not exist"):
        study(avoider(), setting(1, 30), only=[(1, 9)])


def test_wrong_task_for_the_network_is_refused() -> None:
    """An obstacle network (8 inputs) in a phototaxis study is refused before any episode."""
    s = Setting(load_world("simple"), RobotConfig(), TaskConfig(kind="phototaxis", steps=10),
                [1])
    with pytest.raises(Ens3Error, match="8 inputs"):
        study(avoider(), s)
