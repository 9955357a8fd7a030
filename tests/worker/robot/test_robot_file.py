"""Robot files (what ens3 calibrate writes) in experiments, the API and reports (issue 38)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ens3.common.errors import Ens3Error
from ens3.common.experiment import load_experiment
from ens3.common.robot import RobotConfig, load_robot, model_name
from ens3.common.world import load_world
from ens3.worker.sim.khepera import SimBody

EXPERIMENT = """name = "x"
[robot]
file = "models/robot.toml"
ir_noise_sd = 5.0
[[stages]]
world = "simple"
"""


def test_an_experiment_reads_its_robot_file_relative_to_itself(tmp_path: Path) -> None:
    """Rule: [robot] file is relative to the experiment; the table's other keys override the
    file's; the stored model names the file and its hash."""
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "robot.toml").write_text("mm_per_unit = 9.5\nir_noise_sd = 30.0\n"
                                                    "[emulator]\nlatency = 0.1\n")
    (tmp_path / "exp.toml").write_text(EXPERIMENT)
    exp = load_experiment(tmp_path / "exp.toml")
    assert exp.robot.mm_per_unit == 9.5 and exp.robot.ir_noise_sd == 5.0
    assert exp.robot.origin is not None and exp.robot.origin.startswith("robot.toml sha256:")
    assert model_name(exp.robot.model_dump(mode="json")) == exp.robot.origin


def test_a_missing_or_bad_robot_file_is_one_line(tmp_path: Path) -> None:
    """Rule: a robot file that is missing, or has a bad field, is one line naming it."""
    (tmp_path / "exp.toml").write_text(EXPERIMENT)
    with pytest.raises(Ens3Error, match=r"robot.file: .*no such file") as err:
        load_experiment(tmp_path / "exp.toml")
    assert "\n" not in str(err.value)
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "robot.toml").write_text("mm_per_unit = -1\n")
    with pytest.raises(Ens3Error, match="mm_per_unit"):
        load_experiment(tmp_path / "exp.toml")


def test_model_names_default_and_inline() -> None:
    """Rule: a run's model is named default (RobotConfig's), inline (edited numbers) or by
    its file's origin."""
    assert model_name(RobotConfig().model_dump(mode="json")) == "default"
    assert model_name(None) == "default"
    assert model_name(RobotConfig(mm_per_unit=9.0).model_dump(mode="json")) == "inline"


def test_per_sensor_gains_and_offsets_apply_in_the_simulator(tmp_path: Path) -> None:
    """Rule: a model's ir_gains/ir_offsets scale and shift each raw reading (then clamp);
    without them the readings are the default model's, bit for bit."""
    world = load_world("simple")
    start = (500.0, 500.0, 0.0)
    plain = SimBody(world, RobotConfig(), np.random.default_rng(1), start).read_proximity()
    calibrated = RobotConfig(ir_gains=[2.0] * 8, ir_offsets=[5.0] * 8)
    scaled = SimBody(world, calibrated, np.random.default_rng(1), start).read_proximity()
    assert np.allclose(scaled, np.clip(plain * 2.0 + 5.0, 0, 1023))
    path = tmp_path / "r.toml"
    path.write_text("ir_gains = [2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0]\n")
    assert load_robot(path).ir_gains == [2.0] * 8
    with pytest.raises(ValueError, match="ir_gains: 3 values for 8 sensors"):
        RobotConfig(ir_gains=[1.0, 1.0, 1.0])
