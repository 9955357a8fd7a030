"""The emulator's hidden truth: a Khepera that is not the model (docs/robot.md, "Calibration").

``ens3 robot-emulator --robot ROBOT.toml`` plays a robot whose physical parameters are the file's
(any :class:`RobotConfig` field at the top level) plus what the model lacks, in the file's
``[emulator]`` table (:class:`EmulatedReality`): a gain and an offset on every sensor, a scale on
each wheel, a delay before every reply, and (for tests of the link) replies dropped on purpose.
:class:`RealBody` wraps the simulated body with these, so the emulator's readings and motion
differ from any simulation of the model, as a real robot's do.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from ens3.common.errors import Ens3Error, validated
from ens3.common.robot import EMULATOR_TABLE, RobotConfig, robot_file_data
from ens3.worker.body import Body, Pose


class EmulatedReality(BaseModel):
    """What the emulated robot does that the model does not (each default: no difference)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    ir_gain: list[float] | None = Field(None, min_length=1, max_length=64,
                                      description="per IR sensor")
    ir_offset: list[float] | None = Field(None, min_length=1, max_length=64,
                                      description="per IR sensor")
    light_gain: list[float] | None = Field(None, min_length=1, max_length=64,
                                      description="per light sensor")
    light_offset: list[float] | None = Field(None, min_length=1, max_length=64,
                                      description="per light sensor")
    wheel_scale: tuple[float, float] = Field(
        (1.0, 1.0), description="actual ÷ commanded speed, left and right wheel")
    latency: float = Field(0.0, ge=0, le=1, description="seconds before every reply")
    drop_every: int = Field(0, ge=0, le=1_000_000,
                            description="drop the reply to every n-th command (0: never)")


def load_emulated_robot(path: str | Path) -> tuple[RobotConfig, EmulatedReality]:
    """The model fields and the ``[emulator]`` table of a robot file, each validated."""
    data = robot_file_data(path)
    hidden = data.pop(EMULATOR_TABLE, {})
    data.pop("origin", None)
    robot = validated(RobotConfig, data, str(path))
    reality = validated(EmulatedReality, hidden, f"{path}: [{EMULATOR_TABLE}]")
    for name in ("ir_gain", "ir_offset", "light_gain", "light_offset"):
        values = getattr(reality, name)
        if values is not None and len(values) != len(robot.ir_layout):
            raise Ens3Error(f"{path}: [{EMULATOR_TABLE}] {name}: {len(values)} values for "
                            f"{len(robot.ir_layout)} sensors")
    return robot, reality


def _affine(raw: np.ndarray, gain: list[float] | None, offset: list[float] | None) -> np.ndarray:
    out = np.asarray(raw, dtype=float)
    if gain is not None:
        out = out * np.asarray(gain)
    if offset is not None:
        out = out + np.asarray(offset)
    return out


class RealBody:
    """A :class:`Body` with the realities of ``reality`` on top of ``body`` (a SimBody)."""

    def __init__(self, body: Body, reality: EmulatedReality) -> None:
        self.body = body
        self.config = body.config
        self.reality = reality

    def read_proximity(self) -> np.ndarray:
        r = self.reality
        return _affine(self.body.read_proximity(), r.ir_gain, r.ir_offset)

    def read_light(self) -> np.ndarray:
        r = self.reality
        return _affine(self.body.read_light(), r.light_gain, r.light_offset)

    def set_wheel_speeds(self, left: float, right: float) -> None:
        scale_left, scale_right = self.reality.wheel_scale
        self.body.set_wheel_speeds(left * scale_left, right * scale_right)

    def advance(self) -> None:
        self.body.advance()

    def touching(self) -> bool:
        return self.body.touching()

    def pose(self) -> Pose | None:
        return self.body.pose()

    def stop(self) -> None:
        self.body.stop()
