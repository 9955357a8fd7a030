"""The Khepera I model's numbers (docs/design.md §3), shared by the simulator and the serial bridge.

Sources: Enki's Khepera model (IR response), the K-Team manuals (geometry, speed units),
O. Michel's Khepera Simulator (sensor layout). Millimetres, seconds; angles in degrees here.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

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

    @property
    def speed_mm(self) -> float:
        """Wheel speed at |out| = 1, in mm/s."""
        return self.max_speed * self.mm_per_unit
