"""Real processes for the end-to-end robot tests: the emulator CLI, and reading its D log."""

from __future__ import annotations

import os
import select
import signal
import subprocess
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from tests.ens3cli import COMMAND

STARTUP = 60.0  # seconds a process may take to import and announce itself (slow CI machines)


@dataclass
class Emulator:
    """A running ``ens3 robot-emulator``: where it serves and its D log."""

    proc: subprocess.Popen[str]
    where: str
    log: Path

    def speeds(self, since: int = 0) -> list[tuple[int, int]]:
        """The D commands the emulator received, in order, from the ``since``-th on."""
        if not self.log.exists():
            return []
        rows = [line.split() for line in self.log.read_text().splitlines()]
        return [(int(r[2]), int(r[3])) for r in rows if len(r) == 4 and r[1] == "D"][since:]

    def last_speed(self) -> tuple[int, int] | None:
        speeds = self.speeds()
        return speeds[-1] if speeds else None


def ens3_command(*args: str) -> list[str]:
    """The argv that runs ``ens3 ARGS`` with this interpreter."""
    return [*COMMAND, *args]


def read_line(proc: subprocess.Popen[str], timeout: float = STARTUP) -> str:
    """The next stdout line of ``proc``; fails with its stderr if it dies or stays silent."""
    assert proc.stdout is not None
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if select.select([proc.stdout], [], [], 0.1)[0]:
            line = proc.stdout.readline()
            if line:
                return line.strip()
        if proc.poll() is not None:
            break
    proc.kill()
    _, err = proc.communicate()
    raise AssertionError(f"{proc.args!r} printed no line (exit {proc.returncode}): {err!r}")


def wait_for(predicate: Callable[[], object], timeout: float = 30.0) -> bool:
    """Poll ``predicate()`` until it is true or ``timeout`` passes; return its last value."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return bool(predicate())


def stop_process(proc: subprocess.Popen[str], signum: int = signal.SIGTERM) -> int:
    """Signal ``proc`` and reap it (killing it if it hangs); return its exit code."""
    if proc.poll() is None:
        os.kill(proc.pid, signum)
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    for stream in (proc.stdout, proc.stderr):
        if stream is not None:
            stream.close()
    return proc.returncode


@contextmanager
def emulator(tmp_path: Path, *args: str, speedup: float = 20.0) -> Iterator[Emulator]:
    """Start ``ens3 robot-emulator`` (pty unless ``--tcp`` is in args); stop it afterwards."""
    log = tmp_path / f"emulator-{time.monotonic_ns()}.log"
    argv = ens3_command("robot-emulator", "--speedup", str(speedup), "--log", str(log), *args)
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        yield Emulator(proc, read_line(proc), log)
    finally:
        stop_process(proc)
