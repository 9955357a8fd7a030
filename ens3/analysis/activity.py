"""Sensor inputs, neuron activities and motor outputs over one episode, aligned in time.

The paper reads behaviour off the dynamics: an output neuron with self-excitation w^s > 1 is a
hysteresis element, "jumping forward and backward between two states at different sensor input
configurations" (section 3.1). This picture shows exactly that: on top the network inputs
(proximity 0–7, then light 8–15) as a heat map, in the middle the activity a_i(t) of every
non-input neuron (outputs bold, hidden thin; the switching shows here), at the bottom the two
motor outputs tanh(a) that drive the wheels. The data are a :class:`worker.trace.Trace`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ens3.analysis.figure import check_output, new_figure, save_figure, styled
from ens3.common.network import Genome
from ens3.worker.trace import Trace

LEFT, RIGHT = "#1f77b4", "#d62728"
_MOTOR = ("left motor", "right motor")
HIDDEN = ("#7f7f7f", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#bcbd22", "#17becf")


def activity_figure(trace: Trace, genome: Genome, title: str = "", dt: float = 0.1) -> Figure:
    """Three panels sharing the time axis (steps; ``dt`` seconds each, on the top axis)."""
    t = np.arange(len(trace))
    with styled():
        fig = new_figure(7.6, 6.4)
        axes = fig.subplots(3, 1, sharex=True, height_ratios=[1.25, 1.2, 0.8])
        _inputs(fig, axes[0], trace, t)
        _activities(axes[1], trace, genome, t)
        _motors(axes[2], trace, t)
        axes[2].set_xlabel("control step")
        axes[2].set_xlim(0, max(len(trace) - 1, 1))
        top = axes[0].secondary_xaxis("top", functions=(lambda s: s * dt, lambda s: s / dt))
        top.set_xlabel("time (s)")
        if title:
            fig.suptitle(title, fontsize=10)
    return fig


def _inputs(fig: Figure, ax: Axes, trace: Trace, t: np.ndarray) -> None:
    m = trace.inputs.shape[1]
    image = ax.imshow(trace.inputs.T, aspect="auto", origin="lower", cmap="viridis",
                      vmin=-1.0, vmax=1.0, interpolation="nearest",
                      extent=(-0.5, max(len(t) - 0.5, 0.5), -0.5, m - 0.5))
    if m > 8:
        ax.axhline(7.5, color="white", lw=1.0)
    ax.set_yticks(range(m))
    ax.set_yticklabels([str(i) if i % 2 == 0 or m <= 8 else "" for i in range(m)])
    ax.set_ylabel("input" + ("\n(prox 0–7, light 8–15)" if m > 8 else "\n(proximity)"))
    # in the margin the other panels' legends keep free, so all three time axes line up
    bar = fig.colorbar(image, cax=ax.inset_axes((1.02, 0.0, 0.018, 1.0)))
    bar.set_label("input value", fontsize=7)
    bar.ax.tick_params(labelsize=7)


def _activities(ax: Axes, trace: Trace, genome: Genome, t: np.ndarray) -> None:
    outputs = set(genome.output_ids)
    hidden_k = 0
    for col, nid in enumerate(trace.neuron_ids):
        if nid in outputs:
            j = genome.output_ids.index(nid)
            colour = (LEFT, RIGHT)[j] if j < 2 else HIDDEN[j % len(HIDDEN)]
            ax.plot(t, trace.activity[:, col], color=colour, lw=1.3, label=f"{nid} ({_MOTOR[j]})" if j < 2 else f"{nid} (output)")
        else:
            colour = HIDDEN[hidden_k % len(HIDDEN)]
            hidden_k += 1
            ax.plot(t, trace.activity[:, col], color=colour, lw=0.9, label=f"{nid} (hidden)")
    ax.axhline(0.0, color="#bbbbbb", lw=0.6)
    ax.set_ylabel("activity $a_i$")
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False, fontsize=7)


def _motors(ax: Axes, trace: Trace, t: np.ndarray) -> None:
    ax.plot(t, trace.outputs[:, 0], color=LEFT, lw=1.1, label="left wheel")
    ax.plot(t, trace.outputs[:, 1], color=RIGHT, lw=1.1, label="right wheel")
    ax.axhline(0.0, color="#bbbbbb", lw=0.6)
    ax.set_ylim(-1.08, 1.08)
    ax.set_ylabel("motor output")
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False, fontsize=7)


def save_activity(trace: Trace, genome: Genome, path: Path, title: str = "") -> Path:
    """``ens3 replay --activity PATH``: the picture of ``trace``, written to ``path``."""
    check_output(path)
    return save_figure(activity_figure(trace, genome, title), path)
