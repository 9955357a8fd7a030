"""The episode loop, written once against :class:`worker.body.Body` (simulator and real robot).

Each control step: read the sensors → preprocess them into network inputs (paper, sect. 3)
→ one network update (eq. 1) → drive the wheels (output 0 = left, output 1 = right) → let the
step pass → add the step's fitness term (eq. 2 or 3) → end the episode on a bump (body
contact, or any raw IR reading at or above ``robot.bump_ir``). ``body.stop()`` runs on every
way out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ens3.common.network import Network
from ens3.common.robot import RobotConfig
from ens3.common.task import TaskConfig
from ens3.worker.body import Body
from ens3.worker.fitness import step_fitness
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
    """
    prox = prox_raw * (2.0 / robot.ir_max) - 1.0
    if light_raw is None:
        return prox
    light = np.clip((light_raw - robot.light_dark) / robot.light_gain, -1.0, 0.0)
    return np.concatenate((prox, light))


def run_episode(
    net: Network, body: Body, task: TaskConfig, steps: int | None = None, trace: bool = False
) -> EpisodeResult:
    """Run one episode of ``steps`` (default ``task.steps``) control steps, or until a bump."""
    robot = body.config
    n_steps = task.steps if steps is None else steps
    with_light = task.kind == "phototaxis"
    term, bump = step_fitness(task), robot.bump_ir
    recorder = TraceRecorder(n_steps, net.n_inputs, net.neuron_ids, robot.wheel_base) if trace \
        else None
    start = _degrees(body.pose())
    net.reset()
    fitness, done, bumped = 0.0, 0, False
    try:
        while done < n_steps and not bumped:
            prox = body.read_proximity()
            light = body.read_light() if with_light else None
            inputs = preprocess(prox, light, robot)
            out = net.step(inputs)
            left, right = out[:2].tolist()
            body.set_wheel_speeds(left, right)
            body.advance()
            fitness += term(left, right, inputs)
            # max() of a short list: a third of the cost of ndarray.max() on 8 values
            bumped = body.touching() or max(prox.tolist()) >= bump
            if recorder is not None:
                recorder.record(done, body.pose(), prox, light, inputs, net.activity, out)
            done += 1
    finally:
        body.stop()
    return EpisodeResult(fitness=float(fitness), steps=done, bumped=bumped, start=start,
                         trace=None if recorder is None else recorder.finish(done))


def _degrees(pose: tuple[float, float, float] | None) -> tuple[float, float, float] | None:
    if pose is None:
        return None
    x, y, theta = pose
    return float(x), float(y), float(np.degrees(theta))
