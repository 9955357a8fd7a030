"""The generator of random phototaxis selection worlds (experiments/phototaxis_worlds.py,
docs/phototaxis.md, fourth round of issue 19)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ens3.common.world import load_world, parse_world

from .scripts import load_script

gen = load_script("phototaxis_worlds")

N = 32


@pytest.fixture(scope="module")
def worlds() -> list:
    return gen.generated_worlds(1000, N)


def test_every_generated_world_loads_and_fits_the_size_rule(worlds) -> None:
    """Every world validates (the world model of docs/worlds.md), its arena is 1.0–1.6 m a side,
    and it has one or two lamps and 1–4 boxes and cylinders."""
    assert len(worlds) == N
    for _kind, w in worlds:
        assert 1000 <= w.arena.width <= 1600 and 1000 <= w.arena.height <= 1600
        assert 1 <= len(w.lights) <= 2
        assert 1 <= len(w.boxes) + len(w.cylinders) <= 4


def test_the_same_seed_gives_the_same_worlds_and_another_seed_others(worlds) -> None:
    """Generation is reproducible from the generator seed alone; a different seed differs."""
    again = gen.generated_worlds(1000, N)
    assert [w.model_dump() for _, w in again] == [w.model_dump() for _, w in worlds]
    other = gen.generated_worlds(1001, N)
    assert [w.model_dump() for _, w in other] != [w.model_dump() for _, w in worlds]


def test_every_start_is_free_and_in_the_dark(worlds) -> None:
    """Each world's start region has min_lamp_distance 350 mm, and starts drawn from it are
    ≥ 350 mm from every lamp and clear of every obstacle (40 mm)."""
    rng = np.random.default_rng(5)
    for _kind, w in worlds:
        assert w.start_region is not None and w.start_region.min_lamp_distance == 350
        for _ in range(10):
            x, y, _theta = w.sample_start(rng)
            assert all(math.hypot(x - lx, y - ly) >= 350 for lx, ly in (p.position for p in w.lights))
            assert w.clearance(x, y)[0] >= 40


def test_kinds_mid_floor_near_wall_screen_and_moving_lamps_all_occur(worlds) -> None:
    """Mid-floor worlds have a lamp ≥ 400 mm from every wall, wall worlds one ≤ 250 mm from a
    wall, screen worlds one 400–700 mm wall with the lamp on the other side from every start,
    moving worlds a lamp path at 10–20 mm/s; each kind occurs."""
    seen = set()
    for kind, w in worlds:
        seen.add(kind)
        (x, y), width, height = w.lights[0].position, w.arena.width, w.arena.height
        near = min(x, y, width - x, height - y)
        if kind == "mid":
            assert near >= 400
        elif kind == "wall":
            assert near <= 250
        elif kind == "screen":
            (wall,) = w.walls
            assert 400 <= math.dist(wall.start, wall.end) <= 700
            region = w.start_region
            vertical = wall.start[0] == wall.end[0]
            line, lamp = (wall.start[0], x) if vertical else (wall.start[1], y)
            lo, hi = region.x if vertical else region.y
            assert (hi < line < lamp) or (lamp < line < lo)
        else:
            assert kind == "moving"
            assert w.lights[0].path is not None and 10 <= w.lights[0].path.speed <= 20
    assert seen == {"mid", "wall", "screen", "moving"}


def test_toml_text_round_trips(tmp_path, worlds) -> None:
    """to_toml writes a file load_world reads back as the same world."""
    for _kind, w in worlds[:8]:
        path = tmp_path / f"{w.name}.toml"
        path.write_text(gen.to_toml(w.model_dump(exclude_defaults=True)))
        assert load_world(str(path)) == parse_world(w.model_dump(), w.name)


def test_centre_worlds_put_the_lamp_far_from_every_wall() -> None:
    """Asked for the centre kind, the generator puts the first lamp ≥ 550 mm from every wall of
    an arena ≥ 1.2 m a side, starts still in the dark."""
    for kind, w in gen.generated_worlds(1001, 8, ("centre",)):
        (x, y), width, height = w.lights[0].position, w.arena.width, w.arena.height
        assert kind == "centre" and min(width, height) >= 1200
        assert min(x, y, width - x, height - y) >= 550
        assert w.start_region is not None and w.start_region.min_lamp_distance == 350


def _side(p: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    """Which side of the line a→b the point p is on (the sign of the cross product)."""
    return (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])


def test_bay_worlds_hide_the_lamp_behind_a_wall_jutting_from_an_arena_wall() -> None:
    """Asked for the bay kind, the generator puts one wall from an arena wall across 45–70 % of
    the floor, the lamp 150–300 mm behind it and within its length, and every start (all four
    corners of the start region) on the other side of it: the robot must go round its free end."""
    for kind, w in gen.generated_worlds(1100, 16, ("bay",)):
        (wall,) = w.walls
        a, b, lamp = wall.start, wall.end, w.lights[0].position
        vertical = a[0] == b[0]
        span = w.arena.height if vertical else w.arena.width
        root = a[1] if vertical else a[0]
        assert kind == "bay" and root in (0.0, span)  # it leaves an arena wall
        assert 0.45 * span - 0.1 <= math.dist(a, b) <= 0.7 * span + 0.1
        across = abs(lamp[0] - a[0]) if vertical else abs(lamp[1] - a[1])
        along = abs(lamp[1] - root) if vertical else abs(lamp[0] - root)
        assert 150 - 0.1 <= across <= 300 + 0.1 and along < math.dist(a, b)
        region = w.start_region
        assert region is not None and region.min_lamp_distance == 350
        corners = [(x, y) for x in region.x for y in region.y]
        assert all(_side(c, a, b) * _side(lamp, a, b) < 0 for c in corners)


def test_pursuit_worlds_send_the_lamp_round_a_rectangle() -> None:
    """Asked for the pursuit kind, the generator sends the one lamp round a rectangle with sides
    of 400–700 mm, ≥ 200 mm from every wall, at 12–22 mm/s; both ways round occur."""
    turns = set()
    for kind, w in gen.generated_worlds(1002, 16, ("pursuit",)):
        (lamp,) = w.lights
        assert kind == "pursuit" and lamp.path is not None and 12 <= lamp.path.speed <= 22
        corners = [tuple(lamp.position), *(tuple(q) for q in lamp.path.waypoints)]
        assert len(corners) == 4
        legs = list(zip(corners, corners[1:] + corners[:1], strict=True))
        for p, q in legs:  # axis-parallel sides, opposite sides equal
            assert (p[0] == q[0]) != (p[1] == q[1]) and 400 - 0.1 <= math.dist(p, q) <= 700 + 0.1
        assert math.isclose(math.dist(*legs[0]), math.dist(*legs[2]), abs_tol=0.2)
        xs, ys = [c[0] for c in corners], [c[1] for c in corners]
        assert min(xs) >= 200 and min(ys) >= 200
        assert max(xs) <= w.arena.width - 200 + 0.1 and max(ys) <= w.arena.height - 200 + 0.1
        (a, b), (_, c) = legs[0], legs[1]
        turns.add(np.sign(_side(c, a, b)))
    assert turns == {-1.0, 1.0}
