"""The run picture (ens3/analysis/runplot.py, paper fig. 3) from a real run's DB."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

from ens3.analysis.figure import save_figure
from ens3.analysis.runplot import BEST, CHANGE, STAGE, run_figure
from ens3.common.errors import Ens3Error
from ens3.coordinator.store.queries import GenerationPoint
from ens3.coordinator.store.sqlite import Store
from tests.analysis.images import assert_picture


def _figure(db: Path) -> tuple[Figure, list[GenerationPoint]]:
    with Store.open(db, readonly=True) as store:
        return run_figure(store.history(1), store.param_changes(1), "tiny"), store.history(1)


def test_three_panels_with_the_stored_series(run_db: Path) -> None:
    """Fitness, synapses and hidden panels plot best and mean exactly as the DB has them."""
    fig, points = _figure(run_db)
    fitness, synapses, hidden = fig.axes
    best, mean = fitness.get_lines()[:2]
    assert np.array_equal(np.asarray(best.get_xdata()), [p.generation for p in points])
    assert np.allclose(best.get_ydata(), [p.stats["best"] for p in points])
    assert np.allclose(mean.get_ydata(), [p.stats["mean"] for p in points])
    assert np.allclose(synapses.get_lines()[0].get_ydata(),
                       [p.stats["best_synapses"] for p in points])
    assert np.allclose(hidden.get_lines()[1].get_ydata(),
                       [p.stats["mean_hidden"] for p in points])
    assert [a.get_ylabel() for a in fig.axes] == ["fitness", "synapses", "hidden neurons"]


def test_stage_and_parameter_changes_are_marked(run_db: Path) -> None:
    """A labelled dashed line at the stage change (gen 2: world simple) and a dotted line with
    'key old→new' at the live change (selection.gamma from generation 2)."""
    fig, _ = _figure(run_db)
    texts = [t.get_text() for t in fig.axes[0].texts]
    assert " stage 1: simple" in texts and " stage 0: open_arena" in texts
    assert any("selection.gamma 1→2" in t for t in texts)
    vlines = [(float(np.asarray(line.get_xdata())[0]), line.get_color())
              for line in fig.axes[0].get_lines()[2:]]
    assert (1.5, STAGE) in vlines and (1.5, CHANGE) in vlines


def test_png_has_size_and_ink(tmp_path: Path, run_db: Path) -> None:
    """Written as a PNG of the figure's size with the best-fitness colour on it."""
    fig, _ = _figure(run_db)
    save_figure(fig, tmp_path / "run.png")
    assert_picture(tmp_path / "run.png", (7.0, 6.4), colours=(BEST,))


def test_no_generation_is_an_error() -> None:
    """A run without a completed generation cannot be plotted: a clear error."""
    with pytest.raises(Ens3Error, match="no completed generation"):
        run_figure([])
