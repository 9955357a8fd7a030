"""Several episodes' paths of one network in one arena, as in the paper's fig. 7.

Each episode starts from its own pose (seeded by ``cli_episode_seed(seed, k)``, the seeds of
``ens3 evaluate``) and is drawn as the robot centre's path in its own colour, with a dot at the
start and a cross at the end (a ring where it bumped). The arena, obstacles and lamps come from
``worker.sim.draw.draw_world``. ``wheels=True`` draws the two wheel paths instead (fig. 4b).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ens3.analysis.figure import new_figure, styled
from ens3.common.network import Genome
from ens3.common.robot import RobotConfig
from ens3.common.seeding import cli_episode_seed
from ens3.common.task import TaskConfig
from ens3.common.world import World
from ens3.worker.evaluate import evaluate_episodes
from ens3.worker.sim.draw import draw_paths, draw_world
from ens3.worker.trace import Trace

COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b",
           "#e377c2", "#7f7f7f", "#bcbd22")


@dataclass(frozen=True)
class Episode:
    """One traced episode and its outcome."""

    trace: Trace
    fitness: float
    steps: int
    bumped: bool


def run_traces(
    genome: Genome, world: World, robot: RobotConfig, task: TaskConfig, seed: int,
    episodes: int,
) -> list[Episode]:
    """Run ``episodes`` traced episodes, episode k seeded with ``cli_episode_seed(seed, k)``."""
    runs = evaluate_episodes([genome] * episodes, [world] * episodes, robot, task,
                             [cli_episode_seed(seed, k) for k in range(episodes)], trace=True)
    out = []
    for r in runs:
        assert r.trace is not None  # asked for
        out.append(Episode(r.trace, r.fitness, r.steps, r.bumped))
    return out


def paths_figure(
    world: World, episodes: Sequence[Episode], title: str = "", wheels: bool = False
) -> Figure:
    """The world from above with every episode's path on it."""
    a = world.arena
    with styled():
        rows = 0 if wheels else (len(episodes) + 1) // 2  # legend rows under the arena
        fig = new_figure(6.0, 5.4 * a.height / a.width + 0.9 + 0.2 * rows)
        ax = fig.add_subplot()
        draw_world(ax, world, show_starts=False)
        if wheels:
            draw_paths(ax, [e.trace for e in episodes])
        else:
            for k, e in enumerate(episodes):
                _draw_episode(ax, k, e)
            ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), frameon=False, ncols=2)
        if title:
            ax.set_title(title)
    return fig


def _draw_episode(ax: Axes, k: int, e: Episode) -> None:
    xy = e.trace.pose[:, :2]
    xy = xy[np.isfinite(xy).all(axis=1)]
    if len(xy) == 0:
        return
    c = COLOURS[k % len(COLOURS)]
    end = "bumped" if e.bumped else f"{e.steps} steps"
    ax.plot(xy[:, 0], xy[:, 1], color=c, lw=1.0, label=f"episode {k}: {e.fitness:.0f} ({end})")
    ax.plot(*xy[0], marker="o", ms=5, color=c)
    if e.bumped:
        ax.plot(*xy[-1], marker="o", ms=9, mfc="none", mew=1.5, color=c)
    else:
        ax.plot(*xy[-1], marker="x", ms=7, mew=2, color=c)
