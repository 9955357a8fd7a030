"""Sensor models: Enki's IR response, the 3-ray combination, the ambient-light model."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ens3.common.robot import RobotConfig
from ens3.worker.sim import kernels
from ens3.worker.sim.sensors import IRModel, LightModel, SensorLayout, bearing, lamp_drop

ROBOT = RobotConfig()
IR = IRModel(ROBOT)


def enki(x_cm: float) -> float:
    """F(x) = m(c − x0²)/(x² − 2·x0·x + c) with m = 1200, x0 = −0.9, c = 7, written out."""
    m, x0, c = 1200.0, -0.9, 7.0
    return m * (c - x0**2) / (x_cm**2 - 2 * x0 * x_cm + c)


@pytest.mark.parametrize("mm", [0.0, 2.0, 10.0, 25.0, 50.0, 99.9, 100.0])
def test_ir_response_is_enkis_formula(mm: float) -> None:
    """Within range the response is F(x) with x in centimetres."""
    assert IR.response(mm) == pytest.approx(enki(mm / 10))


def test_ir_response_known_values() -> None:
    """F(0) = 1061.1, F(1 cm) = 758.0, F(10 cm) = 59.4, and 0 beyond 10 cm or for no hit."""
    assert IR.response(0.0) == pytest.approx(1061.14, abs=0.01)
    assert IR.response(10.0) == pytest.approx(757.96, abs=0.01)
    assert IR.response(100.0) == pytest.approx(59.42, abs=0.01)
    assert IR.response(100.5) == 0.0
    assert IR.response(math.inf) == 0.0


@given(st.lists(st.one_of(st.floats(0, 1), st.just(math.inf)), min_size=24, max_size=24),
       st.lists(st.floats(-100, 100), min_size=8, max_size=8))
def test_readings_are_strongest_ray_plus_noise_clamped(fractions: list[float],
                                                       noise: list[float]) -> None:
    """Each sensor reads max over its 3 rays of F, plus its noise, clamped to 0..1023."""
    got = IR.readings(fractions, noise)
    for i in range(8):
        rays = [IR.response(f * ROBOT.ir_range) for f in fractions[3 * i: 3 * i + 3]]
        want = min(1023.0, max(0.0, max(rays) + noise[i]))
        assert got[i] == pytest.approx(want, abs=1e-9)


def test_layout_rays() -> None:
    """24 rays of 100 mm, 3 per sensor at heading −15°, 0°, +15°, from the sensor position."""
    layout = SensorLayout(ROBOT)
    starts, ends = layout.rays[:24], layout.rays[24:]
    assert np.allclose(np.hypot(*(ends - starts).T), 100.0)
    # sensor 2 faces forward from (24.5, 5.5): its middle ray points along +x
    assert np.allclose(starts[7], (24.5, 5.5)) and np.allclose(ends[7], (124.5, 5.5))
    angle = math.degrees(math.atan2(*(ends[6] - starts[6])[::-1]))
    assert angle == pytest.approx(-15.0)


def test_rays_placed_at_a_pose_are_rotated_and_shifted() -> None:
    """Placing the rays at a pose (the kernels' ``_place``) is a rotation by theta and a
    shift by (x, y)."""
    layout = SensorLayout(ROBOT)
    px, py = np.empty(len(layout.rays)), np.empty(len(layout.rays))
    c, s = math.cos(0.7), math.sin(0.7)
    kernels._place(np.ascontiguousarray(layout.rays), 100.0, 200.0, c, s, px, py)
    want = layout.rays @ np.array([[c, s], [-s, c]]) + (100.0, 200.0)
    assert np.allclose(np.column_stack((px, py)), want)


LIGHT = LightModel(ROBOT)


def response(d: float, deg: float) -> float:
    """The documented lamp response, written out: 450·(1 − exp(−E)),
    E = cos(1.5·angle)·(100/d)²·(1 − (d/300)²)."""
    e = math.cos(1.5 * math.radians(deg)) * (100 / max(d, 1.0)) ** 2 * (1 - (d / 300) ** 2)
    return 450 * (1 - math.exp(-e))


@pytest.mark.parametrize(("d", "deg"), [(0.0, 0.0), (100.0, 0.0), (100.0, 30.0), (200.0, -45.0)])
def test_light_drop_formula(d: float, deg: float) -> None:
    """A visible lamp lowers 500 by the saturating inverse-square response, floored at 50."""
    want = max(50.0, 500.0 - response(d, deg))
    assert LIGHT.reading(LIGHT.drop(d, math.radians(deg)), 1.0) == pytest.approx(want)


def test_light_is_bright_only_near_a_lamp_and_saturates() -> None:
    """Head-on: full drop (reading 50) at the lamp, most of it at 50 mm, 59 % at 100 mm, about
    the noise (5 %) at 250 mm; nothing at the range; arrays give the same numbers as floats."""
    assert LIGHT.reading(LIGHT.drop(0.0, 0.0), 1.0) == 50.0
    assert LIGHT.drop(50.0, 0.0) / 450 > 0.97
    assert LIGHT.drop(100.0, 0.0) / 450 == pytest.approx(0.589, abs=1e-3)
    assert LIGHT.drop(250.0, 0.0) / 450 < 0.05
    assert LIGHT.drop(299.9, 0.0) == pytest.approx(0.0, abs=0.5)
    d, a = np.array([30.0, 100.0, 200.0]), np.radians([0.0, 20.0, -40.0])
    want = [LIGHT.drop(x, y) for x, y in zip(d, a, strict=True)]
    assert np.allclose(lamp_drop(d, a, LIGHT), want)


def test_light_noise_floor_and_sum() -> None:
    """Noise multiplies the reading; drops of two lamps add; the floor is 50."""
    assert LIGHT.reading(0.0, 1.04) == pytest.approx(520.0)
    assert LIGHT.reading(LIGHT.drop(100.0, 0.0), 1.05) == pytest.approx(
        1.05 * (500 - response(100.0, 0.0)))
    assert LIGHT.reading(2 * LIGHT.drop(0.0, 0.0), 1.0) == 50.0


def test_light_range_and_field_of_view() -> None:
    """A lamp is seen only within 300 mm and ±60° of the sensor's heading."""
    assert LIGHT.sees(100.0, math.radians(59.0)) and LIGHT.sees(299.0, 0.0)
    assert not LIGHT.sees(100.0, math.radians(61.0)) and not LIGHT.sees(301.0, 0.0)
    assert LIGHT.drop(100.0, math.radians(60.0)) == pytest.approx(0.0, abs=1e-9)


def test_bearing_wraps() -> None:
    """Bearings are measured off the heading and wrapped into [−180°, 180°)."""
    assert math.degrees(bearing(1.0, 0.0, math.radians(59.0))) == pytest.approx(-59.0)
    assert math.degrees(bearing(-1.0, 0.01, 0.0)) == pytest.approx(179.43, abs=0.01)
    assert math.degrees(bearing(0.0, 1.0, math.radians(-150.0))) == pytest.approx(-120.0)
