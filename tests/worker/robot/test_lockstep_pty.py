"""``ens3 robot-emulator --lockstep`` on a pty: simulated time follows the D commands, not the
clock, so a robot-worker late on a loaded machine drives the robot its controller expects."""

from __future__ import annotations

import time
from pathlib import Path

from ens3.worker.robot.protocol import KheperaLink
from tests.worker.robot.procs import emulator

PULSES_PER_STEP = 5 * 100 * 0.1  # 5 units, 1 pulse per 10 ms per unit, dt = 0.1 s


def test_the_world_waits_for_the_next_command(tmp_path: Path) -> None:
    """Each D command is one dt of motion, however long the client takes before the next
    (here 0.3 s, 60 dt at the clock's --speedup 20): two D commands, two steps' pulses."""
    with emulator(tmp_path, "--world", "simple", "--lockstep", speedup=20.0) as emu, \
            KheperaLink.open(emu.where, timeout=1.0) as link:
        link.set_position(0, 0)
        link.set_speed(5, 5)
        time.sleep(0.3)
        assert link.read_position() == (PULSES_PER_STEP, PULSES_PER_STEP)
        link.set_speed(5, 5)
        time.sleep(0.3)
        assert link.read_position() == (2 * PULSES_PER_STEP, 2 * PULSES_PER_STEP)
        link.set_speed(0, 0)
