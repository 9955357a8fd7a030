"""Pictures of worlds and robot paths (matplotlib, Agg canvas: no display, no global backend).

``draw_world`` draws the arena, walls, boxes, cylinders and lamps; ``draw_paths`` the left and
right wheel paths of episodes, with a dot at the start and a cross at the end, as in the
paper's fig. 4b. ``save_picture`` puts both on one figure and writes a PNG.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon, Rectangle

from ens3.common.errors import Ens3Error
from ens3.common.world import START_CLEARANCE, World

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from ens3.worker.trace import Trace

_WALL = "#333333"
_STATIC = "#8c8c8c"
_MOVABLE = "#d9a441"
_LAMP = "#f2c200"
_LEFT, _RIGHT = "#1f77b4", "#d62728"
LAMP_RANGE = 300.0  # mm: the default light_range of RobotConfig, drawn as a pale disc


def draw_world(ax: Axes, world: World, show_starts: bool = True) -> None:
    """The arena seen from above, millimetres on both axes."""
    a = world.arena
    ax.add_patch(Rectangle((0, 0), a.width, a.height, fill=False, lw=2.5, ec=_WALL))
    for w in world.walls:
        ax.plot([w.start[0], w.end[0]], [w.start[1], w.end[1]], color=_WALL, lw=2.5,
                solid_capstyle="butt")
    for b in world.boxes:
        ax.add_patch(Polygon(b.corners(), closed=True, fc=_MOVABLE if b.movable else _STATIC,
                             ec=_WALL, lw=1))
    for c in world.cylinders:
        ax.add_patch(Circle(c.center, c.radius, fc=_MOVABLE if c.movable else _STATIC,
                            ec=_WALL, lw=1))
    arena = Rectangle((0, 0), a.width, a.height, fill=False, ec="none")
    ax.add_patch(arena)
    for lamp in world.lights:
        halo = Circle(lamp.position, LAMP_RANGE, fc=_LAMP, alpha=0.12, ec="none", zorder=0)
        ax.add_patch(halo)
        halo.set_clip_path(arena)
        ax.plot(*lamp.position, marker="*", ms=16, color=_LAMP, mec="#7a6100")
        if lamp.region is not None:  # drawn anew each episode somewhere in this box, dotted
            r = lamp.region
            ax.add_patch(Rectangle((r.x[0], r.y[0]), r.x[1] - r.x[0], r.y[1] - r.y[0],
                                   fill=False, ls=":", lw=1.2, ec="#7a6100"))
        if lamp.path is not None:  # a moving lamp: its loop, dashed (it starts at the star)
            loop = [lamp.position, *lamp.path.waypoints, lamp.position]
            ax.plot(*zip(*loop, strict=True), ls="--", lw=1, color="#7a6100")
    if show_starts:
        _draw_starts(ax, world)
    ax.set_xlim(-20, a.width + 20)
    ax.set_ylim(-20, a.height + 20)
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_title(world.name)


def _draw_starts(ax: Axes, world: World) -> None:
    region = world.start_region
    if region is not None:
        ax.add_patch(Rectangle((region.x[0], region.y[0]), region.x[1] - region.x[0],
                               region.y[1] - region.y[0], fill=False, ls=":", ec="#2ca02c"))
    for s in world.starts:
        ax.add_patch(Circle(s.pose[:2], START_CLEARANCE, fill=False, ls=":", ec="#2ca02c"))


def draw_paths(ax: Axes, traces: Sequence[Trace]) -> None:
    """Left and right wheel paths; a dot where each starts, a cross where it ends."""
    for k, tr in enumerate(traces):
        if len(tr.left_wheel) == 0:
            continue
        for path, color, side in ((tr.left_wheel, _LEFT, "left"), (tr.right_wheel, _RIGHT, "right")):
            label = f"{side} wheel" if k == 0 else None
            ax.plot(path[:, 0], path[:, 1], color=color, lw=0.8, label=label)
            ax.plot(*path[0], marker="o", ms=5, color=color)
            ax.plot(*path[-1], marker="x", ms=8, mew=2, color=color)
    if traces:  # below the arena, where it hides nothing
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=2, fontsize=8,
                  frameon=False)


def save_picture(path: str | Path, world: World, traces: Sequence[Trace] = ()) -> None:
    """Write a PNG of the world, with the given episodes' wheel paths on top."""
    fig = Figure(figsize=(7, 7 * world.arena.height / world.arena.width + 0.3))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    draw_world(ax, world, show_starts=not traces)
    draw_paths(ax, traces)
    fig.tight_layout()
    try:
        fig.savefig(path, dpi=110)
    except OSError as exc:
        raise Ens3Error(f"{path}: cannot write: {exc.strerror}") from None
