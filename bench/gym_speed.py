"""KheperaVectorEnv vs the lockstep loop of ``ens3.evaluate``: robot-steps per second, same run.

At each K, in the world of each task:

* **lockstep loop** — ``ens3.evaluate``'s loop (``evaluate_episodes``) on K episodes of T
  steps, a network driving (the Braitenberg avoider, or the phototaxis champion); its
  robot-steps end at a bump — the baseline every ratio divides by;
* **vector env, random** — ``KheperaVectorEnv(K)``, T calls of ``step`` with uniformly random
  wheel commands in [−1, 1] (drawn in the loop, as an RL client would), next-step autoreset
  after every bump: the batch is never split, ended sub-envs restart in place;
* **vector env, ahead** — random commands in [0, 1] instead: the robots drive into walls,
  so sub-envs end and restart in place all the time (a reset's own cost included);
* **vector env, network** — the same with the network as a ``NetworkPolicy(K)``;
* **sync vector env, random** — for K ≤ 16, Gymnasium's ``SyncVectorEnv`` of K
  ``KheperaEnv``s (K separate simulators), random actions.

Robot-steps are the lockstep episodes' steps and K·T for the environments. Times are CPU
time of this process, each variant the best of R rounds, the variants interleaved in each
round so a shared machine's load falls on all alike; ``ratio`` is a variant's robot-steps/s
over the lockstep loop's at the same K; ``ends`` counts the episodes that ended (bumps and
truncations). Last, ``render fps``: frames/s of ``render()`` in ``rgb_array`` mode (480 px)
against the steps/s of the same env without it.

    .venv/bin/python bench/gym_speed.py [--steps T] [--repeat R] [--sizes 16 64] [--smoke]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from gymnasium.vector import SyncVectorEnv

from ens3.common.network import Genome, load_genome
from ens3.common.robot import RobotConfig
from ens3.common.seeding import cli_episode_seed
from ens3.common.task import TaskConfig
from ens3.common.world import World, load_world
from ens3.gym import KheperaEnv, KheperaVectorEnv, NetworkPolicy
from ens3.worker.evaluate import evaluate_episodes

ROOT = Path(__file__).resolve().parents[1]
SEED = 1
Variant = Callable[[Genome, World, TaskConfig, int], tuple[int, float, int]]


def lockstep(genome: Genome, world: World, task: TaskConfig, k: int) -> tuple[int, float, int]:
    seeds = [cli_episode_seed(SEED + i, 0) for i in range(k)]  # the vector env's episodes
    t0 = time.process_time()
    out = evaluate_episodes([genome] * k, [world] * k, RobotConfig(), task, seeds)
    return sum(r.steps for r in out), time.process_time() - t0, k


def _drive(envs: KheperaVectorEnv | SyncVectorEnv, k: int, steps: int,
           act: Callable[[np.ndarray], np.ndarray], restarted: Callable[[np.ndarray], None]
           ) -> tuple[int, float, int]:
    t0 = time.process_time()
    obs, _ = envs.reset(seed=SEED)
    ends = 0
    for _ in range(steps):
        obs, _, terminated, truncated, _ = envs.step(act(obs))
        done = terminated | truncated
        restarted(done)
        ends += int(done.sum())
    seconds = time.process_time() - t0
    envs.close()
    return k * steps, seconds, ends


def random_actions(k: int, low: float = -1.0) -> Callable[[np.ndarray], np.ndarray]:
    rng = np.random.default_rng(0)
    return lambda _obs: rng.uniform(low, 1.0, (k, 2))


def vector_random(genome: Genome, world: World, task: TaskConfig, k: int) -> tuple[int, float, int]:
    return _drive(KheperaVectorEnv(k, world, task), k, task.steps, random_actions(k),
                  lambda _done: None)


def vector_ahead(genome: Genome, world: World, task: TaskConfig, k: int) -> tuple[int, float, int]:
    return _drive(KheperaVectorEnv(k, world, task), k, task.steps, random_actions(k, 0.0),
                  lambda _done: None)


def vector_network(genome: Genome, world: World, task: TaskConfig,
                   k: int) -> tuple[int, float, int]:
    policy = NetworkPolicy(genome, num_envs=k)
    pending = np.zeros(k, dtype=bool)

    def restarted(done: np.ndarray) -> None:  # next-step autoreset: zero them a step later
        policy.reset(pending)
        pending[:] = done

    return _drive(KheperaVectorEnv(k, world, task), k, task.steps, policy, restarted)


def sync_random(genome: Genome, world: World, task: TaskConfig, k: int) -> tuple[int, float, int]:
    envs = SyncVectorEnv([lambda: KheperaEnv(world, task) for _ in range(k)])
    return _drive(envs, k, task.steps, random_actions(k), lambda _done: None)


def measure(title: str, genome: Genome, world: World, task: TaskConfig, sizes: list[int],
            repeat: int) -> None:
    lockstep(genome, world, task.model_copy(update={"steps": 3}), 1)  # load the kernels first
    print(f"\n{title}: T = {task.steps} steps, best of {repeat}")
    print(f"{'K':>4} {'variant':24} {'robot-steps':>12} {'steps/s':>10} {'ratio':>6} {'ends':>6}")
    for k in sizes:
        variants: dict[str, Variant] = {"lockstep loop": lockstep,
                                        "vector env, random": vector_random,
                                        "vector env, ahead": vector_ahead,
                                        "vector env, network": vector_network}
        if k <= 16:
            variants["sync vector env, random"] = sync_random
        best = {name: float("inf") for name in variants}
        counted: dict[str, tuple[int, int]] = {}
        for _ in range(repeat):
            for name, run in variants.items():
                n, seconds, ends = run(genome, world, task, k)
                best[name], counted[name] = min(best[name], seconds), (n, ends)
        base = counted["lockstep loop"][0] / best["lockstep loop"]
        for name in variants:
            n, ends = counted[name]
            rate = n / best[name]
            print(f"{k:>4} {name:24} {n:12,} {rate:10,.0f} {rate / base:6.2f} {ends:>6}")


def render_speed(steps: int) -> None:
    """Steps/s with and without a frame per step, one env (phototaxis, lamps drawn)."""
    def run(render: bool) -> float:
        env = KheperaEnv("light_obstacles", "phototaxis", steps=steps,
                         render_mode="rgb_array" if render else None)
        env.reset(seed=SEED)
        t0 = time.process_time()
        for _ in range(steps):
            _, _, terminated, truncated, _ = env.step(np.array([0.3, 0.25]))
            if render:
                env.render()
            if terminated or truncated:
                env.reset()
        return steps / (time.process_time() - t0)

    plain, drawn = run(False), run(True)
    frame_s = 1.0 / drawn - 1.0 / plain
    print(f"\nrender (rgb_array, 480 px): {plain:,.0f} steps/s without, {drawn:,.0f} with a "
          f"frame per step: {1.0 / max(frame_s, 1e-9):,.0f} frames/s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=500, help="T, control steps")
    parser.add_argument("--repeat", type=int, default=2, help="best of R rounds")
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 16, 64], help="K values")
    parser.add_argument("--smoke", action="store_true", help="tiny: K = 1, 4, T = 20, R = 1")
    args = parser.parse_args()
    sizes, steps, repeat = ([1, 4], 20, 1) if args.smoke else (args.sizes, args.steps,
                                                               args.repeat)
    measure("obstacle avoidance in challenging (the Braitenberg avoider as the baseline)",
            load_genome(ROOT / "experiments" / "braitenberg.json"), load_world("challenging"),
            TaskConfig(steps=steps), sizes, repeat)
    measure("phototaxis in light_open (the phototaxis champion as the baseline)",
            load_genome(ROOT / "experiments" / "phototaxis_champion.json"),
            load_world("light_open"), TaskConfig(kind="phototaxis", steps=steps), sizes, repeat)
    render_speed(steps)


if __name__ == "__main__":
    main()
