"""An episode trace (``worker.trace.Trace``) as a compact JSON-able dict, and back.

A robot-worker sends the trace of every transfer-test episode with its result; the coordinator
stores it as it comes (the ``traces`` table, rev. 0003). The dict holds one list of rows per
per-step array — ``{"format": "ens3.trace/1", "steps": T, "n_inputs": m, "neuron_ids": [...],
"proximity": [[8 ints] × T], "inputs": [[m numbers] × T], ...}`` — and is kept small, as a
2000-step episode makes 2000 rows:

* arrays with no value at all are left out: a real robot has no ``pose`` (no tracking), and the
  obstacle task reads no ``light``; the wheel positions are left out always (``pose`` gives them);
* integral values (the raw sensor readings) are written as integers, the rest rounded to
  ``DIGITS`` decimals (network activities and wheel commands lie in (−1, 1): 1e-4 is plenty);
* a missing value (NaN) is ``null``: JSON has no NaN.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ens3.common.errors import Ens3Error
from ens3.common.robot import RobotConfig
from ens3.worker.trace import N_SENSORS, Trace, wheel_positions

FORMAT = "ens3.trace/1"
DIGITS = 4
# dict key -> (Trace attribute, columns; None: given by the trace itself)
_ARRAYS: dict[str, tuple[str, int | None]] = {
    "pose": ("pose", 3), "proximity": ("proximity", N_SENSORS), "light": ("light", N_SENSORS),
    "inputs": ("inputs", None), "activity": ("activity", None), "outputs": ("outputs", 2),
}


def _number(value: float) -> int | float | None:
    if math.isnan(value):
        return None
    return int(value) if value.is_integer() else round(value, DIGITS)


def _rows(array: np.ndarray) -> list[list[int | float | None]]:
    return [[_number(v) for v in row] for row in array.tolist()]


def trace_to_dict(trace: Trace) -> dict[str, Any]:
    """The trace as plain lists and numbers (``json.dumps`` takes it as it is)."""
    out: dict[str, Any] = {"format": FORMAT, "steps": len(trace),
                           "n_inputs": int(trace.inputs.shape[1]),
                           "neuron_ids": [int(i) for i in trace.neuron_ids]}
    for key, (attr, _) in _ARRAYS.items():
        array = getattr(trace, attr)
        if len(trace) and not np.isnan(array).all():
            out[key] = _rows(array)
    return out


def _array(data: dict[str, Any], key: str, shape: tuple[int, int]) -> np.ndarray:
    rows = data.get(key)
    if rows is None:
        return np.full(shape, np.nan)
    try:
        array = np.array(rows, dtype=float).reshape(shape)  # None → nan
    except (TypeError, ValueError):
        raise Ens3Error(f"trace: {key!r} is not {shape[0]} rows of {shape[1]} numbers") from None
    return array


def trace_from_dict(data: dict[str, Any], robot: RobotConfig | None = None) -> Trace:
    """A Trace again (absent arrays are NaN), e.g. to write it as CSV with ``Trace.to_csv``.

    ``robot`` gives the wheel base for the wheel positions (docs/design.md §3 default).
    """
    if data.get("format") != FORMAT:
        raise Ens3Error(f"trace: format {data.get('format')!r} is not {FORMAT!r}")
    try:
        steps, ids = int(data["steps"]), [int(i) for i in data["neuron_ids"]]
        widths = {"inputs": int(data["n_inputs"]), "activity": len(ids)}
    except (KeyError, TypeError, ValueError) as exc:
        raise Ens3Error(f"trace: bad or missing field {exc}") from None
    arrays = {attr: _array(data, key, (steps, cols if cols is not None else widths[key]))
              for key, (attr, cols) in _ARRAYS.items()}
    base = (robot or RobotConfig()).wheel_base
    wheels = [wheel_positions(x, y, theta, base) for x, y, theta in arrays["pose"].tolist()]
    left = np.array([w[0] for w in wheels]).reshape(steps, 2)
    right = np.array([w[1] for w in wheels]).reshape(steps, 2)
    return Trace(left_wheel=left, right_wheel=right, neuron_ids=ids, **arrays)
