"""Episode pictures: several paths in one arena (fig. 7) and the activity over time."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import AxesImage

from ens3.analysis.activity import LEFT, RIGHT, activity_figure, save_activity
from ens3.analysis.figure import save_figure
from ens3.analysis.paths import COLOURS, paths_figure, run_traces
from ens3.common.errors import Ens3Error
from ens3.common.network import Genome, load_genome
from ens3.common.robot import RobotConfig
from ens3.common.seeding import cli_episode_seed
from ens3.common.task import TaskConfig
from ens3.common.world import load_world
from ens3.worker.evaluate import evaluate_episode
from tests.analysis.images import assert_picture, assert_svg

NET = Path(__file__).resolve().parents[2] / "experiments" / "braitenberg.json"


@pytest.fixture(scope="module")
def genome() -> Genome:
    return load_genome(NET)


def test_run_traces_uses_the_cli_seeds(genome: Genome) -> None:
    """Episode k of the picture is episode k of `ens3 evaluate --seed S`: same start, fitness."""
    world, task = load_world("simple"), TaskConfig(steps=60)
    episodes = run_traces(genome, world, RobotConfig(), task, 4, 2)
    for k, e in enumerate(episodes):
        same = evaluate_episode(genome, world, RobotConfig(), task, cli_episode_seed(4, k),
                                steps=60)
        assert (e.fitness, e.steps, e.bumped) == (same.fitness, same.steps, same.bumped)
        assert len(e.trace) == e.steps
    assert not np.array_equal(episodes[0].trace.pose[0], episodes[1].trace.pose[0])


def test_paths_picture_one_colour_per_episode(genome: Genome, tmp_path: Path) -> None:
    """Each episode's path is drawn in its own colour, labelled with its fitness; PNG written."""
    world = load_world("simple")
    episodes = run_traces(genome, world, RobotConfig(), TaskConfig(steps=120), 0, 3)
    fig = paths_figure(world, episodes, "three episodes")
    legend = fig.axes[0].get_legend()
    assert legend is not None
    labels = [t.get_text() for t in legend.get_texts()]
    assert labels[0].startswith(f"episode 0: {episodes[0].fitness:.0f}")
    assert len(labels) == 3
    save_figure(fig, tmp_path / "paths.png")
    w, h = fig.get_size_inches()
    assert_picture(tmp_path / "paths.png", (w, h), colours=COLOURS[:3])


def test_activity_panels_hold_the_trace(genome: Genome, tmp_path: Path) -> None:
    """Inputs as a heat map (one row per input), one line per neuron, the two motor outputs."""
    r = evaluate_episode(genome, load_world("simple"), RobotConfig(), TaskConfig(steps=90), 7,
                         trace=True, steps=90)
    assert r.trace is not None
    fig = activity_figure(r.trace, genome, "braitenberg")
    inputs, acts, motors = fig.axes[:3]
    [image] = [a for a in inputs.get_children() if isinstance(a, AxesImage)]
    assert np.asarray(image.get_array()).shape == (8, r.steps)
    assert len(acts.get_lines()) == len(r.trace.neuron_ids) + 1  # + the zero line
    assert np.allclose(motors.get_lines()[0].get_ydata(), r.trace.outputs[:, 0])
    save_activity(r.trace, genome, tmp_path / "act.png")
    assert_picture(tmp_path / "act.png", (7.6, 6.4), colours=(LEFT, RIGHT))
    save_activity(r.trace, genome, tmp_path / "act.svg")
    assert_svg(tmp_path / "act.svg")


def test_unknown_picture_format_is_refused_before_work(genome: Genome, tmp_path: Path) -> None:
    """An output with a suffix matplotlib should not guess (.txt) is a one-line error."""
    r = evaluate_episode(genome, load_world("simple"), RobotConfig(), TaskConfig(steps=5), 1,
                         trace=True, steps=5)
    assert r.trace is not None
    with pytest.raises(Ens3Error, match=r"unknown picture format '\.txt'"):
        save_activity(r.trace, genome, tmp_path / "act.txt")
    assert not (tmp_path / "act.txt").exists()
