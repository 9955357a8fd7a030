"""Figures on matplotlib's Agg canvas (no display, no global backend) and saving them.

Every analysis picture is a :class:`matplotlib.figure.Figure` built here and written by
:func:`save_figure`, whose format follows the file suffix: ``.png`` (raster, 150 dpi),
``.svg`` or ``.pdf`` (vector).
"""

from __future__ import annotations

from contextlib import AbstractContextManager
from pathlib import Path
from typing import Any

from matplotlib import rc_context
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ens3.common.errors import Ens3Error

FORMATS = (".png", ".svg", ".pdf")
DPI = 150
STYLE = {
    "font.size": 9.0,
    "axes.titlesize": 10.0,
    "axes.labelsize": 9.0,
    "legend.fontsize": 8.0,
    "axes.spines.top": False,
    "axes.spines.right": False,
}


def styled() -> AbstractContextManager[Any]:
    """The house look (small fonts, no top/right spines) for artists made inside the block."""
    return rc_context(dict(STYLE))  # type: ignore[arg-type]  # keys are valid rc names


def new_figure(width: float, height: float) -> Figure:
    """A blank figure of ``width`` × ``height`` inches with an Agg canvas attached."""
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def check_output(path: Path) -> None:
    """Refuse, before any work is done, an output path matplotlib could not write."""
    if path.suffix.lower() not in FORMATS:
        raise Ens3Error(f"{path}: unknown picture format {path.suffix or '(none)'!r}; "
                        f"use one of {', '.join(FORMATS)}")
    if not path.parent.is_dir():
        raise Ens3Error(f"{path}: directory {path.parent} does not exist")


def save_figure(fig: Figure, path: Path | str) -> Path:
    """Write ``fig`` in the format its suffix names; the path written."""
    p = Path(path)
    check_output(p)
    try:
        fig.savefig(p, dpi=DPI, format=p.suffix.lower()[1:])
    except OSError as exc:
        raise Ens3Error(f"{p}: cannot write: {exc.strerror}") from None
    return p
