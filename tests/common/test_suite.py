"""Suite files (ens3/common/suite.py): what a file may say, one-line errors for what it may not,
and the geometry hash that matches a world whatever its name or layout."""

from __future__ import annotations

from pathlib import Path

import pytest

from ens3.common.errors import Ens3Error
from ens3.common.suite import Follow, ReachAndStay, Survive, geometry_hash, load_suite, suite_hash
from ens3.common.world import load_world

ROOM = """name = "room"
arena = { width = 1000, height = 800 }
walls = [ { from = [300, 0], to = [300, 400] } ]
boxes = [ { center = [700, 500], size = [100, 60], angle = 30 } ]
cylinders = [ { center = [150, 600], radius = 40 }, { center = [800, 150], radius = 30 } ]
lights = [ { position = [850, 650] } ]
start_region = { x = [60, 250], y = [60, 300], min_lamp_distance = 300 }
"""
# the same room: another name, keys in another order, lists reordered, integers as floats
SAME = """start_region = { min_lamp_distance = 300.0, y = [60, 300], x = [60.0, 250] }
lights = [ { position = [850.0, 650] } ]
cylinders = [ { radius = 40, center = [150, 600] }, { center = [800, 150], radius = 30.0 } ]
boxes = [ { angle = 30, size = [100, 60], center = [700, 500] } ]
name = "a quite different name"
walls = [ { to = [300, 400], from = [300, 0] } ]
arena = { height = 800, width = 1000.0 }
"""
SUITE = """name = "s"
worlds = ["w/room.toml"]
episodes = 5
steps = 100
seed = 9
bar = 0.6
[criterion]
kind = "reach_and_stay"
deadline_s = 5
"""


def _write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def test_geometry_hash_ignores_name_layout_and_order(tmp_path: Path) -> None:
    """A copied world, renamed, with keys and shapes reordered and 1000 written 1000.0, hashes
    the same; moving one cylinder by a millimetre does not."""
    a = load_world(str(_write(tmp_path, "a.toml", ROOM)))
    b = load_world(str(_write(tmp_path, "b.toml", SAME)))
    moved = load_world(str(_write(tmp_path, "c.toml", ROOM.replace("[150, 600]", "[151, 600]"))))
    assert geometry_hash(a) == geometry_hash(b)
    assert geometry_hash(a) != geometry_hash(moved)


def test_a_suite_file_reads_with_its_worlds_beside_it(tmp_path: Path) -> None:
    """Worlds are relative to the suite file; the criterion is told by its kind; the suite's
    hash is its test, not its name."""
    _write(tmp_path, "w/room.toml", ROOM)
    suite = load_suite(_write(tmp_path, "s.toml", SUITE))
    assert isinstance(suite.criterion, ReachAndStay) and suite.criterion.deadline_s == 5
    assert suite.criterion.radius_mm == 100 and suite.criterion.facing_deg == 45
    assert [w.name for w in suite.load_worlds()] == ["room"]
    renamed = load_suite(_write(tmp_path, "t.toml", SUITE.replace('name = "s"', 'name = "t"')))
    assert suite_hash(renamed) == suite_hash(suite)
    assert suite_hash(load_suite(_write(tmp_path, "u.toml", SUITE.replace("deadline_s = 5",
                                                                         "deadline_s = 6")))) \
        != suite_hash(suite)


def test_survive_and_follow_criteria_parse(tmp_path: Path) -> None:
    """One class per criterion: survive needs nothing, follow needs a bar."""
    _write(tmp_path, "w/room.toml", ROOM)
    text = SUITE.split("[criterion]")[0]
    survive = load_suite(_write(tmp_path, "a.toml", text + '[criterion]\nkind = "survive"\n'))
    follow = load_suite(_write(tmp_path, "b.toml", text + '[criterion]\nkind = "follow"\nbar = 0.6\n'))
    assert isinstance(survive.criterion, Survive)
    assert isinstance(follow.criterion, Follow) and follow.criterion.deadline_s is None


@pytest.mark.parametrize(("change", "message"), [
    (("deadline_s = 5", ""), "criterion.reach_and_stay.deadline_s: Field required"),
    (('kind = "reach_and_stay"', 'kind = "dance"'), "criterion: Input tag 'dance'"),
    (("bar = 0.6", "bar = 1.5"), "bar: Input should be less than or equal to 1"),
    (("episodes = 5", "episodes = 0"), "episodes: Input should be greater than or equal to 1"),
    (('worlds = ["w/room.toml"]', 'worlds = ["w/none.toml"]'), "worlds: w/none.toml:"),
    (('worlds = ["w/room.toml"]', 'worlds = ["w/dark.toml"]'),
     "worlds: w/dark.toml has no lamp; criterion reach_and_stay needs one"),
    (("seed = 9", "seed = 9\npaths = []"), "paths: not a field of a suite file"),
    (("seed = 9", "seed = 9\ncolour = 1"), "colour: Extra inputs are not permitted"),
])
def test_a_bad_suite_file_is_one_line_naming_the_field(
        tmp_path: Path, change: tuple[str, str], message: str) -> None:
    """Every problem of a suite file is an Ens3Error naming the file and what is wrong."""
    _write(tmp_path, "w/room.toml", ROOM)
    _write(tmp_path, "w/dark.toml", ROOM.replace("lights = [ { position = [850, 650] } ]\n", "")
           .replace(", min_lamp_distance = 300", ""))
    path = _write(tmp_path, "s.toml", SUITE.replace(*change))
    with pytest.raises(Ens3Error) as err:
        load_suite(path)
    assert str(err.value).startswith(f"{path}: ") and message in str(err.value)
    assert "\n" not in str(err.value)
