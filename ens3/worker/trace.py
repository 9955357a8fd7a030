"""Per-step records of an episode, for replay pictures and analysis; CSV in and out.

Row t holds what the robot sensed at the start of step t (raw ``proximity``, raw ``light``,
preprocessed ``inputs``), what the network did with it (``activity`` of every non-input
neuron after the update, ``outputs`` = left and right wheel commands), and where that step
took the robot (``pose`` = x mm, y mm, theta rad at the end of the step, with the two wheels'
floor points). Unavailable values (light in an obstacle task, pose of a real robot without
tracking) are NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ens3.common.errors import Ens3Error

N_SENSORS = 8


def wheel_positions(
    x: float, y: float, theta: float, wheel_base: float
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Floor points of the left (+y in the robot frame) and right wheel."""
    half = 0.5 * wheel_base
    dx, dy = -half * math.sin(theta), half * math.cos(theta)
    return (x + dx, y + dy), (x - dx, y - dy)


@dataclass
class Trace:
    """An episode, step by step (arrays of T rows)."""

    pose: np.ndarray  # (T, 3)
    left_wheel: np.ndarray  # (T, 2)
    right_wheel: np.ndarray  # (T, 2)
    proximity: np.ndarray  # (T, 8) raw
    light: np.ndarray  # (T, 8) raw
    inputs: np.ndarray  # (T, m)
    activity: np.ndarray  # (T, n), columns in neuron_ids order
    neuron_ids: list[int]
    outputs: np.ndarray  # (T, 2)

    def __len__(self) -> int:
        return len(self.pose)

    def columns(self) -> list[str]:
        """The CSV header."""
        m = self.inputs.shape[1]
        return (
            ["x", "y", "theta_rad", "left_x", "left_y", "right_x", "right_y"]
            + [f"prox{i}" for i in range(N_SENSORS)]
            + [f"light{i}" for i in range(N_SENSORS)]
            + [f"in{i}" for i in range(m)]
            + [f"act{nid}" for nid in self.neuron_ids]
            + ["out_left", "out_right"]
        )

    def to_csv(self, path: str | Path) -> None:
        """Write one header row naming the columns, then one row per step."""
        table = np.hstack((self.pose, self.left_wheel, self.right_wheel, self.proximity,
                           self.light, self.inputs, self.activity, self.outputs))
        header = "step," + ",".join(self.columns())
        rows = np.column_stack((np.arange(len(self)), table))
        try:
            np.savetxt(path, rows, delimiter=",", header=header, comments="", fmt="%.17g")
        except OSError as exc:
            raise Ens3Error(f"{path}: cannot write: {exc.strerror}") from None

    @classmethod
    def from_csv(cls, path: str | Path) -> Trace:
        """Read a file written by ``to_csv``."""
        try:
            with open(path) as f:
                header = f.readline().strip().split(",")
                rows = np.loadtxt(f, delimiter=",", ndmin=2)
        except (OSError, ValueError) as exc:
            raise Ens3Error(f"{path}: not a trace CSV: {exc}") from None
        if rows.size == 0:
            rows = np.zeros((0, len(header)))
        return cls._from_table(header[1:], rows[:, 1:], str(path))

    @classmethod
    def _from_table(cls, names: list[str], table: np.ndarray, origin: str) -> Trace:
        col = {name: k for k, name in enumerate(names)}

        def take(cols: list[str]) -> np.ndarray:
            missing = [c for c in cols if c not in col]
            if missing:
                raise Ens3Error(f"{origin}: not a trace CSV: no column {missing[0]!r}")
            return table[:, [col[c] for c in cols]]

        inputs = [n for n in names if n.startswith("in") and n[2:].isdigit()]
        acts = [n for n in names if n.startswith("act")]
        return cls(
            pose=take(["x", "y", "theta_rad"]),
            left_wheel=take(["left_x", "left_y"]),
            right_wheel=take(["right_x", "right_y"]),
            proximity=take([f"prox{i}" for i in range(N_SENSORS)]),
            light=take([f"light{i}" for i in range(N_SENSORS)]),
            inputs=take(inputs),
            activity=take(acts),
            neuron_ids=[int(n[3:]) for n in acts],
            outputs=take(["out_left", "out_right"]),
        )


class TraceRecorder:
    """Fills preallocated arrays during an episode; ``finish`` cuts them to the steps run."""

    def __init__(self, steps: int, inputs: int, neuron_ids: list[int], wheel_base: float):
        self._wheel_base = wheel_base
        self._ids = list(neuron_ids)
        nan = np.full
        self._a = {
            "pose": nan((steps, 3), np.nan), "left_wheel": nan((steps, 2), np.nan),
            "right_wheel": nan((steps, 2), np.nan),
            "proximity": nan((steps, N_SENSORS), np.nan),
            "light": nan((steps, N_SENSORS), np.nan), "inputs": nan((steps, inputs), np.nan),
            "activity": nan((steps, len(neuron_ids)), np.nan),
            "outputs": nan((steps, 2), np.nan),
        }

    def record(
        self, t: int, pose: tuple[float, float, float] | None, proximity: np.ndarray,
        light: np.ndarray | None, inputs: np.ndarray, activity: np.ndarray, outputs: np.ndarray,
    ) -> None:
        a = self._a
        if pose is not None:
            a["pose"][t] = pose
            a["left_wheel"][t], a["right_wheel"][t] = wheel_positions(*pose, self._wheel_base)
        a["proximity"][t] = proximity
        if light is not None:
            a["light"][t] = light
        a["inputs"][t] = inputs
        a["activity"][t] = activity
        a["outputs"][t] = outputs[:2]

    def finish(self, steps: int) -> Trace:
        cut = {k: v[:steps].copy() for k, v in self._a.items()}
        return Trace(neuron_ids=self._ids, **cut)
