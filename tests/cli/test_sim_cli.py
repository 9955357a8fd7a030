"""`ens3 evaluate`, `replay`, `worlds`, `world show`: output, determinism, and one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ens3.common.errors import Ens3Error
from tests.ens3cli import ens3_error
from tests.ens3cli import ens3_ok as ens3

NET = "experiments/braitenberg.json"
ROOT = Path(__file__).resolve().parents[2]


def test_evaluate_json_is_deterministic() -> None:
    """--json prints one object with per-episode results; the same --seed repeats it exactly."""
    args = ("evaluate", NET, "--world", "simple", "--episodes", "3", "--seed", "4",
            "--steps", "150", "--json")
    first = json.loads(ens3(*args))
    assert first == json.loads(ens3(*args))
    assert len(first["episodes"]) == 3
    assert set(first["episodes"][0]) == {"fitness", "steps", "bumped", "start"}
    mean = sum(e["fitness"] for e in first["episodes"]) / 3
    assert first["mean_fitness"] == pytest.approx(mean)
    other = json.loads(ens3(*args[:-3], "--seed", "5", "--steps", "150", "--json"))
    assert other["episodes"][0]["start"] != first["episodes"][0]["start"]


def test_evaluate_table_and_start() -> None:
    """The table lists each episode; --start puts the robot where it is told."""
    out = ens3("evaluate", NET, "--world", "open_arena", "--start", "400,400,90",
               "--steps", "20", "--episodes", "2")
    assert "400, 400, 90" in out and "mean" in out and "fitness" in out


def test_replay_writes_png_and_trace(tmp_path: Path) -> None:
    """replay draws the episode and writes the trace CSV; it is episode k of evaluate --seed S."""
    png, csv = tmp_path / "r.png", tmp_path / "r.csv"
    out = ens3("replay", NET, "--world", "simple", "--seed", "2", "--episode", "1",
               "--steps", "120", "-o", str(png), "--trace", str(csv))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert csv.read_text().startswith("step,x,y,theta_rad")
    ev = json.loads(ens3("evaluate", NET, "--world", "simple", "--seed", "2", "--episodes", "2",
                         "--steps", "120", "--json"))
    assert f"fitness {ev['episodes'][1]['fitness']:.2f}" in out


def test_worlds_and_world_show(tmp_path: Path) -> None:
    """worlds lists every built-in; world show draws one."""
    out = ens3("worlds")
    for name in ("open_arena", "simple", "challenging", "light_open", "light_obstacles"):
        assert name in out
    png = tmp_path / "w.png"
    ens3("world", "show", "challenging", "-o", str(png))
    assert png.stat().st_size > 10_000


def test_world_file_error_is_one_line(tmp_path: Path) -> None:
    """A bad world file: exit 2, one line naming the file, the field and the problem."""
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "b"\narena = {width = 500, height = 500}\n'
                   "boxes = [{center = [250, 250], size = [100, -1]}]\n"
                   "starts = [{pose = [100, 100, 0]}]\n")
    line = ens3_error("evaluate", NET, "--world", str(bad), process=True)
    assert "bad.toml: boxes.0" in line and "size" in line


def test_cli_errors_are_one_line(tmp_path: Path) -> None:
    """Unknown world, input-count mismatch, bad flags, missing network: one clear line each."""
    assert "unknown world 'nowhere'" in ens3_error("evaluate", NET, "--world", "nowhere")
    assert "8 inputs but the phototaxis task gives 16" in ens3_error(
        "evaluate", NET, "--world", "light_open", "--task", "phototaxis")
    assert "--task: 'dance' is not one of" in ens3_error(
        "evaluate", NET, "--world", "simple", "--task", "dance")
    assert "--start: expected X,Y,THETA_DEG" in ens3_error(
        "replay", NET, "--world", "simple", "--start", "1,2", "-o", str(tmp_path / "x.png"))
    assert "start (10, 10) is 10 mm from the arena wall" in ens3_error(
        "evaluate", NET, "--world", "simple", "--start", "10,10,0")
    assert "missing.json: cannot read" in ens3_error(
        "evaluate", str(tmp_path / "missing.json"), "--world", "simple")
    assert "cannot write" in ens3_error(
        "world", "show", "simple", "-o", str(tmp_path / "no" / "such" / "dir.png"))


def test_resolve_network_paths_and_databases(tmp_path: Path) -> None:
    """A network argument is a file path; a bare run database asks for :ID."""
    from ens3.coordinator.netref import resolve_network

    assert resolve_network(NET).inputs == 8
    db = tmp_path / "run.sqlite"
    db.write_bytes(b"SQLite format 3\x00" + bytes(100))
    with pytest.raises(Ens3Error, match=r"run\.sqlite: is a run database; name an individual"):
        resolve_network(str(db))


def test_evaluate_json_reports_phototaxis_behaviour(tmp_path: Path) -> None:
    """A phototaxis network's --json episodes carry the behaviour metric (time to a lamp,
    fraction of the episode there, final distance); obstacle episodes do not."""
    net = tmp_path / "still.json"
    net.write_text(json.dumps({"format": "ens3.network/1", "inputs": 16, "outputs": 2,
                               "neurons": [{"id": 16}, {"id": 17}], "synapses": []}))
    out = json.loads(ens3("evaluate", str(net), "--world", "light_open", "--steps", "20",
                          "--json"))
    b = out["episodes"][0]["behaviour"]
    assert set(b) >= {"reached_at_s", "fraction_near", "final_distance_mm", "approach_and_stay"}
    assert b["final_distance_mm"] > 0
    plain = json.loads(ens3("evaluate", NET, "--world", "simple", "--steps", "20", "--json"))
    assert "behaviour" not in plain["episodes"][0]


def test_evaluate_json_reports_following_a_moving_lamp() -> None:
    """`ens3 evaluate --json` in the held-out moving-lamp world: the hand-made lamp seeker,
    started 120 mm behind the lamp, reaches it and follows it along the first side of its square
    (15 mm/s): follow_fraction — the share of steps within 150 mm after the first approach —
    is 1.0; started 650 mm away for only 50 steps it never reaches it and reports null."""
    world = "experiments/worlds/light_heldout_moving.toml"
    out = json.loads(ens3("evaluate", "experiments/phototaxis_reference.json", "--world", world,
                          "--steps", "400", "--start", "230,350,0", "--json"))
    b = out["episodes"][0]["behaviour"]
    assert b["reached_at_s"] is not None and b["follow_fraction"] == 1.0
    assert b["approach_and_stay"] and not b["bumped"]
    still = json.loads(ens3("evaluate", "experiments/phototaxis_reference.json", "--world", world,
                            "--steps", "50", "--start", "1000,1000,0", "--json"))
    assert still["episodes"][0]["behaviour"]["follow_fraction"] is None


def test_evaluate_json_measures_against_the_lamp_each_episode_drew(tmp_path: Path) -> None:
    """In a world whose lamp is drawn per episode, `ens3 evaluate --json`'s behaviour of
    episode k is measured against the lamp episode k ran with (``for_episode`` of its seed),
    and the JSON and the table say where that lamp stood."""
    from ens3 import api
    from ens3.common.robot import RobotConfig
    from ens3.common.seeding import cli_episode_seed
    from ens3.common.world import load_world
    from ens3.worker.behaviour import phototaxis_behaviour

    path = tmp_path / "regional.toml"
    path.write_text('name = "regional"\narena = { width = 700, height = 700 }\n'
                    'lights = [ { position = [350, 350], region = { x = [150, 550], '
                    'y = [150, 550] } } ]\nstart_region = { x = [80, 620], y = [80, 620] }\n')
    net = "experiments/phototaxis_reference.json"
    out = json.loads(ens3("evaluate", net, "--world", str(path), "--episodes", "3", "--seed",
                          "2", "--steps", "400", "--json"))
    world = load_world(str(path))
    finals = set()
    for k, row in enumerate(out["episodes"]):
        episode = api.replay(net, str(path), seed=2, episode=k, steps=400)
        drawn = world.for_episode(cli_episode_seed(2, k))
        expected = phototaxis_behaviour(episode, drawn, RobotConfig(), 400)
        assert row["behaviour"] == pytest.approx(expected)
        assert row["lamps"] == [pytest.approx(list(drawn.lights[0].position), abs=0.05)]
        finals.add(row["behaviour"]["final_distance_mm"])
    assert len(finals) == 3
    table = ens3("evaluate", net, "--world", str(path), "--episodes", "3", "--seed", "2",
                 "--steps", "20")
    lamp = world.for_episode(cli_episode_seed(2, 1)).lights[0].position
    assert "lamps x, y" in table and "{:.0f}, {:.0f}".format(*lamp) in table
