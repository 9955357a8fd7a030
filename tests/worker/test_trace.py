"""Episode traces: shapes, wheel positions, and the CSV round trip."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ens3.common.errors import Ens3Error
from ens3.common.robot import RobotConfig
from ens3.common.task import TaskConfig
from ens3.common.world import load_world
from ens3.worker.evaluate import evaluate_episode
from ens3.worker.trace import Trace

from .networks import braitenberg


def _trace(steps: int = 60) -> Trace:
    result = evaluate_episode(braitenberg(), load_world("simple"), RobotConfig(), TaskConfig(), 3,
                              steps=steps, trace=True)
    assert result.trace is not None
    return result.trace


def test_trace_shapes_and_wheels() -> None:
    """T rows per array; the wheels lie half a wheel base either side of the pose."""
    tr = _trace()
    assert tr.pose.shape == (60, 3) and tr.proximity.shape == (60, 8)
    assert tr.inputs.shape == (60, 8) and tr.outputs.shape == (60, 2)
    assert tr.activity.shape == (60, 2) and tr.neuron_ids == [8, 9]
    assert np.allclose(np.hypot(*(tr.left_wheel - tr.right_wheel).T), 52.0)
    assert np.allclose((tr.left_wheel + tr.right_wheel) / 2, tr.pose[:, :2])
    assert np.isnan(tr.light).all()  # the obstacle task does not read light


def test_csv_round_trip(tmp_path: Path) -> None:
    """to_csv writes a header naming the columns; from_csv reads back the same numbers."""
    tr = _trace()
    path = tmp_path / "t.csv"
    tr.to_csv(path)
    header = path.read_text().splitlines()[0].split(",")
    assert header[:4] == ["step", "x", "y", "theta_rad"] and "act9" in header
    back = Trace.from_csv(path)
    assert back.neuron_ids == tr.neuron_ids
    for name in ("pose", "left_wheel", "proximity", "inputs", "activity", "outputs"):
        assert np.array_equal(getattr(back, name), getattr(tr, name)), name
    assert np.isnan(back.light).all()


def test_from_csv_rejects_other_files(tmp_path: Path) -> None:
    """A CSV without the trace columns is a clear Ens3Error."""
    path = tmp_path / "x.csv"
    path.write_text("a,b\n1,2\n")
    with pytest.raises(Ens3Error, match=r"x\.csv: not a trace CSV: no column 'x'"):
        Trace.from_csv(path)
