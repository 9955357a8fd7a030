"""ens3 calibrate against the emulator CLI on a real pseudo-terminal: dropped replies, a link
that gives up, Ctrl-C — the motors end stopped every time (issue 38)."""

from __future__ import annotations

import json
import signal
import subprocess
from pathlib import Path

from tests.worker.robot.procs import ens3_command, read_line

SPEEDUP = "20"


def _emulator(tmp_path: Path, drop_every: int) -> tuple[subprocess.Popen[str], str, Path]:
    robot = tmp_path / "hidden.toml"
    robot.write_text(f"mm_per_unit = 9.1\nir_range = 82.0\n\n[emulator]\ndrop_every = {drop_every}\n")
    log = tmp_path / "d.log"
    proc = subprocess.Popen(ens3_command("robot-emulator", "--robot", str(robot), "--world",
                                         "calibration", "--start", "400,300,0", "--speedup",
                                         SPEEDUP, "--log", str(log)),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return proc, read_line(proc), log


def _last_d(log: Path) -> tuple[int, int]:
    rows = [line.split() for line in log.read_text().splitlines()]
    d = [(int(r[2]), int(r[3])) for r in rows if len(r) == 4 and r[1] == "D"]
    return d[-1]


def _moved(log: Path) -> bool:
    return any(line.split()[2:] != ["0", "0"] for line in log.read_text().splitlines())


def test_dropped_replies_are_recovered_and_the_motors_end_stopped(tmp_path: Path) -> None:
    """Rule: on a link that loses a reply now and then, calibrate re-sends (as the robot
    worker's link does), records the protocol, writes the model and its JSON line; the last
    D the robot got is 0,0."""
    proc, pty, log = _emulator(tmp_path, drop_every=97)
    out = tmp_path / "robot.toml"
    try:
        done = subprocess.run(ens3_command("calibrate", "--port", pty, "--speedup", SPEEDUP,
                                           "--fields", "mm_per_unit", "--timeout", "0.2",
                                           "-o", str(out), "--json"),
                              capture_output=True, text=True, timeout=240)
    finally:
        proc.terminate()
        proc.communicate(timeout=10)
    assert done.returncode == 0, done.stderr
    fit = json.loads(done.stdout.strip().splitlines()[-1])
    assert set(fit) >= {"fitted", "residual_before", "residual_after"}
    assert "mm_per_unit" in out.read_text()
    assert _moved(log) and _last_d(log) == (0, 0)


def test_a_link_that_gives_up_fails_in_one_line_with_the_motors_stopped(tmp_path: Path) -> None:
    """Rule: with no retries, the first lost reply ends calibrate with exit 2 and one line
    that says the motors were stopped; the robot's last D is 0,0 (it was moving before)."""
    proc, pty, log = _emulator(tmp_path, drop_every=400)
    try:
        done = subprocess.run(ens3_command("calibrate", "--port", pty, "--speedup", SPEEDUP,
                                           "--retries", "0", "--timeout", "0.2",
                                           "-o", str(tmp_path / "r.toml")),
                              capture_output=True, text=True, timeout=240)
    finally:
        proc.terminate()
        proc.communicate(timeout=10)
    lines = [line for line in done.stderr.splitlines() if not line.startswith("move ")]
    assert done.returncode == 2
    assert len(lines) == 1 and "no reply" in lines[0] and "motors stopped" in lines[0]
    assert "Traceback" not in done.stderr
    assert _moved(log) and _last_d(log) == (0, 0)
    assert not (tmp_path / "r.toml").exists()


def test_ctrl_c_stops_the_motors(tmp_path: Path) -> None:
    """Rule: SIGINT in the middle of the protocol stops the motors and exits 130 in one line."""
    proc, pty, log = _emulator(tmp_path, drop_every=0)
    cal = subprocess.Popen(ens3_command("calibrate", "--port", pty, "--speedup", "2",
                                        "-o", str(tmp_path / "r.toml")),
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert cal.stderr is not None
        while "approach slowly" not in cal.stderr.readline():
            pass
        cal.send_signal(signal.SIGINT)
        _, err = cal.communicate(timeout=60)
    finally:
        proc.terminate()
        proc.communicate(timeout=10)
    assert cal.returncode == 130
    assert "motors stopped" in err and "Traceback" not in err
    assert _last_d(log) == (0, 0)
