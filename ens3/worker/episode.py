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

:class:`Lockstep` is that loop one step at a time, without a controller: ``run_episodes``
drives it with K networks, ``ens3/gym`` with any policy. The world moves on in one place,
``Lockstep.act`` (``bodies.advance()``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ens3.common.network import Network
from ens3.common.robot import RobotConfig
from ens3.common.task import TaskConfig
from ens3.worker.body import Bodies, Body, OneBody
from ens3.worker.fitness import SearchTerm, add_step_terms, task_terms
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
    if any(net.n_inputs != task.inputs for net in nets):
        raise ValueError(f"the {task.kind} task gives {task.inputs} inputs to every network")
    run = _Run(NetworkBatch(list(nets)), Lockstep(bodies, task, steps), trace)
    try:
        while run.lock.live.size:
            run.step()
    finally:
        bodies.stop()
    return [r for r in run.results if r is not None]


class Lockstep:
    """K episodes of one task, started together, one control step at a time — the episode
    loop without its controller, so that anything can drive the robots: ``run_episodes``
    with K networks, the Gymnasium environments (``ens3/gym``) with any policy.

    A step is :meth:`sense` (the network inputs of every live row) then :meth:`act` (the
    wheel commands: the world advances, the fitness terms and the ends follow), then
    :meth:`drop` of the rows that ended. ``live`` holds the episode index of each row,
    ``fitness`` each row's sum so far, ``done`` the steps taken (the same for every row).
    """

    def __init__(self, bodies: Bodies, task: TaskConfig,
                 steps: Sequence[int | None] | None = None):
        k = len(bodies)
        self.bodies, self.task, self.robot = bodies, task, bodies.config
        self.terms = task_terms(task)
        self.with_light = task.kind == "phototaxis"
        self.live = np.arange(k)  # episode index of each row
        self.limits = np.array([task.steps if s is None else s for s in (steps or [None] * k)])
        self.fitness = np.zeros(k)
        self.done = 0
        self.no_light = np.empty((k, 0))
        self.inputs = np.empty((k, task.inputs))
        self.prox: np.ndarray = np.empty((k, 0))  # raw readings of the last sense
        self.light: np.ndarray | None = None
        self.constants = (self.robot.ir_max, self.robot.light_dark, self.robot.light_gain)
        self.search = (SearchTerm(task.k8, k, task.search_pays == "at_lamp")
                       if self.with_light and task.k8 > 0 else None)
        if self.search is not None and k and bodies.poses() is None:
            raise ValueError("the search term (k8) reads the robot's position: a real robot "
                             "cannot be scored by it")

    def sense(self) -> np.ndarray:
        """Read the sensors of every live row; the network inputs (K, 8 or 16), in a buffer
        the next call overwrites."""
        self.prox = self.bodies.read_proximity()
        self.light = self.bodies.read_light() if self.with_light else None
        _inputs(self.prox, self.no_light if self.light is None else self.light,
                *self.constants, self.inputs)
        return self.inputs

    def act(self, out: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Drive the wheels with ``out`` (K, 2: left, right in [−1, 1]) for one step, the
        inputs being those of the last :meth:`sense`. Returns each row's fitness term of the
        step (eq. 2 or 3, also added to ``fitness``), whether it bumped, and whether its
        episode ended (a bump, or its last step)."""
        self.bodies.set_wheel_speeds(out[:, 0], out[:, 1])
        self.bodies.advance()  # the one place the world moves on
        terms = np.zeros(len(self.live))
        add_step_terms(*self.terms, out, self.inputs, terms)
        if self.search is not None:
            poses = self.bodies.poses()
            assert poses is not None, "checked when the episodes started"
            terms += self.search(self.live, poses, self.inputs)
        self.fitness += terms
        bumped = np.array(self.bodies.touching(), dtype=bool)
        self.done += 1
        ended = np.empty(len(bumped), dtype=bool)
        _ends(self.prox, self.robot.bump_ir, self.done, self.limits, bumped, ended)
        return terms, bumped, ended

    def drop(self, rows: np.ndarray) -> None:
        """The episodes of these rows are over: only the others go on."""
        keep = np.setdiff1d(np.arange(len(self.live)), rows)
        self.live, self.fitness, self.limits = self.live[keep], self.fitness[keep], self.limits[keep]
        self.inputs, self.no_light = self.inputs[keep], self.no_light[keep]
        self.prox = self.prox[keep]  # the bump rule reads them at the next act
        self.light = None if self.light is None else self.light[keep]
        self.bodies.keep(keep)


class _Run:
    """``run_episodes``' side of a lockstep loop: K networks drive it, what each episode has
    so far (its start, its trace) and its result when it ends."""

    def __init__(self, nets: NetworkBatch, lock: Lockstep, trace: bool):
        k = len(nets)
        self.nets, self.lock = nets, lock
        self.results: list[EpisodeResult | None] = [None] * k
        poses = lock.bodies.poses()
        self.starts = [None] * k if poses is None else [_degrees(p) for p in poses]
        wheel_base = lock.robot.wheel_base
        self.recorders = [TraceRecorder(max(0, int(lock.limits[i])), nets.m,
                                        nets.nets[i].neuron_ids, wheel_base)
                          for i in range(k)] if trace else None
        nets.activity[:] = 0.0
        empty = lock.limits <= 0
        if empty.any():  # nothing to run: no step at all
            self._finish(np.flatnonzero(empty), np.zeros(k, dtype=bool))

    def step(self) -> None:
        inputs = self.lock.sense()
        out = self.nets.step(inputs)
        _, bumped, ended = self.lock.act(out)
        if self.recorders is not None:
            self._record(self.lock.prox, self.lock.light, inputs, out)
        if ended.any():
            self._finish(np.flatnonzero(ended), bumped)

    def _record(self, prox: np.ndarray, light: np.ndarray | None, inputs: np.ndarray,
                out: np.ndarray) -> None:
        assert self.recorders is not None
        poses = self.lock.bodies.poses()
        done = self.lock.done
        for row, ep in enumerate(self.lock.live.tolist()):
            size = int(self.nets.sizes[row])
            self.recorders[ep].record(
                done - 1, None if poses is None else tuple(poses[row].tolist()), prox[row],
                None if light is None else light[row], inputs[row],
                self.nets.activity[row, :size], out[row])

    def _finish(self, rows: np.ndarray, bumped: np.ndarray) -> None:
        lock = self.lock
        for row in rows.tolist():
            ep = int(lock.live[row])
            trace = None if self.recorders is None else self.recorders[ep].finish(lock.done)
            self.results[ep] = EpisodeResult(fitness=float(lock.fitness[row]), steps=lock.done,
                                             bumped=bool(bumped[row]), start=self.starts[ep],
                                             trace=trace)
        self.nets.keep(np.setdiff1d(np.arange(len(lock.live)), rows))
        lock.drop(rows)


def _degrees(pose: np.ndarray) -> tuple[float, float, float]:
    x, y, theta = pose.tolist()
    return float(x), float(y), float(np.degrees(theta))
