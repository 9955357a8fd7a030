"""Hostile files given to the CLI: one line `ens3: error: …`, exit 2, at once (no hang, no
traceback, no terabyte allocation)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.integration.helpers import TINY, ens3


def _net(**fields: object) -> dict:
    return {"format": "ens3.network/1", "inputs": 8, "outputs": 2,
            "neurons": [{"id": 8}, {"id": 9}], **fields}


@pytest.mark.parametrize("name, doc, reason", [
    ("huge.json", _net(neurons=[{"id": 8 + i} for i in range(1_500_000)]), "neurons: 1500000"),
    ("inputs.json", _net(inputs=10**9, neurons=[{"id": 10**9}, {"id": 10**9 + 1}]), "inputs"),
    ("deep.json", None, "nested too deeply"),
])
def test_plot_net_refuses_absurd_networks(tmp_path: Path, name: str, doc: object,
                                          reason: str) -> None:
    """1.5 M neurons, 10^9 inputs and a 100,000-deep document are each one line."""
    path = tmp_path / name
    path.write_text("[" * 100_000 + "]" * 100_000 if doc is None else json.dumps(doc))
    out = ens3("plot", "net", str(path), "-o", str(tmp_path / "n.png"), check=False)
    assert out.returncode == 2 and reason in out.stderr, out.stderr
    assert out.stderr.count("\n") == 1 and not (tmp_path / "n.png").exists()


def test_world_of_200000_walls_is_refused(tmp_path: Path) -> None:
    """A world file of 200,000 walls is refused by count, before any geometry check."""
    walls = "".join(f"[[walls]]\nfrom = [{100 + i * 0.003:.3f}, 10]\nto = [{100 + i * 0.003:.3f}, 20]\n"
                    for i in range(200_000))
    path = tmp_path / "walls.toml"
    path.write_text('name = "w"\narena = {width = 1000, height = 1000}\n'
                    "start_region = {x = [100, 900], y = [100, 900]}\n" + walls)
    out = ens3("world", "show", str(path), "-o", str(tmp_path / "w.png"), check=False)
    assert out.returncode == 2 and "200000 walls" in out.stderr, out.stderr
    assert out.stderr.count("\n") == 1


def test_experiment_with_absurd_episodes_never_starts(tmp_path: Path) -> None:
    """episodes = 10^8 in an experiment file: refused before a DB or a job exists."""
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY.read_text().replace("episodes = 2", "episodes = 100000000"))
    out = ens3("run", str(bad), "--inline", "--db", str(tmp_path / "x.sqlite"), check=False)
    assert out.returncode == 2 and "task.episodes" in out.stderr, out.stderr
    assert out.stderr.count("\n") == 1
