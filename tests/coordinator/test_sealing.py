"""Sealed suites (ens3/common/sealing.py, checked when a run is prepared): no training stage and
no validation world may be a sealed suite's world — matched by geometry, so a copy under
another name, with its keys reordered, is refused too, in one line naming both."""

from __future__ import annotations

from pathlib import Path

import pytest

from ens3.common.campaign import load_campaign
from ens3.common.errors import Ens3Error
from ens3.coordinator.campaign import read_cells
from ens3.coordinator.runner import prepare
from tests.common.test_suite import ROOM, SAME, SUITE

EXPERIMENT = """name = "x"
generations = 2
[task]
kind = "phototaxis"
steps = 20
[[stages]]
world = "{stage}"
"""


def _tree(tmp_path: Path, *, sealed: bool = True, folder: str = "suites") -> Path:
    """A sealed (or not) suite in ``folder`` beside where experiments go, its world inside."""
    (tmp_path / folder / "w").mkdir(parents=True)
    (tmp_path / folder / "w" / "room.toml").write_text(ROOM)
    (tmp_path / folder / "test.toml").write_text(("sealed = true\n" if sealed else "") + SUITE)
    (tmp_path / "worlds").mkdir()
    (tmp_path / "worlds" / "copy.toml").write_text(SAME)  # the room, renamed and reordered
    (tmp_path / "worlds" / "other.toml").write_text(ROOM.replace("[150, 600]", "[151, 600]"))
    return tmp_path


def _experiment(base: Path, stage: str, extra: str = "") -> Path:
    path = base / "exp.toml"
    path.write_text(extra + EXPERIMENT.format(stage=stage))
    return path


def test_a_stage_reusing_a_sealed_world_under_another_name_is_refused(tmp_path: Path) -> None:
    """The suite under suites/ beside the experiment is found by itself; the stage's world is
    a renamed, reordered copy of its world; the error names the stage, the world and the suite."""
    base = _tree(tmp_path)
    with pytest.raises(Ens3Error) as err:
        prepare(_experiment(base, "worlds/copy.toml"))
    message = str(err.value)
    assert message.startswith("stages.0 (worlds/copy.toml): world 'a quite different name' is "
                              "sealed world w/room.toml of suite ")
    assert str(base / "suites" / "test.toml") in message and "\n" not in message


def test_a_world_of_another_geometry_or_an_unsealed_suite_is_allowed(tmp_path: Path) -> None:
    """A cylinder moved by a millimetre is another world; an unsealed suite seals nothing."""
    assert prepare(_experiment(_tree(tmp_path / "a"), "worlds/other.toml")).stage_worlds
    assert prepare(_experiment(_tree(tmp_path / "b", sealed=False), "worlds/copy.toml")).stage_worlds


def test_the_sealed_list_names_suites_elsewhere_and_validation_worlds_are_checked(
        tmp_path: Path) -> None:
    """A suite outside suites/ seals the worlds of the experiment that lists it in ``sealed``;
    a ``[champion]`` validation world is checked like a stage."""
    base = _tree(tmp_path, folder="tests_only")
    assert prepare(_experiment(base, "worlds/copy.toml")).stage_worlds  # not listed: not seen
    listed = 'sealed = ["tests_only/test.toml"]\n'
    with pytest.raises(Ens3Error, match=r"^stages\.0 \(worlds/copy\.toml\): world"):
        prepare(_experiment(base, "worlds/copy.toml", listed))
    champion = '[champion]\nworlds = ["worlds/other.toml", "worlds/copy.toml"]\n'
    path = _experiment(base, "worlds/other.toml", listed)
    path.write_text(path.read_text() + champion)
    with pytest.raises(Ens3Error, match=r"^champion\.worlds\.1 \(worlds/copy\.toml\): world"):
        prepare(path)


def test_a_campaigns_sealed_list_guards_every_arm(tmp_path: Path) -> None:
    """``sealed`` in a campaign file is relative to it and applies to each arm."""
    base = _tree(tmp_path, folder="tests_only")
    _experiment(base, "worlds/copy.toml")
    campaign = base / "c.toml"
    campaign.write_text('name = "c"\nseeds = 1\nsealed = ["tests_only/test.toml"]\n'
                        '[[arms]]\nname = "a"\nexperiment = "exp.toml"\n')
    with pytest.raises(Ens3Error, match=r"^arm a: stages\.0 \(worlds/copy\.toml\): world"):
        read_cells(campaign, load_campaign(campaign))


def test_the_shipped_experiments_use_no_sealed_world() -> None:
    """experiments/suites/phototaxis.toml is sealed; the shipped experiments beside it prepare."""
    root = Path(__file__).resolve().parents[2] / "experiments"
    for name in ("phototaxis.toml", "obstacle_avoidance.toml"):
        assert prepare(root / name).stage_worlds
