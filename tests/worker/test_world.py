"""World files: the built-ins, the loader's errors, round-trips and start sampling."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from ens3.common.errors import Ens3Error
from ens3.common.world import START_CLEARANCE, World, builtin_worlds, load_world, parse_world

BUILTINS = ["calibration", "challenging", "light_obstacles", "light_open", "open_arena", "simple"]


def _write(tmp_path: Path, text: str) -> str:
    p = tmp_path / "w.toml"
    p.write_text(text)
    return str(p)


def test_builtins_are_listed_and_load() -> None:
    """Every shipped world is listed by name and loads without error."""
    assert builtin_worlds() == BUILTINS
    for name in BUILTINS:
        assert load_world(name).name == name


@pytest.mark.parametrize("name", BUILTINS)
def test_model_dump_round_trips(name: str) -> None:
    """A world sent as model_dump() in a job message validates back to the same world."""
    world = load_world(name)
    data = world.model_dump()
    assert World.model_validate(data) == world
    if world.walls:
        assert set(data["walls"][0]) == {"from", "to"}  # the file's own keys


def test_load_by_path(tmp_path: Path) -> None:
    """A path to a TOML file loads as a world."""
    path = _write(tmp_path, 'name = "t"\narena = {width = 300, height = 200}\n'
                            "starts = [{pose = [150, 100, 90]}]\n")
    world = load_world(path)
    assert (world.arena.width, world.arena.height) == (300, 200)


def test_unknown_name_lists_builtins() -> None:
    """An unknown world name is an Ens3Error naming it and listing the built-ins."""
    with pytest.raises(Ens3Error, match=r"unknown world 'nowhere'.*challenging, .*simple"):
        load_world("nowhere")


def test_missing_file_is_named(tmp_path: Path) -> None:
    """A path that does not exist is reported with the path."""
    with pytest.raises(Ens3Error, match=r"missing\.toml: cannot read"):
        load_world(str(tmp_path / "missing.toml"))


def test_bad_toml_is_reported(tmp_path: Path) -> None:
    """Broken TOML names the file and says it is not valid TOML."""
    with pytest.raises(Ens3Error, match=r"w\.toml: not valid TOML"):
        load_world(_write(tmp_path, "name = \n"))


@pytest.mark.parametrize(
    ("body", "pattern"),
    [
        ("walls = [{from = [0, 0], to = [10, 10], thick = 3}]", r"walls\.0\.thick: Extra inputs"),
        ("boxes = [{center = [50, 50], size = [0, 10]}]", r"boxes\.0: .*size"),
        ("cylinders = [{center = [390, 100], radius = 30}]", r"cylinders\.0: .*outside"),
        ("lights = [{position = [500, 10]}]", r"lights\.0\.position: .*outside"),
        ("walls = [{from = [5, 5], to = [5, 5]}]", r"walls\.0: .*same point"),
        ("lights = [{position = [50, 50], path = {waypoints = [[450, 50]], speed = 10}}]",
         r"lights\.0\.path\.waypoints\.0: .*outside"),
        ("lights = [{position = [50, 50], path = {waypoints = [[50, 50]], speed = 10}}]",
         r"lights\.0: .*would not move"),
        ("lights = [{position = [50, 50], path = {waypoints = [[60, 50]], speed = 0}}]",
         r"lights\.0\.path\.speed: .*greater than 0"),
        ("lights = [{position = [50, 50], path = {waypoints = [], speed = 5}}]",
         r"lights\.0\.path\.waypoints: .*at least 1"),
    ],
)
def test_field_errors_name_the_field(tmp_path: Path, body: str, pattern: str) -> None:
    """Each bad item is reported as file: field: problem."""
    text = f'name = "t"\narena = {{width = 400, height = 200}}\n{body}\n' \
           "starts = [{pose = [300, 100, 0]}]\n"
    with pytest.raises(Ens3Error, match=r"w\.toml: " + pattern):
        load_world(_write(tmp_path, text))


def test_start_overlapping_an_obstacle_is_rejected() -> None:
    """A start pose too close to an obstacle names the start and the obstacle."""
    data = {"name": "t", "arena": {"width": 400, "height": 400},
            "boxes": [{"center": [200, 200], "size": [100, 100]}],
            "starts": [{"pose": [100, 100, 0]}, {"pose": [200, 180, 0]}]}
    with pytest.raises(Ens3Error, match=r"starts\.1: start \(200, 180\) is 0 mm from boxes\.0"):
        parse_world(data, "t.toml")


def test_start_near_arena_wall_is_rejected() -> None:
    """A start closer than the clearance to the arena wall is rejected."""
    data = {"name": "t", "arena": {"width": 400, "height": 400}, "starts": [{"pose": [20, 200, 0]}]}
    with pytest.raises(Ens3Error, match="arena wall"):
        parse_world(data)


def test_exactly_one_kind_of_start() -> None:
    """A world needs starts or a start_region, not both and not neither."""
    base = {"name": "t", "arena": {"width": 400, "height": 400}}
    with pytest.raises(Ens3Error, match="exactly one of starts"):
        parse_world(base)
    both = {**base, "starts": [{"pose": [200, 200, 0]}],
            "start_region": {"x": [100, 300], "y": [100, 300]}}
    with pytest.raises(Ens3Error, match="exactly one of starts"):
        parse_world(both)


def test_blocked_start_region_is_rejected() -> None:
    """A start region wholly covered by an obstacle cannot give a start."""
    data = {"name": "t", "arena": {"width": 400, "height": 400},
            "boxes": [{"center": [200, 200], "size": [200, 200]}],
            "start_region": {"x": [150, 250], "y": [150, 250]}}
    with pytest.raises(Ens3Error, match="start_region: no position"):
        parse_world(data)


def test_sample_start_is_free_and_in_region() -> None:
    """Sampled starts lie in the region, clear of obstacles, with theta in radians."""
    world = load_world("challenging")
    rng = np.random.default_rng(3)
    region = world.start_region
    assert region is not None
    for _ in range(200):
        x, y, theta = world.sample_start(rng)
        assert region.x[0] <= x <= region.x[1] and region.y[0] <= y <= region.y[1]
        assert world.clearance(x, y)[0] >= START_CLEARANCE
        assert -math.pi <= theta <= math.pi


def test_sample_start_is_deterministic() -> None:
    """The same generator seed gives the same start; a pose list gives one of its poses."""
    world = load_world("simple")
    a = world.sample_start(np.random.default_rng(11))
    assert a == world.sample_start(np.random.default_rng(11))
    assert a != world.sample_start(np.random.default_rng(12))
    listed = parse_world({"name": "t", "arena": {"width": 400, "height": 400},
                          "starts": [{"pose": [100, 100, 90]}, {"pose": [300, 300, -90]}]})
    got = {listed.sample_start(np.random.default_rng(s)) for s in range(20)}
    assert got == {(100.0, 100.0, math.pi / 2), (300.0, 300.0, -math.pi / 2)}


def test_box_corners_turn_counter_clockwise() -> None:
    """A box turned 90 degrees swaps its extent in x and y."""
    world = parse_world({"name": "t", "arena": {"width": 400, "height": 400},
                         "boxes": [{"center": [200, 200], "size": [100, 20], "angle": 90}],
                         "starts": [{"pose": [60, 60, 0]}]})
    xs, ys = zip(*world.boxes[0].corners(), strict=True)
    assert max(xs) - min(xs) == pytest.approx(20)
    assert max(ys) - min(ys) == pytest.approx(100)


def test_start_region_can_keep_starts_in_the_dark() -> None:
    """min_lamp_distance: every drawn start is at least that far from every lamp; 0 (the
    default) draws exactly as before."""
    import numpy as np

    from ens3.common.world import World

    base = {"name": "d", "arena": {"width": 1000, "height": 1000},
            "lights": [{"position": [300, 300]}, {"position": [700, 700]}]}
    dark = World.model_validate({**base, "start_region": {"x": [50, 950], "y": [50, 950],
                                                          "min_lamp_distance": 350}})
    rng = np.random.default_rng(1)
    for _ in range(200):
        x, y, _ = dark.sample_start(rng)
        assert min(np.hypot(x - 300, y - 300), np.hypot(x - 700, y - 700)) >= 350
    anywhere = World.model_validate({**base, "start_region": {"x": [50, 950], "y": [50, 950]}})
    zero = World.model_validate({**base, "start_region": {"x": [50, 950], "y": [50, 950],
                                                          "min_lamp_distance": 0}})
    assert [anywhere.sample_start(np.random.default_rng(k)) for k in range(5)] == \
        [zero.sample_start(np.random.default_rng(k)) for k in range(5)]


def test_a_lamp_path_worked_by_hand() -> None:
    """A lamp at (0, 0) with waypoints (100, 0), (100, 100) at 10 mm/s goes round the closed
    loop (0,0) → (100,0) → (100,100) → (0,0), 341.4 mm a lap: at 5 s (50, 0), at 15 s (100, 50),
    at 30 s 100 − 70.7 mm back along the diagonal, and round again after a lap."""
    from ens3.common.world import Light

    lamp = Light.model_validate({"position": [0, 0],
                                 "path": {"waypoints": [[100, 0], [100, 100]], "speed": 10}})
    assert lamp.position_at(0) == (0.0, 0.0) and lamp.position_at(5) == (50.0, 0.0)
    assert lamp.position_at(15) == (100.0, 50.0)
    x, y = lamp.position_at(30)
    assert x == pytest.approx(100 - 100 / 2**0.5) and x == y
    lap = (200 + 100 * 2**0.5) / 10
    assert lamp.position_at(lap + 5) == pytest.approx((50.0, 0.0))
    assert Light.model_validate({"position": [3, 4]}).position_at(99) == (3, 4)


# --- lamps drawn per episode (a region) -------------------------------------------------------

REGIONAL = {
    "name": "regional", "arena": {"width": 1200, "height": 1200},
    "walls": [{"from": [200, 600], "to": [1000, 600]}],
    "lights": [{"position": [600, 900], "region": {"x": [150, 1050], "y": [150, 1050]}},
               {"position": [100, 100]}],
    "start_region": {"x": [80, 1120], "y": [80, 1120], "min_lamp_distance": 350},
}


def test_a_region_lamp_is_drawn_per_episode_in_the_clear() -> None:
    """``for_episode(seed)``: the same seed puts the lamp at the same place, other seeds
    elsewhere; always inside the region and ≥ clearance from every wall; a still lamp stays."""
    world = parse_world(REGIONAL)
    drawn = [world.for_episode(seed).lights for seed in range(200)]
    assert world.for_episode(7) == world.for_episode(7)
    firsts = {lights[0].position for lights in drawn}
    assert len(firsts) == 200
    for lights in drawn:
        (x, y), still = lights[0].position, lights[1]
        assert 150 <= x <= 1050 and 150 <= y <= 1050
        assert world.clearance(x, y)[0] >= 100.0
        assert lights[0].region is None and still.position == (100, 100)
    above = sum(lights[0].position[1] > 600 for lights in drawn)
    assert 60 < above < 140  # both sides of the wall: uniform over the free region


def test_a_world_without_regions_is_its_own_episode_world() -> None:
    """``for_episode`` of a world whose lamps all stand still is that world (nothing drawn)."""
    world = load_world("light_obstacles")
    assert world.for_episode(3) is world and not world.drawn_lamps


@pytest.mark.parametrize(("change", "pattern"), [
    ({"position": [1100, 1100]}, "lies outside its region"),
    ({"path": {"waypoints": [[300, 300]], "speed": 10}}, "a path or a region, not both"),
    ({"region": {"x": [150, 1300], "y": [150, 1050]}}, r"lights\.0\.region: \(1300"),
    ({"region": {"x": [1050, 150], "y": [150, 1050]}}, "lower bound 1050"),
    ({"position": [600, 605], "region": {"x": [580, 620], "y": [590, 610], "clearance": 100}},
     r"lights\.0\.region: no position in it is 100 mm clear"),
])
def test_bad_lamp_regions_are_refused_by_name(change: dict, pattern: str) -> None:
    """A region lamp must stand in its region, not also move, fit the arena, and have room."""
    data = {**REGIONAL, "lights": [{**REGIONAL["lights"][0], **change}]}  # type: ignore[dict-item]
    with pytest.raises(Ens3Error, match=pattern):
        parse_world(data, "w.toml")
