"""One episode on a real Khepera: the shared episode loop on a KheperaBody, motors guarded.

This is what a robot worker calls per job: ``worker.episode.run_episode`` (the same loop as in
simulation) inside :func:`worker.robot.khepera.motors_guard`, so the motors stop at the end, on a
bump, on an exception, on SIGINT/SIGTERM and on a lost link. The loop's compiled kernels are
loaded first (``worker.evaluate.warm_up``, once per process), before the motors start.
"""

from __future__ import annotations

from dataclasses import dataclass

from ens3.common.network import Genome, Network
from ens3.common.robot import RobotConfig
from ens3.common.task import TaskConfig
from ens3.worker.episode import EpisodeResult, run_episode
from ens3.worker.evaluate import check_fits, warm_up
from ens3.worker.robot.khepera import KheperaBody, motors_guard
from ens3.worker.robot.protocol import KheperaLink


@dataclass(frozen=True)
class RobotEpisode:
    """An episode's result plus what only a real robot has: late control steps."""

    result: EpisodeResult
    overruns: int

    def summary(self) -> dict[str, object]:
        """JSON-ready fields (plain Python types, whatever the loop's numpy scalars)."""
        r = self.result
        start = None if r.start is None else [round(float(v), 3) for v in r.start]
        return {"fitness": float(r.fitness), "steps": int(r.steps), "bumped": bool(r.bumped),
                "start": start, "overruns": self.overruns}


def run_robot_episode(
    genome: Genome,
    link: KheperaLink,
    task: TaskConfig,
    robot: RobotConfig | None = None,
    steps: int | None = None,
    trace: bool = True,
    clamp: int = 10,
    speedup: float = 1.0,
) -> RobotEpisode:
    """Run ``genome`` on the robot behind ``link`` for ``steps`` (default ``task.steps``)."""
    check_fits(genome, task)
    # The search term (k8) reads where the robot is, which a real one does not know: its
    # episodes are scored by the terms its own sensors and wheels give (docs/experiment.md).
    task = task.model_copy(update={"k8": 0.0})
    # The loop's kernels are loaded (or compiled) before the motors start, not in its first
    # steps: a robot waits for nobody, and a signal that lands in LLVM's code is dropped there.
    warm_up()
    body = KheperaBody(link, robot or RobotConfig(), clamp=clamp, speedup=speedup)
    with motors_guard(body):
        result = run_episode(Network(genome), body, task, steps=steps, trace=trace)
    return RobotEpisode(result=result, overruns=body.overruns)
