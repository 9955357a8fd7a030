"""Repositioning an emulated robot on a pty after a bump (issue 38's transfer test through the
real processes: ``ens3 robot-emulator`` in its own process, the robot-worker's routine here)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ens3.common.robot import RobotConfig
from ens3.worker.robot.khepera import KheperaBody
from ens3.worker.robot.protocol import KheperaLink
from ens3.worker.robot.reposition import FRONT, RepositionSettings, reposition
from tests.worker.robot.procs import emulator

SPEEDUP = 20.0
# In the simple world the wall x = 350 (10 mm thick) runs from y = 0 to 380: a robot at
# x = 300 facing +x has its front 17 mm from it, where an episode that bumped ends.
AT_THE_WALL = "300,200,0"


def test_the_next_episode_does_not_start_facing_the_wall(tmp_path: Path) -> None:
    """After a bump, backing off and a small random turn (30°) leave the wall in view of the side sensors; the
    routine turns on until every front IR reads below ``clear_ir``, so the next episode
    starts with nothing in view ahead or beside, as the simulator's starts do."""
    settings = RepositionSettings(min_turn=30, max_turn=30, back_time=0.0)  # something behind: no back-off
    with emulator(tmp_path, "--world", "simple", "--start", AT_THE_WALL, "--seed", "3",
                  speedup=SPEEDUP) as emu, KheperaLink.open(emu.where, timeout=1.0) as link:
        before = max(np.asarray(link.read_proximity())[list(FRONT)])
        assert before > 2 * settings.clear_ir  # the wall is right beside it
        body = KheperaBody(link, RobotConfig(), speedup=SPEEDUP)
        angle = reposition(body, np.random.default_rng(0), settings)
        after = np.asarray(link.read_proximity())[list(FRONT)]
        assert round(abs(math.degrees(angle))) == 30
        assert max(after) < 2 * settings.clear_ir, after  # noise and a late stop: margin
        assert emu.last_speed() == (0, 0)  # and the motors are off
