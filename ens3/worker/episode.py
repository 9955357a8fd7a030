"""The episode loop, written once against :class:`worker.body.Bodies`: K episodes in lockstep.

Each control step, for every episode still running: read the sensors → preprocess them into
network inputs (paper, sect. 3) → one network update (eq. 1) → drive the wheels (output 0 =
left, output 1 = right) → let the step pass → add the step's fitness term (eq. 2 or 3) → end
the episode on a bump (body contact, or any raw IR reading at or above ``robot.bump_ir``) or
after its T steps. Ended episodes drop out of the arrays; the others go on untouched.

Everything per episode is elementwise over the rows (sensors, eq. 1, fitness), so an
episode's result — fitness, steps, bump, trace — is bit-identical whichever episodes share
its batch. A single robot (the real Khepera) runs as a batch of one (:func:`run_episode`).
``bodies.stop()`` runs on every way out.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ens3.common.network import Network
from ens3.common.robot import RobotConfig
from ens3.common.task import TaskConfig
from ens3.worker.body import Bodies, Body, OneBody
from ens3.worker.fitness import add_step_terms, task_terms
from ens3.worker.jit import jit
from ens3.worker.netbatch import NetworkBatch
from ens3.worker.trace import Trace, TraceRecorder


@dataclass(frozen=True)
class EpisodeResult:
    """One episode's outcome.

    ``fitness`` is the raw sum of the per-step terms (no network cost); ``steps`` counts the
    control steps run, including the one that ended in a bump; ``start`` is where the robot
    began (x mm, y mm, theta degrees), if known.
    """

    fitness: float
    steps: int
    bumped: bool
    start: tuple[float, float, float] | None
    trace: Trace | None = None

    def summary(self) -> dict[str, object]:
        """JSON-ready fields (no trace)."""
        start = None if self.start is None else [round(v, 3) for v in self.start]
        return {"fitness": self.fitness, "steps": self.steps, "bumped": self.bumped,
                "start": start}


def preprocess(prox_raw: np.ndarray, light_raw: np.ndarray | None, robot: RobotConfig) -> np.ndarray:
    """Network inputs: proximity ``2·raw/max − 1`` in [−1, 1] (grows as an obstacle nears);
    with light, ``(raw − dark)/gain`` clipped to [−1, 0] (more negative = brighter) after them.
    Rows are robots (the last axis is the sensor)."""
    prox = np.atleast_2d(np.asarray(prox_raw, dtype=float))
    light = np.empty((len(prox), 0)) if light_raw is None \
        else np.atleast_2d(np.asarray(light_raw, dtype=float))
    out = np.empty((len(prox), prox.shape[1] + light.shape[1]))
    _inputs(prox, light, robot.ir_max, robot.light_dark, robot.light_gain, out)
    return out if np.ndim(prox_raw) > 1 else out[0]


@jit
def _inputs(prox: np.ndarray, light: np.ndarray, ir_max: float, dark: float, gain: float,
            out: np.ndarray) -> None:
    n = prox.shape[1]
    for k in range(len(prox)):
        for i in range(n):
            out[k, i] = prox[k, i] * (2.0 / ir_max) - 1.0
        for i in range(light.shape[1]):
            out[k, n + i] = min(max((light[k, i] - dark) / gain, -1.0), 0.0)


@jit
def _ends(prox: np.ndarray, bump_ir: float, done: int, limits: np.ndarray,
          bumped: np.ndarray, ended: np.ndarray) -> int:
    """Marks a bump (``bumped`` comes in as contact; a raw IR reading at or above
    ``bump_ir`` is one too) and the end of each episode; returns how many ended."""
    count = 0
    for k in range(len(limits)):
        bumped[k] = bumped[k] or prox[k].max() >= bump_ir
        ended[k] = bumped[k] or done >= limits[k]
        count += ended[k]
    return count


def run_episode(
    net: Network, body: Body, task: TaskConfig, steps: int | None = None, trace: bool = False
) -> EpisodeResult:
    """One robot's episode of ``steps`` (default ``task.steps``) control steps, or until a bump:
    the lockstep loop on a batch of one."""
    return run_episodes([net], OneBody(body), task, [steps], trace)[0]


def run_episodes(
    nets: Sequence[Network], bodies: Bodies, task: TaskConfig,
    steps: Sequence[int | None] | None = None, trace: bool = False,
) -> list[EpisodeResult]:
    """Run K episodes in lockstep (network k drives robot k), each for its ``steps[k]``
    (default ``task.steps``) control steps or until it bumps; results in the same order."""
    k = len(nets)
    if len(bodies) != k:
        raise ValueError(f"{k} networks for {len(bodies)} robots")
    robot = bodies.config
    limits = np.array([task.steps if s is None else s for s in (steps or [None] * k)])
    run = _Run(NetworkBatch(list(nets)), bodies, task, limits, trace)
    try:
        while run.live.size:
            run.step(robot)
    finally:
        bodies.stop()
    return [r for r in run.results if r is not None]


class _Run:
    """The state of one lockstep loop: the live rows and what each episode has so far."""

    def __init__(self, nets: NetworkBatch, bodies: Bodies, task: TaskConfig,
                 limits: np.ndarray, trace: bool):
        k = len(nets)
        self.nets, self.bodies, self.task = nets, bodies, task
        self.terms = task_terms(task)
        self.with_light = task.kind == "phototaxis"
        self.live = np.arange(k)  # episode index of each row
        self.limits = limits
        self.fitness = np.zeros(k)
        self.done = 0
        self.results: list[EpisodeResult | None] = [None] * k
        poses = bodies.poses()
        self.starts = [None] * k if poses is None else [_degrees(p) for p in poses]
        robot = bodies.config
        self.recorders = [TraceRecorder(max(0, int(limits[i])), nets.m, nets.nets[i].neuron_ids,
                                        robot.wheel_base) for i in range(k)] if trace else None
        nets.activity[:] = 0.0
        self.no_light = np.empty((k, 0))
        self.inputs = np.empty((k, nets.m))
        self.constants = (robot.ir_max, robot.light_dark, robot.light_gain)
        empty = limits <= 0
        if empty.any():  # nothing to run: no step at all
            self._finish(np.flatnonzero(empty), np.zeros(k, dtype=bool))

    def step(self, robot: RobotConfig) -> None:
        prox = self.bodies.read_proximity()
        light = self.bodies.read_light() if self.with_light else None
        inputs = self.inputs
        _inputs(prox, self.no_light if light is None else light, *self.constants, inputs)
        out = self.nets.step(inputs)
        self.bodies.set_wheel_speeds(out[:, 0], out[:, 1])
        self.bodies.advance()
        add_step_terms(*self.terms, out, inputs, self.fitness)
        bumped = np.array(self.bodies.touching(), dtype=bool)
        self.done += 1
        if self.recorders is not None:
            self._record(prox, light, inputs, out)
        ended = np.empty(len(bumped), dtype=bool)
        if _ends(prox, robot.bump_ir, self.done, self.limits, bumped, ended):
            self._finish(np.flatnonzero(ended), bumped)

    def _record(self, prox: np.ndarray, light: np.ndarray | None, inputs: np.ndarray,
                out: np.ndarray) -> None:
        assert self.recorders is not None
        poses = self.bodies.poses()
        for row, ep in enumerate(self.live.tolist()):
            size = int(self.nets.sizes[row])
            self.recorders[ep].record(
                self.done - 1, None if poses is None else tuple(poses[row].tolist()), prox[row],
                None if light is None else light[row], inputs[row],
                self.nets.activity[row, :size], out[row])

    def _finish(self, rows: np.ndarray, bumped: np.ndarray) -> None:
        for row in rows.tolist():
            ep = int(self.live[row])
            trace = None if self.recorders is None else self.recorders[ep].finish(self.done)
            self.results[ep] = EpisodeResult(fitness=float(self.fitness[row]), steps=self.done,
                                             bumped=bool(bumped[row]), start=self.starts[ep],
                                             trace=trace)
        keep = np.setdiff1d(np.arange(len(self.live)), rows)
        self.live, self.fitness, self.limits = self.live[keep], self.fitness[keep], self.limits[keep]
        self.inputs, self.no_light = self.inputs[keep], self.no_light[keep]
        self.nets.keep(keep)
        self.bodies.keep(keep)


def _degrees(pose: np.ndarray) -> tuple[float, float, float]:
    x, y, theta = pose.tolist()
    return float(x), float(y), float(np.degrees(theta))
