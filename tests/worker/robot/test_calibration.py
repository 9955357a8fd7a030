"""ens3 calibrate: the protocol recorded from an emulated robot with hidden parameters, and the
fit that recovers them (issue 38).

The recordings come from the emulator's own firmware (:class:`EmulatedKhepera` with the hidden
truth of :class:`EmulatedReality`) through the real codec and :class:`KheperaLink`, in
simulated time (``ens3/worker/robot/virtual.py``): no pty, no clock, the same numbers every time.
The pty tests of the protocol are in test_calibrate_pty.py.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest

from ens3.common.errors import Ens3Error
from ens3.common.robot import RobotConfig
from ens3.common.world import World, load_world
from ens3.worker.robot import calibfit
from ens3.worker.robot.calibration import START, Recording, record
from ens3.worker.robot.emulator import EmulatedKhepera
from ens3.worker.robot.protocol import KheperaLink
from ens3.worker.robot.reality import EmulatedReality, RealBody
from ens3.worker.robot.virtual import VirtualPort, VirtualTime
from ens3.worker.sim.khepera import SimBody

BENCH = load_world("calibration")
NO_LAMP = World.model_validate({**BENCH.model_dump(mode="json"), "name": "no lamp", "lights": []})
REALITY = EmulatedReality(ir_gain=[1.1, 0.9, 1.05, 0.95, 1.2, 0.85, 1.0, 1.1],
                          ir_offset=[10, -5, 20, 0, 15, 5, -10, 30],
                          light_offset=[10, -20, 0, 15, -10, 5, 0, -15], wheel_scale=(0.99, 1.01))
KEY = ("mm_per_unit", "ir_range", "light_range")


def recorded(world: World, hidden: dict[str, float], reality: EmulatedReality = REALITY,
             seed: int = 5) -> Recording:
    """The protocol on an emulated robot with these hidden fields, in simulated time."""
    robot = RobotConfig(max_speed=127, **hidden)
    x, y, theta = START
    body = RealBody(SimBody(world, robot, np.random.default_rng(seed),
                            (x, y, math.radians(theta))), reality)
    emulator = EmulatedKhepera(body, drop_every=reality.drop_every)
    clock = VirtualTime(emulator)
    return record(KheperaLink(VirtualPort(emulator)), clock=clock.clock, sleep=clock.sleep)


@cache
def hidden_recording() -> Recording:
    return recorded(BENCH, {"mm_per_unit": 9.1, "ir_range": 82.0, "light_range": 370.0})


@pytest.mark.parametrize("hidden", [
    {"mm_per_unit": 9.1, "ir_range": 82.0, "light_range": 370.0},
    {"mm_per_unit": 6.0, "ir_range": 200.0, "light_range": 300.0},  # ir_range at its bound
], ids=["inside", "at-bounds"])
def test_fit_recovers_hidden_parameters(hidden: dict[str, float]) -> None:
    """Rule: from an emulated robot's traces (its gains, offsets and wheel scales unknown to
    the model) the fit puts mm_per_unit, ir_range and light_range within 10 % of the hidden
    values, a value at its bound too, and the residual after is at most 0.2× the one before."""
    rec = hidden_recording() if hidden["ir_range"] == 82.0 else recorded(BENCH, hidden)
    done = calibfit.fit(rec, BENCH, restarts=0)  # every field: the wheels' bias too
    for name in KEY:
        assert done.fitted[name] == pytest.approx(hidden[name], rel=0.10), name
        lo, hi = calibfit.FIELDS[name]
        assert lo <= done.fitted[name] <= hi
        assert math.isfinite(done.sd[name])
    assert done.residual_after <= 0.2 * done.residual_before
    assert done.robot.ir_gains is not None and len(done.robot.ir_gains) == 8


def test_fit_is_deterministic_under_a_seed() -> None:
    """Rule: the same recording and seed give the same fit, field for field."""
    rec = hidden_recording()
    first = calibfit.fit(rec, BENCH, fields=["mm_per_unit", "wheel_bias"], seed=3, restarts=1)
    again = calibfit.fit(rec, BENCH, fields=["mm_per_unit", "wheel_bias"], seed=3, restarts=1)
    assert first.summary() == again.summary()
    assert first.robot == again.robot


def test_a_field_the_traces_cannot_identify_is_refused_in_one_line() -> None:
    """Rule: asked for a field the traces cannot identify (no lamp in the world: light_range)
    the fit refuses in one line that names the field."""
    rec = recorded(NO_LAMP, {"mm_per_unit": 9.1})
    with pytest.raises(calibfit.Unidentifiable) as err:
        calibfit.fit(rec, NO_LAMP, fields=["mm_per_unit", "light_range"])
    message = str(err.value)
    assert message.startswith("light_range:") and "\n" not in message
    assert "no lamp" in message


def test_a_lamp_never_seen_makes_the_light_fields_unidentifiable() -> None:
    """Rule: a lamp in the world that no light sensor saw (light_range too short to reach
    the robot anywhere on the protocol) identifies no light field; the IR and odometry
    fields stay identifiable."""
    rec = recorded(BENCH, {"light_range": 100.0})
    blind = calibfit.unidentifiable(rec, BENCH)
    assert set(blind) == {"light_range", "light_ref"}
    assert "saw the lamp" in blind["light_range"]


def test_a_field_not_asked_for_is_left_with_a_note() -> None:
    """Rule: by default the fit takes every field it can identify and leaves the others at
    their values, with a note naming each (no lamp: the light fields)."""
    rec = recorded(NO_LAMP, {"mm_per_unit": 9.1})
    done = calibfit.fit(rec, NO_LAMP, restarts=0)
    assert set(done.notes) >= {"light_range", "light_ref"}
    assert "no lamp" in done.notes["light_range"]
    assert done.robot.light_range == RobotConfig().light_range
    assert "light_range" not in done.fitted
    assert done.fitted["mm_per_unit"] == pytest.approx(9.1, rel=0.10)


def test_unknown_field_and_moving_world_are_one_line_errors() -> None:
    """Rule: a field calibrate does not fit, and a world that does not stand still, are
    refused in one line naming them."""
    rec = hidden_recording()
    with pytest.raises(Ens3Error, match=r"^--fields: radius is not a field"):
        calibfit.fit(rec, BENCH, fields=["radius"])
    moving = World.model_validate({**BENCH.model_dump(mode="json"), "cylinders": [
        {"center": [150, 150], "radius": 30, "movable": True}]})
    with pytest.raises(Ens3Error, match="stands still"):
        calibfit.fit(rec, moving)


def test_the_counters_not_the_clock_place_each_sample() -> None:
    """Rule: a recording replays by its wheel counters: a sample taken late (a slow link)
    gets as many steps as the counters say, so the replay of the true model matches what
    the robot read to the noise (RMS residual near 1 noise unit)."""
    rec = hidden_recording()
    truth = RobotConfig(mm_per_unit=9.1, ir_range=82.0, light_range=370.0, wheel_bias=0.01,
                        ir_gains=REALITY.ir_gain, ir_offsets=REALITY.ir_offset,
                        light_offsets=REALITY.light_offset)
    problem = calibfit._Problem(rec, BENCH, truth, START)
    problem.exact = True
    assert calibfit.rms(problem.residuals(truth, calibrate=False)) < 1.3
    default = calibfit.rms(problem.residuals(RobotConfig(), calibrate=False))
    assert default > 3.0


def test_a_recording_round_trips_and_bad_files_are_one_line(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Rule: a saved recording loads back equal; a file that is not one is one Ens3Error line."""
    rec = hidden_recording()
    path = tmp_path / "trace.json"
    rec.save(path)
    back = Recording.load(path)
    assert np.array_equal(back.ir, rec.ir) and back.moves == rec.moves
    path.write_text('{"format": "other"}')
    with pytest.raises(Ens3Error, match="not a calibration trace") as err:
        Recording.load(path)
    assert "\n" not in str(err.value)


def test_robot_toml_holds_what_differs_from_the_default() -> None:
    """Rule: the written robot file holds the fitted fields and reads back as the same model."""
    from ens3.common.errors import parse_toml

    robot = RobotConfig(mm_per_unit=9.25, ir_gains=[1.0] * 8, wheel_bias=0.01)
    text = calibfit.robot_toml(robot, "a header")
    assert text.startswith("# a header\n")
    assert RobotConfig.model_validate(parse_toml(text, "t")) == robot
