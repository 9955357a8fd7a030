"""The course of a run, as in the paper's fig. 3: performance and network size per generation.

Three panels on one generation axis: best and mean fitness; synapses of the best network and
the population mean; hidden neurons of the best and the mean. Stage changes of incremental
evolution (paper section 3.1: the simple world, then the challenging one) are dashed vertical
lines named after the new world; live parameter changes (``ens3 set``) dotted lines labelled
``key old→new``. The data are ``Store.history`` and the store's ``param_changes``.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import pairwise
from typing import Any, Protocol

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from ens3.analysis.figure import new_figure, styled
from ens3.common.errors import Ens3Error

BEST, MEAN = "#c0392b", "#555555"
STAGE, CHANGE = "#2c7a3f", "#8e44ad"


class Point(Protocol):
    """One completed generation (``ens3.coordinator.store.queries.GenerationPoint``)."""

    @property
    def generation(self) -> int: ...
    @property
    def stage(self) -> int: ...
    @property
    def world(self) -> str: ...
    @property
    def stats(self) -> dict[str, Any]: ...


class Change(Protocol):
    """One live parameter change (``ens3.coordinator.store.records.ParamChangeInfo``)."""

    @property
    def key(self) -> str: ...
    @property
    def old(self) -> Any: ...
    @property
    def new(self) -> Any: ...
    @property
    def generation(self) -> int: ...


def run_figure(history: Sequence[Point], changes: Sequence[Change] = (),
               title: str = "") -> Figure:
    """Fitness, synapses and hidden neurons per generation, stage and parameter changes marked."""
    if not history:
        raise Ens3Error("the run has no completed generation to plot")
    gens = np.array([p.generation for p in history])
    col = {k: np.array([float(p.stats.get(k, np.nan)) for p in history])
           for k in ("best", "mean", "best_synapses", "mean_synapses", "best_hidden",
                     "mean_hidden")}
    with styled():
        fig = new_figure(7.0, 6.4)
        axes = fig.subplots(3, 1, sharex=True, height_ratios=[1.4, 1, 1])
        _series(axes[0], gens, col["best"], col["mean"], "fitness", "best", "mean")
        _series(axes[1], gens, col["best_synapses"], col["mean_synapses"], "synapses",
                "of the best", "population mean")
        _series(axes[2], gens, col["best_hidden"], col["mean_hidden"], "hidden neurons",
                "of the best", "population mean", integer=True)
        for ax in axes:
            _mark_stages(ax, history, label=ax is axes[0])
            _mark_changes(ax, changes, label=ax is axes[0])
        axes[2].set_xlabel("generation")
        axes[2].set_xlim(gens[0], max(gens[-1], gens[0] + 1))
        if title:  # above the stage labels of the top panel
            fig.suptitle(title, x=0.02, ha="left", fontsize=10)
    return fig


def _series(ax: Axes, x: np.ndarray, best: np.ndarray, mean: np.ndarray, ylabel: str,
            best_label: str, mean_label: str, integer: bool = False) -> None:
    drawstyle = "steps-mid" if integer else "default"
    ax.plot(x, best, color=BEST, lw=1.4, label=best_label, drawstyle=drawstyle)
    ax.plot(x, mean, color=MEAN, lw=1.0, ls="--", label=mean_label)
    ax.set_ylabel(ylabel)
    ax.grid(True, axis="y", color="#e6e6e6", lw=0.6)
    ax.legend(loc="upper left", frameon=False, ncols=2)
    top = float(np.nanmax(np.concatenate([best, mean]))) if len(best) else 1.0
    if integer:
        ax.set_ylim(-0.3, max(top, 1.0) * 1.25 + 0.5)
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    elif np.isfinite(top) and top > 0:
        ax.set_ylim(top=top * 1.22)  # room for the legend above the curves


def _mark_stages(ax: Axes, history: Sequence[Point], label: bool) -> None:
    """A dashed line where the stage changes, named after the world it changes to."""
    if label:
        ax.text(history[0].generation, 1.0, f" stage {history[0].stage}: {history[0].world}",
                color=STAGE, transform=ax.get_xaxis_transform(), va="bottom", ha="left",
                fontsize=7.5)
    for prev, p in pairwise(history):
        if p.stage != prev.stage:
            ax.axvline(p.generation - 0.5, color=STAGE, ls="--", lw=1.0)
            if label:
                ax.text(p.generation - 0.5, 1.0, f" stage {p.stage}: {p.world}", color=STAGE,
                        transform=ax.get_xaxis_transform(), va="bottom", ha="left", fontsize=7.5)


def _mark_changes(ax: Axes, changes: Sequence[Change], label: bool) -> None:
    """A dotted line at the generation a live change took effect, labelled on the top panel."""
    for k, c in enumerate(changes):
        ax.axvline(c.generation - 0.5, color=CHANGE, ls=":", lw=1.0)
        if label:
            text = f"{c.key} {_short(c.old)}→{_short(c.new)}"
            ax.text(c.generation - 0.5, 0.04 + 0.09 * (k % 3), f" {text}", color=CHANGE,
                    transform=ax.get_xaxis_transform(), fontsize=7, ha="left", va="bottom")


def _short(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)
