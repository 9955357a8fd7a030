"""The robot worker over zenoh: one process, one Khepera, robot jobs one at a time.

The zenoh loop is the sim worker's (``ens3.worker.sim_worker.Worker``: lease, evaluate, submit until
acked) with ``kind="robot"``, capability ``robot`` and batches of one; its liveliness token is
``ens3/workers/<identity>/<process>``, so a killed robot-worker's lease goes back at once. What differs is
the evaluation, :class:`RobotEvaluator`: the job's genome runs on the robot behind one serial
link, opened once and kept (``run_robot_episode``), and the result carries the episode's trace.

Between two episodes the robot must be put back somewhere sensible: ``prompt`` asks the operator
before every episode (the first too: nothing moves without a human's go), ``reposition`` backs
off and turns a random angle before every episode but the first, ``none`` does nothing (tests).

The motors stop on every way out. Inside an episode (and a reposition) ``motors_guard`` turns
SIGINT/SIGTERM into exceptions that unwind through ``D,0,0``; the worker then closes its zenoh
session and its leased job goes back to the queue. Outside, the signals set ``stop`` and the loop
ends after the job at hand. A lost link fails the job at hand with an error result (so the
coordinator retries it elsewhere or quarantines it); the worker then probes the robot for up to
``recover_s``: if it answers again (a glitch on the cable, the robot switched back on) the
motors are stopped and the worker goes on serving; if not, the worker ends with exit code 1 —
a robot that does not answer cannot run the next job either.
"""

from __future__ import annotations

import select
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from threading import Event
from typing import Literal, TextIO

import numpy as np
from pydantic import ValidationError

from ens3.common.errors import Ens3Error, describe
from ens3.common.messages import LeasedJob, Result
from ens3.common.network import Genome
from ens3.common.robot import RobotConfig
from ens3.common.task import TaskConfig
from ens3.worker.robot.episode import run_robot_episode
from ens3.worker.robot.khepera import KheperaBody, motors_guard
from ens3.worker.robot.protocol import KheperaLink, LinkError, SerialSettings
from ens3.worker.robot.reposition import RepositionSettings, reposition
from ens3.worker.robot.tracejson import trace_to_dict
from ens3.worker.sim_worker import Worker, WorkerSettings, install_stop_handlers, one_at_a_time

Between = Literal["prompt", "reposition", "none"]
BETWEEN: tuple[Between, ...] = ("prompt", "reposition", "none")
SETTINGS = WorkerSettings(kind="robot", capabilities=["robot"], batch=1)


class Fatal(Ens3Error):
    """The worker cannot go on (lost link, operator gone): fail the job at hand, then stop."""


def wait_for_enter(message: str, stop: Event, stream: TextIO | None = None,
                   out: Callable[[str], None] = print, poll_s: float = 0.1) -> None:
    """Print ``message`` and wait for a line on ``stream`` (stdin). ``stop`` set (SIGINT, with
    the worker's handlers) raises KeyboardInterrupt: a blocking read would never see it."""
    stream = stream or sys.stdin
    out(message)
    while not stop.is_set():
        if select.select([stream], [], [], poll_s)[0]:
            if not stream.readline():
                raise Fatal("stdin closed while waiting for the operator")
            return
    raise KeyboardInterrupt


@dataclass(frozen=True)
class Spec:
    """A robot job's payload, validated."""

    genome: Genome
    task: TaskConfig
    robot: RobotConfig


def parse_spec(job: LeasedJob) -> Spec:
    spec = job.spec
    return Spec(Genome.model_validate(spec.genome), TaskConfig.model_validate(spec.task),
                RobotConfig.model_validate(spec.robot))


class RobotEvaluator:
    """``evaluate(job) -> Result`` on the robot behind ``link`` (the Worker's callback).

    ``stop`` is the worker's: a lost link sets it (and ``fatal``), and a stop requested before
    an episode starts aborts it. ``prompt`` waits for the operator (see :func:`wait_for_enter`);
    ``moves`` are the reposition routine's settings.
    """

    def __init__(self, link: KheperaLink, stop: Event, between: Between = "prompt",
                 clamp: int = 10, prompt: Callable[[str], None] | None = None,
                 out: Callable[[str], None] = print,
                 moves: RepositionSettings | None = None, recover_s: float = 10.0,
                 speedup: float = 1.0) -> None:
        if between not in BETWEEN:
            raise Ens3Error(f"--between {between!r}: must be one of {', '.join(BETWEEN)}")
        self.link, self.stop, self.between, self.clamp, self.out = link, stop, between, clamp, out
        self.moves = moves or RepositionSettings()
        self.recover_s = recover_s
        self.speedup = speedup  # an emulator's --speedup: steps of dt / speedup real seconds
        self.prompt = prompt or (lambda message: wait_for_enter(message, stop, out=out))
        self.episodes = 0  # episodes started: the robot has moved since it was placed
        self.current: int | None = None  # the job being run, for the interrupt message
        self.fatal: str | None = None

    def __call__(self, job: LeasedJob) -> Result:
        self.current = job.job_id  # stays set if a signal unwinds through here
        result = self._evaluate(job)
        self.current = None
        return result

    def _evaluate(self, job: LeasedJob) -> Result:
        try:
            spec = parse_spec(job)
        except ValidationError as exc:
            return self._error(job, f"bad job: {describe(exc)}")
        try:
            self._prepare(job, spec.robot)
            return self._episode(job, spec)
        except LinkError as exc:
            result = self._error(job, f"robot link failed: {exc}")
            if not self._recovered():  # the link is gone for every later job as well
                self.fatal = f"{exc} (job {job.job_id} reported as failed)"
                self.stop.set()
            return result
        except Fatal as exc:
            self.fatal = f"{exc} (job {job.job_id} reported as failed)"
            self.stop.set()
            return self._error(job, f"robot-worker stopped: {exc}")
        except Ens3Error as exc:  # the network does not fit the task
            return self._error(job, f"cannot evaluate: {exc}")

    def _recovered(self) -> bool:
        """Probe the robot (version, then motors off) until it answers or ``recover_s`` is
        over (always at least once); True if it answered."""
        deadline = time.monotonic() + self.recover_s
        while True:
            try:
                self.link.version()
                self.link.set_speed(0, 0)
            except LinkError as exc:
                if time.monotonic() >= deadline or self.stop.is_set():
                    return False
                self.out(f"robot link: no answer yet ({exc}); trying again")
                self.stop.wait(min(1.0, max(0.0, deadline - time.monotonic())))
            else:
                self.out(f"robot link: {self.link.name} answers again; motors stopped, "
                         f"serving on")
                return True

    def _prepare(self, job: LeasedJob, robot: RobotConfig) -> None:
        """Get the robot ready for the episode (between-episodes policy); then check ``stop``."""
        if self.between == "prompt":
            self.prompt(f"job {job.job_id}: place the robot, then press Enter (Ctrl-C stops)")
        elif self.between == "reposition" and self.episodes:
            body = KheperaBody(self.link, robot, clamp=self.clamp, speedup=self.speedup)
            with motors_guard(body):
                reposition(body, np.random.default_rng(job.spec.seed), self.moves)
        if self.stop.is_set():
            raise KeyboardInterrupt  # asked to stop before the episode began

    def _episode(self, job: LeasedJob, spec: Spec) -> Result:
        started = time.perf_counter()
        self.episodes += 1
        run = run_robot_episode(spec.genome, self.link, spec.task, spec.robot,
                                steps=job.spec.steps, trace=job.spec.trace, clamp=self.clamp,
                                speedup=self.speedup)
        r = run.result
        took = time.perf_counter() - started
        self.out(f"job {job.job_id}: fitness {r.fitness:.2f}, {r.steps} steps, "
                 f"{'bumped' if r.bumped else 'no bump'}, {run.overruns} late steps, {took:.1f} s")
        trace = trace_to_dict(r.trace) if r.trace is not None else None
        return Result(job_id=job.job_id, fitness=r.fitness, steps=r.steps, bumped=r.bumped,
                      duration_s=took, target="robot", trace=trace)

    def _error(self, job: LeasedJob, message: str) -> Result:
        self.out(f"job {job.job_id}: failed: {message}")
        return Result(job_id=job.job_id, target="robot", error=message)


def open_robot(settings: SerialSettings) -> tuple[KheperaLink, str]:
    """Open the port, ask the firmware's version and stop the motors; (link, version)."""
    link = KheperaLink.from_settings(settings)
    try:
        version = ",".join(link.version())
        link.set_speed(0, 0)
    except LinkError:
        link.close()
        raise
    return link, version


@dataclass(frozen=True)
class Outcome:
    """How the worker ended: exit code and the one line to say about it."""

    code: int
    message: str


def serve(link: KheperaLink, endpoints: list[str], zenoh_config: str | None,
          between: Between = "prompt", clamp: int = 10,
          out: Callable[[str], None] = print, recover_s: float = 10.0,
          speedup: float = 1.0) -> Outcome:
    """Serve robot jobs until a signal or a lost link; the zenoh session opens and closes here.
    SIGINT/SIGTERM stop the worker while it serves; the previous handlers are back after."""
    stop = Event()
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    install_stop_handlers(stop)
    try:
        return _serve(link, endpoints, zenoh_config, stop,
                      RobotEvaluator(link, stop, between, clamp, out=out, recover_s=recover_s,
                                     speedup=speedup))
    finally:  # the caller's handlers again (Ctrl-C means Ctrl-C once the worker is done)
        for s, handler in previous.items():
            signal.signal(s, handler)


def _serve(link: KheperaLink, endpoints: list[str], zenoh_config: str | None, stop: Event,
           evaluator: RobotEvaluator) -> Outcome:
    from ens3.deployment.pki import config_identity
    from ens3.deployment.zenoh_config import make_config, open_session

    config = make_config(connect=endpoints, config_file=zenoh_config)
    settings = SETTINGS.named(config_identity(config))  # its certificate's name, if any
    interrupted: int | None = None
    session = open_session(config)
    try:
        worker = Worker(session, settings, one_at_a_time(evaluator, stop), stop)
        evaluator.out(f"robot-worker {settings.worker_id}: robot on {link.name}, serving robot jobs "
            f"via {', '.join(endpoints) or 'the zenoh config'}; Ctrl-C stops")
        try:
            worker.run()
        except (KeyboardInterrupt, SystemExit):  # a signal inside an episode: motors stopped
            interrupted = -1 if evaluator.current is None else evaluator.current
        finally:
            worker.close()  # the token goes: the coordinator releases our lease at once
    finally:
        session.close()
    if evaluator.fatal is None:
        KheperaBody(link, RobotConfig()).stop()  # once more, whatever happened (never raises)
    return _outcome(evaluator, worker.done, interrupted)


def _outcome(evaluator: RobotEvaluator, done: int, interrupted: int | None) -> Outcome:
    if evaluator.fatal is not None:
        return Outcome(1, f"ens3: robot-worker: stopped: {evaluator.fatal}")
    if interrupted is not None:
        job = f"job {interrupted}" if interrupted >= 0 else "a job"
        return Outcome(0, f"robot-worker: interrupted during {job}: motors stopped, the job "
                          f"goes back to the queue ({done} result(s) submitted)")
    return Outcome(0, f"robot-worker: stopped ({done} result(s) submitted)")
