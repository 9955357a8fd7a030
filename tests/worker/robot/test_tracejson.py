"""Episode traces as compact JSON dicts and back (ens3/worker/robot/tracejson.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ens3.common.errors import Ens3Error
from ens3.worker.robot.tracejson import FORMAT, trace_from_dict, trace_to_dict
from ens3.worker.trace import Trace, TraceRecorder


def _trace(steps: int, seed: int = 0, pose: bool = False, light: bool = False) -> Trace:
    """A made-up episode: integer raw readings, activities and commands in (−1, 1)."""
    rng = np.random.default_rng(seed)
    recorder = TraceRecorder(steps, 8, [8, 9, 12], wheel_base=52.0)
    for t in range(steps):
        recorder.record(
            t, (10.0 * t, 5.0, 0.1 * t) if pose else None,
            rng.integers(0, 1024, 8).astype(float),
            rng.integers(50, 500, 8).astype(float) if light else None,
            rng.uniform(-1, 1, 8), rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 2))
    return recorder.finish(steps)


def test_a_robot_trace_leaves_out_what_a_robot_cannot_know() -> None:
    """No pose (no tracking) and no light (obstacle task): those keys are absent, not nulls."""
    d = trace_to_dict(_trace(5))
    assert d["format"] == FORMAT and d["steps"] == 5 and d["n_inputs"] == 8
    assert d["neuron_ids"] == [8, 9, 12]
    assert set(d) == {"format", "steps", "n_inputs", "neuron_ids", "proximity", "inputs",
                      "activity", "outputs"}


def test_values_are_compact() -> None:
    """Raw readings are integers; the rest is rounded to 4 decimals; strict JSON takes it."""
    d = trace_to_dict(_trace(3, light=True))
    assert all(isinstance(v, int) for row in d["proximity"] + d["light"] for v in row)
    assert all(round(v, 4) == v for row in d["activity"] for v in row)
    json.dumps(d, allow_nan=False)


@settings(max_examples=20, deadline=None)
@given(steps=st.integers(0, 40), seed=st.integers(0, 2**31), pose=st.booleans(),
       light=st.booleans())
def test_round_trip(steps: int, seed: int, pose: bool, light: bool) -> None:
    """Back from JSON, a trace equals the original to the 4th decimal; absent arrays are NaN."""
    original = _trace(steps, seed, pose, light)
    back = trace_from_dict(json.loads(json.dumps(trace_to_dict(original))))
    assert len(back) == steps and back.neuron_ids == original.neuron_ids
    for name in ("pose", "left_wheel", "right_wheel", "proximity", "light", "inputs",
                 "activity", "outputs"):
        a, b = getattr(original, name), getattr(back, name)
        assert a.shape == b.shape, name
        np.testing.assert_allclose(b, a, atol=1e-3, err_msg=name)  # NaN where NaN


def test_a_bad_dict_is_one_line() -> None:
    """A wrong format or a ragged array is an Ens3Error naming it."""
    good = trace_to_dict(_trace(2))
    with pytest.raises(Ens3Error, match="format"):
        trace_from_dict({**good, "format": "csv"})
    with pytest.raises(Ens3Error, match="'outputs' is not 2 rows of 2 numbers"):
        trace_from_dict({**good, "outputs": [[0.1]]})
    with pytest.raises(Ens3Error, match="neuron_ids"):
        trace_from_dict({k: v for k, v in good.items() if k != "neuron_ids"})
