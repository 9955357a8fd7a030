"""The Khepera I model's numbers (docs/design.md §3), shared by the simulator and the serial bridge.

Sources: Enki's Khepera model (IR response), the K-Team manuals (geometry, speed units),
O. Michel's Khepera Simulator (sensor layout). Millimetres, seconds; angles in degrees here.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, model_validator

from ens3.common.errors import Ens3Error, parse_toml, read_text, validated

# (x forward, y left, heading) of the 8 IR sensors, mm and degrees; 0-5 front, 6-7 rear.
KHEPERA_IR_LAYOUT: list[tuple[float, float, float]] = [
    (9.5, 23.0, 90.0),
    (18.0, 17.5, 45.0),
    (24.5, 5.5, 0.0),
    (24.5, -5.5, 0.0),
    (18.0, -17.5, -45.0),
    (9.5, -23.0, -90.0),
    (-23.0, -9.5, 180.0),
    (-23.0, 9.5, 180.0),
]


class RobotConfig(BaseModel):
    """Every constant of the robot model, with the defaults of docs/design.md §3."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    radius: float = Field(27.5, gt=0, description="body radius, mm")
    wheel_base: float = Field(52.0, gt=0, description="distance between the wheels, mm")
    dt: float = Field(0.1, gt=0, description="control step, s")
    max_speed: float = Field(10.0, gt=0, description="wheel speed at |out| = 1, speed units")
    mm_per_unit: float = Field(8.0, gt=0, description="1 speed unit in mm/s")
    wheel_noise: tuple[float, float] = Field(
        (0.95, 1.05), description="per-step multiplicative noise on each wheel, U[lo, hi]"
    )
    wheel_bias: float = Field(0.0, ge=-0.5, le=0.5, description="the right wheel runs this "
                              "fraction faster, the left this much slower: × (1 − b, 1 + b)")
    ir_layout: list[tuple[float, float, float]] = Field(
        default_factory=lambda: list(KHEPERA_IR_LAYOUT), max_length=64,
        description="IR sensors: x forward mm, y left mm, heading degrees",
    )
    ir_rays: list[float] = Field(
        default_factory=lambda: [-15.0, 0.0, 15.0], max_length=64, description="ray angles about a heading, deg"
    )
    ir_m: float = 1200.0
    ir_x0: float = -0.9
    ir_c: float = 7.0
    ir_range: float = Field(100.0, gt=0, description="IR range, mm")
    ir_noise_sd: float = Field(20.0, ge=0)
    ir_max: float = 1023.0
    light_dark: float = Field(500.0, description="ambient reading in the dark")
    light_range: float = Field(300.0, gt=0, description="lamps farther than this are not seen, mm")
    light_ref: float = Field(100.0, gt=0, description="a lamp this far straight ahead gives "
                             "1 − 1/e of the full drop (before the range taper), mm")
    light_fov: float = Field(60.0, gt=0, description="half-angle of a light sensor's view, deg")
    light_gain: float = 450.0
    light_floor: float = 50.0
    light_noise: float = Field(0.05, ge=0, description="relative noise, ±")
    bump_ir: float = Field(1000.0, description="any IR reading at or above this is a bump")
    # Per-sensor calibration (``ens3 calibrate``, docs/robot.md): reading = gain·raw + offset,
    # clamped, after the model's own response. None (the default): gain 1, offset 0.
    ir_gains: list[float] | None = Field(None, max_length=64, description="per IR sensor")
    ir_offsets: list[float] | None = Field(None, max_length=64, description="per IR sensor")
    light_gains: list[float] | None = Field(None, max_length=64, description="per light sensor")
    light_offsets: list[float] | None = Field(None, max_length=64, description="per light sensor")
    origin: str | None = Field(None, max_length=300, description="where these numbers come "
                               "from: a robot file's name and sha256 (set when loaded)")

    @model_validator(mode="after")
    def _per_sensor(self) -> RobotConfig:
        for name in ("ir_gains", "ir_offsets", "light_gains", "light_offsets"):
            values = getattr(self, name)
            if values is not None and len(values) != len(self.ir_layout):
                raise ValueError(f"{name}: {len(values)} values for {len(self.ir_layout)} sensors")
        return self

    @property
    def speed_mm(self) -> float:
        """Wheel speed at |out| = 1, in mm/s."""
        return self.max_speed * self.mm_per_unit


EMULATOR_TABLE = "emulator"  # a robot file's table for the emulator's hidden truth


def robot_file_data(path: str | Path) -> dict[str, Any]:
    """A robot TOML file decoded (RobotConfig's fields at the top level; an ``[emulator]``
    table, if any, is the emulator's and is left in)."""
    p = Path(path)
    return parse_toml(read_text(p), str(p))


def file_origin(path: str | Path) -> str:
    """``name sha256:<first 12 hex digits>`` of a robot file: which model a run used."""
    p = Path(path)
    try:
        digest = hashlib.sha256(p.read_bytes()).hexdigest()[:12]
    except OSError as exc:
        raise Ens3Error(f"{p}: cannot read: {exc.strerror}") from None
    return f"{p.name} sha256:{digest}"


def load_robot(path: str | Path, **overrides: Any) -> RobotConfig:
    """The robot model in a TOML file (what ``ens3 calibrate`` writes), with ``origin`` set to
    its name and hash. An ``[emulator]`` table (the emulator's hidden truth) is ignored here."""
    data = robot_file_data(path)
    data.pop(EMULATOR_TABLE, None)
    data.pop("origin", None)  # the file's own hash says where it comes from
    data.update(overrides)
    data["origin"] = file_origin(path)
    return validated(RobotConfig, data, str(path))


def resolve_robot_file(section: Any, base: Path) -> Any:
    """An experiment's ``[robot]`` table with ``file = "robot.toml"`` (relative to ``base``,
    the experiment's folder) replaced by that file's model; other keys of the table override
    the file's. Anything else is returned as it is."""
    if not isinstance(section, dict) or "file" not in section:
        return section
    rest = dict(section)
    name = rest.pop("file")
    if not isinstance(name, str) or not name:
        raise Ens3Error("robot.file: expected the path of a robot TOML file")
    path = Path(name) if Path(name).is_absolute() else base / name
    if not path.is_file():
        raise Ens3Error(f"robot.file: {path}: no such file")
    return load_robot(path, **rest).model_dump(mode="json")


def model_name(robot: dict[str, Any] | RobotConfig | None) -> str:
    """Which model a run was evolved with: the file's origin, ``default``, or ``inline``."""
    if robot is None:
        return "default"
    data = robot.model_dump(mode="json") if isinstance(robot, RobotConfig) else robot
    if data.get("origin"):
        return str(data["origin"])
    try:
        given = RobotConfig.model_validate(data)
    except ValueError:
        return "inline"
    return "default" if given == RobotConfig() else "inline"
