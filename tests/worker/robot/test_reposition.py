"""Repositioning between real-robot episodes (ens3/worker/robot/reposition.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from ens3.common.robot import RobotConfig
from ens3.worker.robot.emulator import EmulatedKhepera
from ens3.worker.robot.protocol import KheperaLink
from ens3.worker.robot.reposition import RepositionSettings, reposition, turn_steps
from tests.worker.robot.fakes import ScriptedPort
from tests.worker.robot.test_emulator import EmulatorPort, FakeBody


def test_backs_off_turns_then_stops() -> None:
    """Reverse for back_time, turn on the spot in one direction, and end with a stop."""
    body = FakeBody()
    settings = RepositionSettings(back_time=0.5, min_turn=90, max_turn=90)
    angle = reposition(body, np.random.default_rng(1), settings)
    assert abs(angle) == pytest.approx(math.pi / 2)
    back, turn = body.wheels[:5], body.wheels[5:]
    assert back == [(-0.5, -0.5)] * 5
    assert len(turn) == turn_steps(angle, settings, body.config) > 0
    assert len(set(turn)) == 1 and turn[0][0] == -turn[0][1]
    assert (turn[0][1] > 0) == (angle > 0)  # counter-clockwise: right wheel forward
    assert body.advances == len(body.wheels) and body.stops == 1


def test_turn_steps_follow_the_kinematics() -> None:
    """Turning by π at v = 40 mm/s on a 52 mm wheel base takes π·26/40 s ≈ 20 steps of 0.1 s."""
    robot = RobotConfig()
    assert turn_steps(math.pi, RepositionSettings(turn_speed=0.5), robot) == round(
        math.pi * 26 / 40 / 0.1
    )


def test_angles_are_random_within_bounds_and_reproducible() -> None:
    """The angle lies in ±[min_turn, max_turn]; both signs occur; the same seed repeats it."""
    settings = RepositionSettings(back_time=0, min_turn=20, max_turn=60)
    angles = [reposition(FakeBody(), np.random.default_rng(s), settings) for s in range(40)]
    assert all(20 <= abs(math.degrees(a)) <= 60 for a in angles)
    assert min(angles) < 0 < max(angles)
    again = reposition(FakeBody(), np.random.default_rng(7), settings)
    assert again == angles[7]


def test_an_obstacle_behind_cuts_the_back_off_short() -> None:
    """When a rear IR reads at least rear_stop, the robot does not reverse at all (it only
    drives forward, away from it)."""
    body = FakeBody(proximity=[0, 0, 0, 0, 0, 0, 900, 0])
    settings = RepositionSettings(back_time=1.0, min_turn=0, max_turn=0)
    reposition(body, np.random.default_rng(0), settings)
    assert all(left > 0 and right > 0 for left, right in body.wheels) and body.stops == 1


def test_stops_even_when_driving_fails() -> None:
    """A failure in the middle still ends with a stop command."""
    port = ScriptedPort([b"n,0,0,0,0,0,0,0,0\r\n", b"d\r\n", RuntimeError("boom"), b"d\r\n"])
    with pytest.raises(RuntimeError):
        reposition(KheperaLink(port), np.random.default_rng(0), robot=RobotConfig(dt=0.001))
    assert port.written[-1] == b"D,0,0\n"


def test_works_on_a_link() -> None:
    """Given a KheperaLink it drives the robot through D commands and leaves it stopped."""
    emu = EmulatedKhepera(FakeBody())
    settings = RepositionSettings(back_time=0.003, min_turn=10, max_turn=10)
    reposition(KheperaLink(EmulatorPort(emu)), np.random.default_rng(3), settings,
               robot=RobotConfig(dt=0.001))  # fmt: skip
    speeds = [entry[1:] for entry in emu.speed_log]
    assert speeds[:3] == [(-5, -5)] * 3 and speeds[-1] == (0, 0) and len(speeds) > 4


def test_settings_are_checked() -> None:
    """min_turn above max_turn is refused."""
    with pytest.raises(ValidationError, match="min_turn"):
        RepositionSettings(min_turn=90, max_turn=10)


def test_something_close_behind_is_driven_away_from() -> None:
    """A rear IR still high after the turns (the back-off ended against a wall): the robot
    drives forward, for at most back_time, since its front is clear."""
    body = FakeBody(proximity=[0, 0, 0, 0, 0, 0, 900, 0])
    settings = RepositionSettings(back_time=0.5, min_turn=0, max_turn=0)
    reposition(body, np.random.default_rng(0), settings)
    assert body.wheels == [(0.5, 0.5)] * 5 and body.stops == 1
