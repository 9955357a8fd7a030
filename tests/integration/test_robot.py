"""Transfer tests end to end: a coordinator, a sim worker, the emulated Khepera and
``ens3 robot-worker`` between them — all real processes, zenoh on loopback, a real SQLite file.

The coordinator queues robot jobs for its champions (``[robot_tests]``) and, with ``--linger``,
keeps serving them after its last generation; the robot-worker runs them on the emulator over TCP
in real time (dt = 0.1 s). A robot-worker stopped or killed mid-episode gives its job back.
"""

from __future__ import annotations

import json
import signal
import sqlite3
import subprocess
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.integration.helpers import ens3, free_port, query, start, stop, wait_for
from tests.worker.robot.procs import Emulator, emulator

pytestmark = pytest.mark.slow

ROBOT = Path(__file__).with_name("robot.toml")
BRAITENBERG = Path(__file__).resolve().parents[2] / "experiments" / "braitenberg.json"


@dataclass
class Live:
    """A coordinator serving a run, a sim worker, an emulator: what a robot-worker joins."""

    db: Path
    endpoint: str
    emu: Emulator
    coordinator: subprocess.Popen[str]
    tmp: Path

    def robot_worker(self, name: str) -> subprocess.Popen[str]:
        return start("robot-worker", "--port", self.emu.where, "--connect", self.endpoint,
                     "--between", "none", log=self.tmp / f"{name}.log")

    def output(self, name: str) -> str:
        return (self.tmp / f"{name}.log").read_text()

    def robot_jobs(self) -> list[tuple[int, str, str | None, str | None]]:
        """(id, state, lease owner, last error) of every robot job (none before the DB is)."""
        try:
            return query(self.db, "SELECT id, state, lease_owner, last_error FROM jobs "
                                  "WHERE target = 'robot' ORDER BY id")
        except sqlite3.OperationalError:
            return []


@contextmanager
def live_run(tmp: Path, experiment: Path, linger: float, speedup: float) -> Iterator[Live]:
    """Start the emulator (simulated time ``speedup`` times real time), the coordinator and a
    sim worker; stop whatever is left after."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    db = tmp / "run.sqlite"
    with ExitStack() as stack:
        emu = stack.enter_context(emulator(tmp, "--tcp", "0", "--world", "open_arena",
                                               speedup=speedup))
        coord = start("coordinator", str(experiment), "--db", str(db), "--listen", endpoint,
                      "--linger", str(linger), log=tmp / "coordinator.log")
        stack.callback(stop, coord)
        stack.callback(stop, start("worker", "--connect", endpoint))
        yield Live(db, endpoint, emu, coord, tmp)


def _held_by(live: Live, proc: subprocess.Popen[str]) -> int | None:
    """The robot job ``proc`` holds a lease on (worker ids are host-PID-random), or None."""
    for job_id, state, owner, _ in live.robot_jobs():
        if state == "leased" and owner is not None and f"-{proc.pid}-" in owner:
            return job_id
    return None


def _mid_episode(live: Live, proc: subprocess.Popen[str]) -> int:
    """Wait until ``proc`` holds a robot job and drives the wheels; that job's id."""
    since = len(live.emu.speeds())
    wait_for(lambda: _held_by(live, proc) is not None
             and any(s != (0, 0) for s in live.emu.speeds(since)),
             alive=[proc, live.coordinator], log=live.tmp / "coordinator.log")
    job = _held_by(live, proc)
    assert job is not None
    return job


def test_transfer_tests_run_on_the_robot_and_keep_their_traces(tmp_path: Path) -> None:
    """Every champion's robot job is done by the robot-worker before the lingering coordinator
    exits: an evaluation with target 'robot', its trace stored, sim and robot figures side by
    side in transfer-report; the worker is known as a robot; SIGTERM stops it cleanly."""
    with live_run(tmp_path, ROBOT, linger=60, speedup=20) as live:
        robot = live.robot_worker("robot")
        try:
            assert live.coordinator.wait(120) == 0, (tmp_path / "coordinator.log").read_text()
        finally:
            code = stop(robot)
        assert code == 0, live.output("robot")
        assert live.emu.last_speed() == (0, 0)
    jobs = live.robot_jobs()
    assert len(jobs) == 2 and {state for _, state, _, _ in jobs} == {"done"}  # gens 1 and 3
    evals = query(live.db, "SELECT e.number, e.steps, e.worker_id, json_extract(t.data, "
                           "'$.steps'), t.format FROM evaluations e JOIN traces t USING (job_id) "
                           "WHERE e.target = 'robot' ORDER BY e.job_id")
    assert len(evals) == 2
    for _, steps, worker, trace_steps, fmt in evals:
        assert f"-{robot.pid}-" in worker and trace_steps == steps and fmt == "ens3.trace/1"
    kinds = query(live.db, "SELECT kind FROM workers WHERE id = ?", evals[0][2])
    assert kinds == [("robot",)]
    report = json.loads(ens3("transfer-report", str(live.db), "--json").stdout)
    tested = {row["number"]: row for row in report}
    assert set(tested) == {number for number, *_ in evals}
    for row in tested.values():
        assert row["sim_episodes"] >= 2 and row["robot_episodes"] == 1
        assert row["sim_fitness"] is not None and row["robot_fitness"] is not None
    assert "robot-worker: stopped (2 result(s) submitted)" in live.output("robot")


@pytest.fixture(scope="module")
def waiting(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Live]:
    """A one-generation run whose champion waits for a 60 s robot episode (600 steps)."""
    tmp = tmp_path_factory.mktemp("waiting")
    text = ROBOT.read_text().replace("generations = 4", "generations = 1")
    text = text.replace("evaluate_best_every = 2", "evaluate_best_every = 1")
    text = text.replace("steps = 30", "steps = 600").replace(
        '"../../experiments/braitenberg.json"', json.dumps(str(BRAITENBERG)))
    experiment = tmp / "waiting.toml"
    experiment.write_text(text)
    with live_run(tmp, experiment, linger=120, speedup=1) as live:  # no bump for a while
        wait_for(lambda: len(live.robot_jobs()) == 1, alive=[live.coordinator],
                 log=tmp / "coordinator.log")
        yield live


def test_sigint_mid_episode_stops_the_motors_and_gives_the_job_back(waiting: Live) -> None:
    """Ctrl-C in the middle of an episode: the last D the robot got is 0,0, the worker says
    so in one line and exits 0, and its job is pending again at once (its token went)."""
    proc = waiting.robot_worker("sigint")
    job = _mid_episode(waiting, proc)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(30) == 0, waiting.output("sigint")
    assert waiting.emu.last_speed() == (0, 0)
    assert f"interrupted during job {job}: motors stopped" in waiting.output("sigint")
    wait_for(lambda: waiting.robot_jobs()[0][1] == "pending")
    _, _, owner, error = waiting.robot_jobs()[0]
    assert owner is None and error is not None and f"-{proc.pid}-" in error


def test_sigkill_mid_episode_releases_the_lease_at_once(waiting: Live) -> None:
    """A robot-worker killed mid-episode cannot stop anything itself, but its liveliness token
    drops with its TCP link: the coordinator puts the job back to pending right away (the error
    says the worker left — not that the 30 s lease expired)."""
    proc = waiting.robot_worker("sigkill")
    job = _mid_episode(waiting, proc)
    stop(proc, signal.SIGKILL)
    wait_for(lambda: waiting.robot_jobs()[0][1] == "pending")
    job_id, _, owner, error = waiting.robot_jobs()[0]
    assert job_id == job and owner is None
    assert error is not None and error.endswith(" left while holding the lease")
    assert f"-{proc.pid}-" in error


def test_a_lost_link_fails_the_job_and_ends_the_worker(waiting: Live) -> None:
    """The robot's link dies mid-episode (its emulator killed): the job fails with an error
    result naming the link (the coordinator retries or quarantines it); the robot does not
    answer again within --recover, so the worker exits 1 with one line saying why."""
    with emulator(waiting.tmp, "--tcp", "0", speedup=1) as emu:
        proc = start("robot-worker", "--port", emu.where, "--connect", waiting.endpoint,
                     "--between", "none", "--timeout", "0.2", "--recover", "1",
                     log=waiting.tmp / "lost.log")
        live = Live(waiting.db, waiting.endpoint, emu, waiting.coordinator, waiting.tmp)
        _mid_episode(live, proc)
        emu.proc.kill()
        assert proc.wait(30) == 1, waiting.output("lost")
    last = waiting.output("lost").splitlines()[-1]
    assert last.startswith("ens3: robot-worker: stopped: ") and "reported as failed" in last
    assert "Traceback" not in waiting.output("lost")
    wait_for(lambda: waiting.robot_jobs()[0][1] != "leased")
    _, state, _, error = waiting.robot_jobs()[0]
    assert state in ("pending", "quarantined")  # quarantined once out of attempts
    assert error is not None and error.startswith("robot link failed: ")
