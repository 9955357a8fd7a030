"""The bridge against the emulator as a separate process, over a real pty and over TCP."""

from __future__ import annotations

import signal
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from ens3.cli.main import main
from ens3.common.robot import RobotConfig
from ens3.worker.robot.khepera import KheperaBody
from ens3.worker.robot.protocol import KheperaLink, LinkError
from tests.worker.robot.procs import Emulator, emulator, wait_for


@pytest.fixture(scope="module")
def pty_emu(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Emulator]:
    """An emulator on a pty, shared by the tests that leave it running."""
    with emulator(tmp_path_factory.mktemp("pty")) as emu:
        yield emu


@pytest.fixture(scope="module")
def tcp_emu(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Emulator]:
    """An emulator on TCP, shared likewise."""
    with emulator(tmp_path_factory.mktemp("tcp"), "--tcp", "0") as emu:
        yield emu


def _exercise(link: KheperaLink, emu: Emulator) -> None:
    """Every command once; the wheels turn while D is in force; stop at the end."""
    since = len(emu.speeds())
    assert link.version()[0] == "5.02"
    link.set_position(0, 0)
    link.set_speed(3, -3)
    assert link.read_speed() == (3, -3)
    assert wait_for(lambda: link.read_position()[0] > 0)  # simulated time runs
    left, right = link.read_position()
    assert left > 0 > right
    assert all(0 <= v <= 1023 for v in link.read_proximity())
    assert all(0 <= v <= 1023 for v in link.read_light())
    link.led(0, 1)
    link.set_speed(0, 0)
    assert emu.speeds(since) == [(3, -3), (0, 0)]


def test_bridge_over_a_real_pty(pty_emu: Emulator) -> None:
    """pyserial opens the emulator's /dev/pts path like a serial device; all commands work."""
    assert pty_emu.where.startswith("/dev/")
    with KheperaLink.open(pty_emu.where, timeout=2.0) as link:
        _exercise(link, pty_emu)


def test_bridge_over_tcp(tcp_emu: Emulator) -> None:
    """The same over socket://127.0.0.1:PORT; a second client is served after the first."""
    assert tcp_emu.where.startswith("socket://127.0.0.1:")
    with KheperaLink.open(tcp_emu.where, timeout=2.0) as link:
        _exercise(link, tcp_emu)
    with KheperaLink.open(tcp_emu.where, timeout=2.0) as again:
        assert again.read_speed() == (0, 0)


def test_pty_survives_a_reopen_and_error_lines(pty_emu: Emulator) -> None:
    """A stale `z,Protocol error` line in the input is skipped by the retrying link; the
    device can be closed and opened again."""
    with KheperaLink.open(pty_emu.where, timeout=2.0) as link:
        link.port.write(b"Q,1\n")  # the firmware answers junk with an error line
        assert wait_for(lambda: link.port.in_waiting > 0)  # type: ignore[attr-defined]
        assert link.read_speed() == (0, 0)  # the z line is read first: retried
    with KheperaLink.open(pty_emu.where, timeout=2.0) as link:
        link.set_speed(1, 1)
        assert pty_emu.last_speed() == (1, 1)
        link.set_speed(0, 0)


def test_emulator_shuts_down_cleanly_on_sigint(tmp_path: Path) -> None:
    """SIGINT ends the emulator with exit code 0 and nothing on stderr."""
    with emulator(tmp_path) as emu:
        emu.proc.send_signal(signal.SIGINT)
        _, err = emu.proc.communicate(timeout=20)
        assert emu.proc.returncode == 0 and err == ""


def test_lost_link_raises_and_attempts_a_stop(tmp_path: Path) -> None:
    """Killing the emulator mid-run: the next exchange raises LinkError, and the body tried
    to stop the motors first (stop_error says why that failed too)."""
    with emulator(tmp_path) as emu, KheperaLink.open(emu.where, timeout=0.5) as link:
        body = KheperaBody(link, RobotConfig(), realtime=False)
        body.set_wheel_speeds(0.5, 0.5)
        assert isinstance(body.read_proximity(), np.ndarray)
        emu.proc.kill()
        emu.proc.wait()
        with pytest.raises(LinkError):
            for _ in range(50):
                body.read_proximity()
                body.set_wheel_speeds(0.5, 0.5)
        assert body.stop_error is not None


def _ens3(monkeypatch: pytest.MonkeyPatch, *args: str) -> int:
    """Run the ens3 CLI in this process; return its exit code."""
    monkeypatch.setattr(sys, "argv", ["ens3", *args])
    try:
        main()
    except SystemExit as exc:
        return int(exc.code or 0)
    return 0


def test_robot_check_reports_the_robot(
    tcp_emu: Emulator, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """`ens3 robot-check` prints the version and 8 readings per sensor kind, and stops."""
    since = len(tcp_emu.speeds())
    assert _ens3(monkeypatch, "robot-check", "--port", tcp_emu.where) == 0
    assert tcp_emu.speeds(since) == [(0, 0)]
    lines = dict(line.split(maxsplit=1) for line in capsys.readouterr().out.splitlines())
    assert lines["version"] == "5.02,ens3-emulator"
    assert len(lines["proximity"].split()) == 8 and len(lines["light"].split()) == 8


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (("robot-check", "--port", "/dev/ttyNOPE"), "cannot open /dev/ttyNOPE"),
        (("robot-check", "--port", "loop://", "--baud", "1234"), "baudrate: 1234"),
        (("robot-emulator", "--speedup", "0"), "--speedup must be > 0"),
    ],
)
def test_cli_errors_are_one_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], args: tuple, words: str
) -> None:
    """User errors print one `ens3: error:` line naming the problem and exit 2."""
    assert _ens3(monkeypatch, *args) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("ens3: error:") and words in err and "\n" not in err
