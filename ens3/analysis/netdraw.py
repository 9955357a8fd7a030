"""Pictures of a network in the style of the paper's figs. 5 and 6.

Input buffers sit in a row at the bottom (proximity 0–7, then light 8–15), the output neurons
(motor neurons: the first drives the left wheel, the second the right) in a row at the top,
hidden neurons between them. Excitatory synapses (w > 0) end in an arrow, inhibitory ones
(w < 0) in a bar, in two colours; line width grows with |w|. Self-connections are drawn as
loops — the paper's point is that a self-excitation w^s > 1 makes a neuron a hysteresis
element, so they must be seen. Frozen module parts (module expansion, paper 2.1) are shaded.

Layout is layered and deterministic: hidden neurons are ordered by the mean x-position of the
neurons they connect to (one barycentre sweep), which keeps most synapses short.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, FancyArrowPatch, Patch, Rectangle
from matplotlib.path import Path as MplPath

from ens3.analysis.figure import new_figure, styled
from ens3.common.network import Genome, Synapse

EXCITATORY, INHIBITORY = "#c0392b", "#1f5fa8"
FROZEN = "#d5d5d5"
NODE_R = 0.3  # neuron radius; inputs are one unit apart
ROW_Y = {"input": 0.0, "hidden": 1.9, "output": 3.8}  # without hidden neurons
HIDDEN_LIFT = 0.8  # the output row moves up by this when there are hidden neurons
HIDDEN_PER_ROW = 7
MOTOR = ("left", "right")
_FILL = {"input": "#f4f4f4", "hidden": "#ffffff", "output": "#fff4d6"}


@dataclass(frozen=True)
class Place:
    """Where a neuron is drawn and as what."""

    x: float
    y: float
    kind: str  # 'input' | 'output' | 'hidden'


def layout(genome: Genome) -> dict[int, Place]:
    """Neuron id → position: inputs on row 0, hidden in the middle, outputs on top."""
    m, k = genome.inputs, genome.outputs
    width = max(m - 1, 1)
    top = ROW_Y["output"] + (HIDDEN_LIFT if genome.hidden_ids else 0.0)
    places = {i: Place(float(i), ROW_Y["input"], "input") for i in range(m)}
    for j, nid in enumerate(genome.output_ids):
        places[nid] = Place(_spread(j, k, width, 2.2), top, "output")
    order = _barycentre_order(genome, places)
    rows = max(1, math.ceil(len(order) / HIDDEN_PER_ROW))
    for r in range(rows):
        chunk = order[r::rows]
        y = top / 2 + (r - (rows - 1) / 2) * 1.0
        for j, nid in enumerate(chunk):
            places[nid] = Place(_spread(j, len(chunk), width, 2.0), y, "hidden")
    return places


def _spread(j: int, n: int, width: float, gap: float) -> float:
    """x of item ``j`` of ``n`` centred over [0, width], ``gap`` apart (narrower if needed)."""
    if n == 1:
        return width / 2
    gap = min(gap, width / (n - 1)) if width > 0 else gap
    return width / 2 + (j - (n - 1) / 2) * gap


def _barycentre_order(genome: Genome, places: dict[int, Place]) -> list[int]:
    """Hidden ids sorted by the mean x of their placed neighbours (ties by id)."""
    def centre(h: int) -> float:
        xs = [places[o].x for s in genome.synapses for o in (s.source, s.target)
              if h in (s.source, s.target) and o != h and o in places]
        return sum(xs) / len(xs) if xs else float("inf")
    return sorted(genome.hidden_ids, key=lambda h: (centre(h), h))


def network_figure(genome: Genome, weights: bool = False, title: str | None = None) -> Figure:
    """A figure with the network drawn on one axes (size grows with the number of inputs)."""
    width = max(5.0, 0.62 * genome.inputs + 1.2)
    with styled():
        fig = new_figure(width, 4.4 + (0.7 if genome.hidden_ids else 0.0))
        ax = fig.add_subplot()
        draw_network(ax, genome, weights)
        if title:
            ax.set_title(title)
    return fig


def draw_network(ax: Axes, genome: Genome, weights: bool = False) -> None:
    """Draw ``genome`` on ``ax`` (weights as labels if asked) with a legend."""
    places = layout(genome)
    scale = max((abs(s.weight) for s in genome.synapses), default=1.0) or 1.0
    circles = {nid: _draw_neuron(ax, nid, p, genome) for nid, p in places.items()}
    pairs = {(s.source, s.target) for s in genome.synapses}
    for s in genome.synapses:
        if s.source == s.target:
            _draw_loop(ax, s, places[s.source], scale, weights, (genome.inputs - 1) / 2)
        else:
            both = (s.target, s.source) in pairs
            _draw_synapse(ax, s, circles, places, scale, weights, both)
    _draw_labels(ax, genome, places)
    _legend(ax, genome)
    xs = [p.x for p in places.values()]
    ax.set_xlim(min(xs) - 0.9, max(xs) + 0.9)
    ax.set_ylim(ROW_Y["input"] - 1.0, max(p.y for p in places.values()) + 1.25)
    ax.set_aspect("equal")
    ax.set_axis_off()


def _width(w: float, scale: float) -> float:
    return 0.6 + 2.6 * abs(w) / scale


def _colour(w: float) -> str:
    return EXCITATORY if w >= 0 else INHIBITORY


def _draw_neuron(ax: Axes, nid: int, p: Place, genome: Genome) -> Patch:
    frozen = _neuron_frozen(genome, nid)
    fill = FROZEN if frozen else _FILL[p.kind]
    lw = 1.6 if p.kind == "output" else 1.0
    if p.kind == "input":
        shape: Patch = Rectangle((p.x - NODE_R, p.y - NODE_R), 2 * NODE_R, 2 * NODE_R,
                                 fc=fill, ec="#222222", lw=lw, zorder=3)
    else:
        shape = Circle((p.x, p.y), NODE_R, fc=fill, ec="#222222", lw=lw, zorder=3)
    ax.add_patch(shape)
    ax.text(p.x, p.y, str(nid), ha="center", va="center", fontsize=8, zorder=4)
    return shape


def _neuron_frozen(genome: Genome, nid: int) -> bool:
    return any(n.id == nid and n.frozen for n in genome.neurons)


def _draw_synapse(
    ax: Axes, s: Synapse, circles: dict[int, Patch], places: dict[int, Place], scale: float,
    weights: bool, reciprocal: bool,
) -> None:
    a, b = places[s.source], places[s.target]
    rad = 0.22 if reciprocal else 0.06  # a pair a->b, b->a bends apart; others almost straight
    style = "-|>,head_length=0.5,head_width=0.25" if s.weight >= 0 else "-[,widthB=0.45,lengthB=0"
    lw = _width(s.weight, scale)
    if s.frozen:
        ax.add_patch(FancyArrowPatch((a.x, a.y), (b.x, b.y), patchA=circles[s.source],
                                     patchB=circles[s.target], connectionstyle=f"arc3,rad={rad}",
                                     arrowstyle="-", lw=lw + 5, color=FROZEN, zorder=1))
    ax.add_patch(FancyArrowPatch((a.x, a.y), (b.x, b.y), patchA=circles[s.source],
                                 patchB=circles[s.target], shrinkB=1.5,
                                 connectionstyle=f"arc3,rad={rad}", arrowstyle=style,
                                 mutation_scale=8 + 1.5 * lw, lw=lw, color=_colour(s.weight),
                                 alpha=0.85, zorder=2))
    if weights:  # near the source, staggered by target: labels of converging synapses part
        x, y = _on_arc(a, b, rad, 0.24 + 0.2 * (s.target % 2))
        _weight_label(ax, x, y, s.weight)


def _on_arc(a: Place, b: Place, rad: float, t: float) -> tuple[float, float]:
    """The point at parameter ``t`` of matplotlib's ``arc3`` curve (a quadratic Bézier whose
    control point is the midpoint moved by ``rad`` × distance, perpendicular to a→b)."""
    cx = (a.x + b.x) / 2 + rad * (b.y - a.y)
    cy = (a.y + b.y) / 2 - rad * (b.x - a.x)
    u = 1 - t
    return u * u * a.x + 2 * u * t * cx + t * t * b.x, u * u * a.y + 2 * u * t * cy + t * t * b.y


def _draw_loop(
    ax: Axes, s: Synapse, p: Place, scale: float, weights: bool, centre: float
) -> None:
    """A self-connection: a loop outside the neuron (above outputs, outward beside hidden)."""
    angle = math.pi / 2 if p.kind == "output" else (math.pi if p.x < centre else 0.0)
    verts = [_polar(p, NODE_R, angle - 0.45), _polar(p, 4.4 * NODE_R, angle - 0.85),
             _polar(p, 4.4 * NODE_R, angle + 0.85), _polar(p, NODE_R * 1.08, angle + 0.45)]
    path = MplPath(verts, [MplPath.MOVETO, MplPath.CURVE4, MplPath.CURVE4, MplPath.CURVE4])
    lw = _width(s.weight, scale)
    style = "-|>,head_length=0.5,head_width=0.25" if s.weight >= 0 else "-[,widthB=0.45,lengthB=0"
    if s.frozen:
        ax.add_patch(FancyArrowPatch(path=path, arrowstyle="-", lw=lw + 5, color=FROZEN,
                                     zorder=1))
    ax.add_patch(FancyArrowPatch(path=path, arrowstyle=style, mutation_scale=7 + lw, lw=lw,
                                 color=_colour(s.weight), alpha=0.85, zorder=2))
    if weights:
        x, y = _polar(p, 3.75 * NODE_R, angle)
        _weight_label(ax, x, y, s.weight)


def _polar(p: Place, r: float, angle: float) -> tuple[float, float]:
    return p.x + r * math.cos(angle), p.y + r * math.sin(angle)


def _weight_label(ax: Axes, x: float, y: float, w: float) -> None:
    ax.text(x, y, f"{w:.2f}", ha="center", va="center", fontsize=6.5, color=_colour(w),
            bbox={"boxstyle": "round,pad=0.12", "fc": "white", "ec": "none", "alpha": 0.85},
            zorder=5)


def _draw_labels(ax: Axes, genome: Genome, places: dict[int, Place]) -> None:
    """Group labels under the input row and motor names above the outputs."""
    groups = [("proximity", 0, min(genome.inputs, 8))]
    if genome.inputs >= 16:
        groups.append(("light", 8, 16))
    if genome.inputs > groups[-1][2]:
        groups.append(("extra", groups[-1][2], genome.inputs))
    y = ROW_Y["input"] - NODE_R - 0.18
    for name, lo, hi in groups:
        ax.plot([lo - 0.3, hi - 0.7], [y, y], color="#555555", lw=0.8)
        ax.text((lo + hi - 1) / 2, y - 0.12, f"{name} {lo}–{hi - 1}", ha="center", va="top",
                fontsize=7.5, color="#333333")
    for j, nid in enumerate(genome.output_ids[: len(MOTOR)]):  # outside the pair, level
        p, side = places[nid], -1 if j == 0 else 1
        ax.text(p.x + side * (NODE_R + 0.15), p.y, f"{MOTOR[j]}\nmotor",
                ha="right" if side < 0 else "left", va="center", fontsize=7, color="#555555")


def _legend(ax: Axes, genome: Genome) -> None:
    handles: list[Artist] = [Line2D([], [], color=EXCITATORY, lw=2, label="excitatory (w > 0)"),
               Line2D([], [], color=INHIBITORY, lw=2, label="inhibitory (w < 0)")]
    if any(n.frozen for n in genome.neurons) or any(s.frozen for s in genome.synapses):
        handles.append(Patch(fc=FROZEN, ec="#222222", label="frozen module part"))
    ax.legend(handles=handles, loc="upper left", frameon=False, fontsize=7.5,
              bbox_to_anchor=(0.0, 1.02))
