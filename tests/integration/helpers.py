"""Real processes, real zenoh on loopback, real SQLite files: the harness of the integration tests."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ens3.worker.pool import free_loopback_port
from tests.ens3cli import COMMAND, CliResult, child_env
from tests.ens3cli import ens3 as run_ens3

TINY = Path(__file__).with_name("tiny.toml")
PACED = Path(__file__).with_name("paced.toml")  # tiny, with generations long enough to signal
ENS3 = COMMAND


def free_port() -> int:
    """A free loopback port no outgoing connection of the other test process can take."""
    return free_loopback_port()


def ens3(*args: str, timeout: float = 120, check: bool = True) -> CliResult:
    """Run the ens3 CLI to its end in a child process."""
    out = run_ens3(*args, process=True, timeout=timeout)
    if check and out.returncode != 0:
        raise AssertionError(f"ens3 {' '.join(args)} failed ({out.returncode}):\n{out.stderr}")
    return out


def start(*args: str, log: Path | None = None) -> subprocess.Popen[str]:
    """Start the ens3 CLI in the background (its own process group, so it can be killed whole)."""
    if log is None:
        return subprocess.Popen([*ENS3, *args], stdout=subprocess.DEVNULL,
                                stderr=subprocess.STDOUT, text=True, env=_env(),
                                start_new_session=True)
    with open(log, "w") as sink:  # the child keeps its own copy of the descriptor
        return subprocess.Popen([*ENS3, *args], stdout=sink, stderr=subprocess.STDOUT, text=True,
                                env=_env(), start_new_session=True)


def stop(proc: subprocess.Popen[str], sig: int = signal.SIGTERM, timeout: float = 20) -> int:
    if proc.poll() is None:
        os.killpg(proc.pid, sig)
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        return proc.wait(timeout)


_env = child_env


@dataclass
class Served:
    """A coordinator of TINY listening on loopback, and a zenoh peer session beside it."""

    db: Path
    endpoint: str
    coordinator: subprocess.Popen[str]
    log: Path
    session: Any = None  # zenoh.Session
    others: list[subprocess.Popen[str]] = field(default_factory=list)  # stopped at the end

    def also(self, *args: str, log: Path | None = None) -> subprocess.Popen[str]:
        """Start another ens3 process (workers, a second coordinator), stopped with the rest."""
        proc = start(*args, log=log)
        self.others.append(proc)
        return proc

    def output(self) -> str:
        return self.log.read_text()


@contextmanager
def served(tmp: Path, name: str = "run") -> Iterator[Served]:
    """``ens3 coordinator TINY --db tmp/<name>.sqlite --listen tcp/127.0.0.1:<free>`` and a peer
    session connected to it; at the end the session is closed and every process stopped."""
    from ens3.deployment.zenoh_config import make_config, open_session

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    db, log = tmp / f"{name}.sqlite", tmp / "coord.log"
    run = Served(db, endpoint, start("coordinator", str(TINY), "--db", str(db), "--listen",
                                     endpoint, log=log), log)
    try:
        run.session = open_session(make_config(connect=[endpoint]))
        try:
            yield run
        finally:
            run.session.close()
    finally:
        for proc in run.others:
            stop(proc)
        stop(run.coordinator)


def query(db: Path, sql: str, *params: Any) -> list[tuple]:
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=10)
    try:
        return con.execute(sql, params).fetchall()
    finally:
        con.close()


def wait_for(predicate: Any, timeout: float = 120, every: float = 0.1,
             alive: Sequence[subprocess.Popen[str]] = (), log: Path | None = None) -> None:
    """Poll ``predicate`` until true; fail at once if a process of ``alive`` has ended (it
    never will be true then), with ``log``'s text in the message."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        ended = [proc for proc in alive if proc.poll() is not None]
        if ended:
            raise AssertionError(f"{ended[0].args} exited {ended[0].returncode} while waiting "
                                 f"for {predicate}:\n{_tail(log)}")
        time.sleep(every)
    raise AssertionError(f"timed out waiting for {predicate}:\n{_tail(log)}")


def _tail(log: Path | None, chars: int = 4000) -> str:
    return log.read_text()[-chars:] if log is not None and log.exists() else ""


def count(db: Path, sql: str) -> int:
    """A count from a DB that may not exist yet, or not have its tables yet (then 0)."""
    if not db.exists():
        return 0
    try:
        return int(query(db, sql)[0][0])
    except sqlite3.OperationalError:
        return 0


def generations_done(db: Path) -> int:
    return count(db, "SELECT count(*) FROM generations WHERE completed_at IS NOT NULL")


def canonical_lineage(db: Path, run_id: int = 1) -> list[tuple]:
    """Everything that defines a lineage, nothing that depends on timing or workers."""
    gens = query(db, "SELECT generation, stage, world, stats FROM generations WHERE run_id=? "
                     "ORDER BY generation", run_id)
    members = query(db, "SELECT generation, number, role, fitness FROM members WHERE run_id=? "
                        "ORDER BY generation, number", run_id)
    individuals = query(db, "SELECT number, parent_number, birth_generation, mutations, genome "
                            "FROM individuals WHERE run_id=? ORDER BY number", run_id)
    evals = query(db, "SELECT generation, number, episode, fitness, steps, bumped FROM evaluations "
                      "WHERE run_id=? ORDER BY generation, number, episode", run_id)
    return [gens, members, individuals, evals]


def stranger_answers(port: int) -> tuple[list[Any], list[Any]]:
    """What a local peer without the run's secret gets from status and lease queries on this
    loopback port: (status replies, lease replies) that carried an answer. The caller points
    ``XDG_RUNTIME_DIR`` elsewhere first, so the peer cannot find this user's secret."""
    from ens3.common import keys
    from ens3.deployment.zenoh_config import make_config, open_session

    s = open_session(make_config(connect=[f"tcp/127.0.0.1:{port}"]))
    try:
        time.sleep(1.0)  # let the session find the router
        answers = [r for r in s.get(keys.status("*"), timeout=2.0) if r.ok is not None]
        leases = [r for r in s.get(keys.leases("*"), timeout=2.0) if r.ok is not None]
    finally:
        s.close()
    return answers, leases
