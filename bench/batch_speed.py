"""Lockstep batches vs. the old one-episode loop: robot-steps per second per core, same episodes.

For each task the same N episodes (same networks, worlds, seeds) run

* through the old one-episode loop (``bench/baseline_loop.py``: scalar sensors, chipmunk ray
  casts, BLAS mat-vecs — what ens3 ran before lockstep batches), and
* through the lockstep loop (``ens3.worker.evaluate.evaluate_episodes``) cut into batches of
  K = 1, 8, 32, 128.

Tasks: obstacle avoidance in ``challenging`` (the hand-made Braitenberg avoider) and
phototaxis in ``light_obstacles`` (a hand-made lamp seeker). Times are CPU time of this
process (``time.process_time``), each variant the best of R rounds, variants interleaved
within a round: on a shared machine every variant sees the same load. ``ratio`` is lockstep
robot-steps/s over the old loop's. ``memory/episode`` is the peak of numpy's allocations
(tracemalloc) during one batch, over K (pymunk's own C allocations are not counted).
Last, the pymunk part alone: K robots in one shared space (what a batch in one world uses)
vs a space per episode (what a world with movable obstacles needs). ``max |Δ fitness|`` compares each episode's lockstep fitness with the old loop's (they differ
in the last bits: see docs/lockstep.md).

    .venv/bin/python bench/batch_speed.py [--episodes N] [--steps T] [--repeat R]
"""

from __future__ import annotations

import argparse
import time
import tracemalloc
from collections.abc import Callable

import baseline_loop

from ens3.common.network import Genome, load_genome
from ens3.common.robot import RobotConfig
from ens3.common.seeding import cli_episode_seed
from ens3.common.task import TaskConfig
from ens3.common.world import World, load_world
from ens3.worker.evaluate import evaluate_episodes

ROBOT = RobotConfig()
SIZES = (1, 8, 32, 128)


def lamp_seeker() -> Genome:
    """Turn toward the brighter side, slow down in bright light (16 inputs)."""
    synapses = []
    for i in range(6):
        left = i < 3
        synapses.append({"source": 8 + i, "target": 16, "weight": (1.0 if left else -1.0) + 0.4})
        synapses.append({"source": 8 + i, "target": 17, "weight": (-1.0 if left else 1.0) + 0.4})
    synapses += [{"source": 2, "target": 16, "weight": -1.5}, {"source": 3, "target": 17, "weight": -1.5}]
    return Genome.model_validate({"inputs": 16, "outputs": 2, "synapses": synapses,
                                  "neurons": [{"id": 16, "bias": 0.5}, {"id": 17, "bias": 0.5}]})


def old_loop(genome: Genome, world: World, task: TaskConfig, seeds: list[int]) -> tuple[int, float, list[float]]:
    t0 = time.process_time()
    runs = [baseline_loop.evaluate_episode(genome, world, ROBOT, task, s) for s in seeds]
    return sum(r[1] for r in runs), time.process_time() - t0, [r[0] for r in runs]


def lockstep(k: int) -> Callable[[Genome, World, TaskConfig, list[int]], tuple[int, float, list[float]]]:
    def run(genome: Genome, world: World, task: TaskConfig, seeds: list[int]) -> tuple[int, float, list[float]]:
        t0 = time.process_time()
        out = []
        for i in range(0, len(seeds), k):
            cut = seeds[i:i + k]
            out += evaluate_episodes([genome] * len(cut), [world] * len(cut), ROBOT, task, cut)
        return sum(r.steps for r in out), time.process_time() - t0, [r.fitness for r in out]
    return run


def memory_per_episode(genome: Genome, world: World, task: TaskConfig, seeds: list[int]) -> float:
    tracemalloc.start()
    evaluate_episodes([genome] * len(seeds), [world] * len(seeds), ROBOT, task, seeds)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak / len(seeds)


def measure(title: str, genome: Genome, world: World, task: TaskConfig, seeds: list[int],
            repeat: int) -> None:
    # Load the compiled kernels (numba's cache) before timing anything: a worker does it once.
    evaluate_episodes([genome], [world], ROBOT, task.model_copy(update={"steps": 3}), seeds[:1])
    variants: dict[str, Callable[..., tuple[int, float, list[float]]]] = {"old loop": old_loop}
    variants.update({f"lockstep K={k}": lockstep(k) for k in SIZES})
    best = {name: float("inf") for name in variants}
    steps: dict[str, int] = {}
    fitness: dict[str, list[float]] = {}
    for _ in range(repeat):
        for name, run in variants.items():
            n, seconds, fit = run(genome, world, task, seeds)
            best[name], steps[name], fitness[name] = min(best[name], seconds), n, fit
    base = steps["old loop"] / best["old loop"]
    print(f"\n{title}: {len(seeds)} episodes x up to {task.steps} steps, "
          f"{steps['old loop']:,} robot-steps, best of {repeat}")
    print(f"{'loop':16} {'steps/s/core':>13} {'ratio':>6} {'memory/episode':>15} {'max |Δ fitness|':>16}")
    for name in variants:
        rate = steps[name] / best[name]
        k = int(name.split("=")[1]) if "=" in name else 0
        mem = f"{memory_per_episode(genome, world, task, seeds[:k]) / 1024:12.0f} kB" if k else ""
        delta = max(abs(a - b) for a, b in zip(fitness[name], fitness["old loop"], strict=True))
        print(f"{name:16} {rate:13,.0f} {rate / base:6.2f} {mem:>15} {delta:16.3g}")


def physics_only(world: World, k: int = 128, steps: int = 300) -> None:
    """The pymunk part alone, K robots driving: one shared space vs a space per episode."""
    import numpy as np

    from ens3.worker.sim.physics import Drive, add_robot, build_space

    rng = np.random.default_rng(0)
    poses = [world.sample_start(rng) for _ in range(k)]
    shared = build_space(world)[0]
    layouts = {
        "one shared space": ([add_robot(shared, ROBOT, p) for p in poses], [shared] * k),
        "a space per episode": [], }
    own = [build_space(world)[0] for _ in range(k)]
    layouts["a space per episode"] = ([add_robot(s, ROBOT, p) for s, p in zip(own, poses, strict=True)], own)
    v = np.full(k, 20.0)
    print(f"\npymunk alone, {k} robots in {world.name}: set velocities, step, read poses")
    for name, (bodies, spaces) in layouts.items():
        drive = Drive(bodies, spaces)
        t0 = time.process_time()
        for _ in range(steps):
            drive.step(v, v * 0.0, v * 0.001, ROBOT.dt)
            drive.poses()
        print(f"  {name:20} {(time.process_time() - t0) / steps / k * 1e6:6.2f} µs per robot-step")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=128)
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--repeat", type=int, default=2, help="best of R rounds")
    parser.add_argument("--smoke", action="store_true",
                        help="a tiny size (seconds): 4 episodes of 30 steps, one round")
    args = parser.parse_args()
    if args.smoke:
        args.episodes, args.steps, args.repeat = 4, 30, 1
    seeds = [cli_episode_seed(1, k) for k in range(args.episodes)]
    measure("obstacle avoidance in challenging", load_genome("experiments/braitenberg.json"),
            load_world("challenging"), TaskConfig(steps=args.steps), seeds, args.repeat)
    measure("phototaxis in light_obstacles", lamp_seeker(), load_world("light_obstacles"),
            TaskConfig(kind="phototaxis", steps=args.steps), seeds, args.repeat)
    physics_only(load_world("challenging"), *((8, 30) if args.smoke else ()))


if __name__ == "__main__":
    main()
