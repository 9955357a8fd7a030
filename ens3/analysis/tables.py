"""Plain-text tables and JSON for the analysis commands (stable output, good in docs and pipes).

Text goes to stdout column-aligned with no colour or box drawing, so ``ens3 best DB | sort``
and copy-paste into a report both work; ``--json`` output is made of the same dataclasses.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from collections.abc import Sequence
from typing import Any

_NUMERIC = re.compile(r"-|nan|[+-]?\d+(\.\d+)?%?|\d+/\d+")


def table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """Columns padded to their widest cell; numeric columns (numbers, ``+1.5%``, ``2/5``, ``-``)
    right-aligned."""
    cells = [[str(h) for h in headers]] + [[cell(v) for v in r] for r in rows]
    widths = [max(len(r[k]) for r in cells) for k in range(len(headers))]
    aligned = {k for k in range(len(headers)) if all(_NUMERIC.fullmatch(r[k]) for r in cells[1:])}
    lines = []
    for r in cells:
        parts = [v.rjust(w) if k in aligned else v.ljust(w)
                 for k, (v, w) in enumerate(zip(r, widths, strict=True))]
        lines.append("  ".join(parts).rstrip())
    return "\n".join(lines)


def cell(v: Any) -> str:
    """A value as a table cell: floats with two decimals, None as '-'."""
    if v is None:
        return "-"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.2f}"
    return str(v)


def to_json(value: Any) -> str:
    """Dataclasses (and lists/dicts of them) as indented JSON."""
    return json.dumps(_plain(value), indent=1)


def _plain(v: Any) -> Any:
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return {f.name: _plain(getattr(v, f.name)) for f in dataclasses.fields(v)
                if f.name != "genome"}
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_plain(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v
