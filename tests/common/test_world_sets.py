"""World sets (many worlds in one TOML file, named as FILE#NAME) and the room generator that
writes them (``ens3 world generate``, ens3/common/rooms.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from ens3.common.errors import Ens3Error
from ens3.common.rooms import generated_worlds, world_set_toml
from ens3.common.world import load_world, resolve_world_ref, split_member, world_set
from tests.ens3cli import ens3, ens3_error

ROOMS = Path("experiments/worlds/rooms.toml")
ROOM_KINDS = ("mid", "screen", "centre", "wall", "moving", "screen", "mid", "centre")


def test_the_shipped_rooms_are_the_generators_draw() -> None:
    """experiments/worlds/rooms.toml holds exactly generated_worlds(3000, 75, the recipe's kind
    cycle), world for world, so the command in its header remakes the file."""
    drawn = [w for _kind, w in generated_worlds(3000, 75, ROOM_KINDS)]
    assert world_set(ROOMS) == drawn


def test_a_member_is_loaded_by_name_and_a_missing_one_is_refused() -> None:
    """FILE#NAME gives that world of the set; a name the set lacks is one error naming it."""
    world = load_world(f"{ROOMS}#gen3000_07_centre")
    assert world.name == "gen3000_07_centre"
    with pytest.raises(Ens3Error, match="no world named 'nope'"):
        load_world(f"{ROOMS}#nope")


def test_a_set_round_trips_and_refuses_twice_named_worlds(tmp_path: Path) -> None:
    """world_set_toml writes what world_set reads back equal; a set naming a world twice, or
    holding anything beside [[worlds]], is refused in one line."""
    worlds = [w for _kind, w in generated_worlds(7, 3)]
    path = tmp_path / "set.toml"
    path.write_text(world_set_toml(worlds, "three rooms"))
    assert world_set(path) == worlds
    twice = world_set_toml([worlds[0], worlds[0]])
    path.write_text(twice)
    with pytest.raises(Ens3Error, match="given twice"):
        world_set(path)
    path.write_text('name = "x"\n')
    with pytest.raises(Ens3Error, match="one non-empty \\[\\[worlds\\]\\] array"):
        world_set(path)


def test_references_resolve_relative_to_the_experiment(tmp_path: Path) -> None:
    """A stage's FILE#NAME is made relative to the experiment's folder, a built-in name is left
    alone, and a file whose own name holds '#' is a file, not a member."""
    (tmp_path / "set.toml").write_text(world_set_toml([w for _k, w in generated_worlds(1, 1)]))
    assert resolve_world_ref("set.toml#gen1_00_mid", tmp_path) == f"{tmp_path}/set.toml#gen1_00_mid"
    assert resolve_world_ref("simple", tmp_path) == "simple"
    odd = tmp_path / "a#b.toml"
    odd.write_text("")
    assert split_member(str(odd)) == (str(odd), None)


def test_world_generate_writes_a_set_and_refuses_a_bad_kind(tmp_path: Path) -> None:
    """`ens3 world generate` writes a world set the seed determines; an unknown kind is one
    line naming it, before any file is written."""
    out = tmp_path / "rooms.toml"
    assert ens3("world", "generate", "--seed", "5", "-n", "4", "-o", out).returncode == 0
    assert world_set(out) == [w for _k, w in generated_worlds(5, 4)]
    bad = tmp_path / "bad.toml"
    assert "nope is not one of mid" in ens3_error("world", "generate", "--kinds", "mid,nope", "-o", bad)
    assert not bad.exists()
