"""Simulator speed: control steps per second on one core, full loop vs. a bare pymunk loop.

The one-episode loop measured here is the pre-lockstep baseline (``bench/baseline_loop.py``);
``bench/batch_speed.py`` compares it with the lockstep loop ``ens3`` runs now.

* full loop — ``run_episode`` on a ``SimBody``: IR sensors (nearest-shape check, 24 rays, Enki
  response, noise), network (eq. 1), wheel noise and drive, one ``space.step``, fitness (eq. 2),
  bump check. The obstacle task with the hand-made Braitenberg avoider.
* bare loop — the same physics and the same ray casts with nothing else: it replays the
  velocities the full loop drove with (so it follows the same path and casts exactly the same
  rays), sets them, steps the space, does the nearest-shape check and casts the rays. Twice:
  through the same fast chipmunk query path the simulator uses, and through pymunk's public
  ``segment_query_first`` / ``point_query_nearest`` (what a plain pymunk loop would call).

ratio = bare steps/s ÷ full steps/s: how much slower the full loop is than physics alone.
Times are CPU time of this process (``time.process_time``), each episode the best of R runs:
steps per second *per core*, as little skewed as can be by other work on the machine.

    .venv/bin/python bench/sim_speed.py [--episodes N] [--steps T]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from baseline_loop import Queries, RayCaster, SensorLayout, SimBody, run_episode

from ens3.common.network import Network, load_genome
from ens3.common.robot import RobotConfig
from ens3.common.seeding import cli_episode_seed
from ens3.common.task import TaskConfig
from ens3.common.world import World, load_world
from ens3.worker.sim.physics import SENSE_FILTER, add_robot, build_space

ROBOT = RobotConfig()
NET = "experiments/braitenberg.json"
Recording = tuple[tuple[float, float, float], list[tuple[float, float, float]]]


class _RecordingBody(SimBody):
    """A SimBody that remembers the velocity it drove with each step (for the bare loop)."""

    def __init__(self, *args: object, **kwargs: object):
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self.start = self._pose()
        self.log: list[tuple[float, float, float]] = []

    def advance(self) -> None:
        super().advance()
        v = self._body.velocity  # unchanged by the step unless it ended in a contact
        self.log.append((v.x, v.y, self._body.angular_velocity))


def full_episode(world: World, task: TaskConfig, seed: int) -> tuple[int, float]:
    """Steps run and seconds spent inside run_episode (set-up excluded)."""
    body = SimBody(world, ROBOT, np.random.default_rng(seed))
    net = Network(load_genome(NET))
    t0 = time.process_time()
    steps = run_episode(net, body, task)[1]
    return steps, time.process_time() - t0


def record(world: World, task: TaskConfig, seed: int) -> Recording:
    """The same episode again (same seed, same path), remembering its velocities."""
    body = _RecordingBody(world, ROBOT, np.random.default_rng(seed))
    run_episode(Network(load_genome(NET)), body, task)
    return body.start, body.log


def bare_episode(world: World, recording: Recording, fast: bool) -> tuple[int, float]:
    """Replay the recorded velocities with physics and ray casts only."""
    layout = SensorLayout(ROBOT)
    dt, reach = ROBOT.dt, layout.reach
    start, log = recording
    space, _ = build_space(world)
    body = add_robot(space, ROBOT, start)
    rays = RayCaster(space, SENSE_FILTER, len(layout.rays) // 2, fast=fast)
    queries = Queries(space, SENSE_FILTER, fast=fast)
    near = queries.nearest(body.position, reach)
    t0 = time.process_time()
    for vx, vy, omega in log:
        if near is not None:  # the simulator casts rays only when something is in reach
            p = body.position
            layout.rays_to_world(p.x, p.y, body.angle, rays.points)
            rays.cast()
        body.velocity = (vx, vy)
        body.angular_velocity = omega
        space.step(dt)
        near = queries.nearest(body.position, reach)
    return len(log), time.process_time() - t0


def whole_episode(world: World, task: TaskConfig, seed: int) -> tuple[int, float]:
    """The old evaluate_episode, set-up (world check, space, network) included."""
    from baseline_loop import evaluate_episode

    genome = load_genome(NET)
    t0 = time.process_time()
    steps = evaluate_episode(genome, world, ROBOT, task, seed)[1]
    return steps, time.process_time() - t0


def measure(world: World, task: TaskConfig, seeds: list[int], repeat: int) -> dict[str, float]:
    """Steps/s of each loop: per episode the best of ``repeat`` timings, interleaved.

    Best-of per episode (as ``timeit`` does) keeps other processes on a shared machine from
    skewing one loop more than another.
    """
    best: dict[str, list[float]] = {k: [] for k in ("full", "fast", "public", "setup")}
    total = 0
    for seed in seeds:
        recording = record(world, task, seed)
        runs: dict[str, list[float]] = {k: [] for k in best}
        for _ in range(repeat):
            n, seconds = full_episode(world, task, seed)
            runs["full"].append(seconds)
            runs["fast"].append(bare_episode(world, recording, fast=True)[1])
            runs["public"].append(bare_episode(world, recording, fast=False)[1])
            runs["setup"].append(whole_episode(world, task, seed)[1])
        total += n
        for k in best:
            best[k].append(min(runs[k]))
    return {k: total / sum(v) for k, v in best.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--worlds", default="challenging,simple,open_arena")
    parser.add_argument("--repeat", type=int, default=5, help="best of R runs (others share the CPU)")
    parser.add_argument("--smoke", action="store_true",
                        help="a tiny size (seconds): 1 episode of 50 steps in simple, one run")
    args = parser.parse_args()
    if args.smoke:
        args.episodes, args.steps, args.worlds, args.repeat = 1, 50, "simple", 1
    task = TaskConfig(steps=args.steps)
    seeds = [cli_episode_seed(1, k) for k in range(args.episodes)]
    print(f"{args.episodes} episodes x up to {args.steps} steps each, obstacle task, {NET}, "
          f"best of {args.repeat}")
    print(f"{'world':12} {'full':>9} {'bare fast':>10} {'ratio':>6} {'bare public':>12} "
          f"{'ratio':>6} {'with set-up':>12}   (control steps/s, one core)")
    for name in args.worlds.split(","):
        world = load_world(name)
        rate = measure(world, task, seeds, args.repeat)
        full, fast, public, setup = (rate[k] for k in ("full", "fast", "public", "setup"))
        print(f"{name:12} {full:9,.0f} {fast:10,.0f} {fast / full:6.2f} {public:12,.0f} "
              f"{public / full:6.2f} {setup:12,.0f}")


if __name__ == "__main__":
    main()
