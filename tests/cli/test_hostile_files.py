"""Hostile files given to the CLI: one line `ens3: error: …`, exit 2, at once (no hang, no
traceback, no terabyte allocation)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from ens3.common import limits
from ens3.common.errors import Ens3Error
from ens3.common.network import parse_genome
from ens3.common.world import parse_world
from tests.integration.helpers import TINY


def _net(**fields: object) -> dict:
    return {"format": "ens3.network/1", "inputs": 8, "outputs": 2,
            "neurons": [{"id": 8}, {"id": 9}], **fields}


@pytest.mark.parametrize("name, doc, reason", [
    ("big.json", _net(neurons=[{"id": 8 + i} for i in range(limits.MAX_NEURONS + 1)]),
     f"neurons: {limits.MAX_NEURONS + 1} items"),
    ("inputs.json", _net(inputs=10**9, neurons=[{"id": 10**9}, {"id": 10**9 + 1}]), "inputs"),
    ("deep.json", None, "nested too deeply"),
])
def test_plot_net_refuses_absurd_networks(tmp_path: Path, cli: Any, name: str, doc: object,
                                          reason: str) -> None:
    """Too many neurons, 10^9 inputs (used to hang) and a 100,000-deep document (used to be a
    traceback) are each one line."""
    path = tmp_path / name
    path.write_text("[" * 100_000 + "]" * 100_000 if doc is None else json.dumps(doc))
    out = cli("plot", "net", str(path), "-o", str(tmp_path / "n.png"))
    assert out.returncode == 2 and reason in out.stderr, out.stderr
    assert out.stderr.count("\n") == 1 and not (tmp_path / "n.png").exists()


def test_networks_and_worlds_are_counted_before_they_are_parsed() -> None:
    """1.5 M neurons and 200,000 walls are refused by count, at once (the walls used to hang
    in the geometry checks, the neurons to allocate a 1.5 M × 1.5 M matrix)."""
    neurons = [{"id": 8}] * 1_500_000  # the count is checked before any item is looked at
    with pytest.raises(Ens3Error, match="neurons: 1500000 items"):
        parse_genome(_net(neurons=neurons))
    walls = [{"from": [100, 10], "to": [100, 20]}] * 200_000
    world = {"name": "w", "arena": {"width": 1000, "height": 1000}, "walls": walls,
             "start_region": {"x": [100, 900], "y": [100, 900]}}
    with pytest.raises(Ens3Error, match="200000 walls"):
        parse_world(world)


def test_world_file_over_the_shape_cap_is_one_line(tmp_path: Path, cli: Any) -> None:
    """A world file with more shapes than the cap: one line from the CLI."""
    n = limits.MAX_SHAPES + 1
    walls = "".join(f"[[walls]]\nfrom = [{100 + i * 0.3:.1f}, 10]\nto = [{100 + i * 0.3:.1f}, 20]\n"
                    for i in range(n))
    path = tmp_path / "walls.toml"
    path.write_text('name = "w"\narena = {width = 1000, height = 1000}\n'
                    "start_region = {x = [100, 900], y = [100, 900]}\n" + walls)
    out = cli("world", "show", str(path), "-o", str(tmp_path / "w.png"))
    assert out.returncode == 2 and f"{n} walls" in out.stderr, out.stderr
    assert out.stderr.count("\n") == 1


def test_experiment_with_absurd_episodes_never_starts(tmp_path: Path, cli: Any) -> None:
    """episodes = 10^8 in an experiment file: refused before a DB or a job exists."""
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY.read_text().replace("episodes = 2", "episodes = 100000000"))
    out = cli("run", str(bad), "--inline", "--db", str(tmp_path / "x.sqlite"))
    assert out.returncode == 2 and "task.episodes" in out.stderr, out.stderr
    assert out.stderr.count("\n") == 1
