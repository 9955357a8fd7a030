"""KheperaVectorEnv vs the lockstep loop of ``ens3 evaluate``: robot-steps per second, same run.

For each task, K robots driven by the same network for T control steps — the Braitenberg
avoider in ``challenging`` (it hardly ever bumps), a network that drives straight ahead in
``challenging`` (every robot bumps, each at its own step), the phototaxis champion in
``light_open``:

* **lockstep loop** — ``ens3.worker.evaluate.evaluate_episodes`` on K episodes of T steps (what
  ``ens3 evaluate --episodes K`` runs, the process start-up not counted);
* **vector env** — ``ens3.gym.KheperaVectorEnv(K)`` with ``NetworkPolicy(K)``: T calls of
  ``step``, the policy in the loop, next-step autoreset after bumps (so a step can hold more
  than one cohort);
* **sync vector env** — for K ≤ 32, Gymnasium's ``SyncVectorEnv`` of K ``KheperaEnv``s, the
  usual way to vectorise an env (K separate simulators).

Robot-steps are the steps of the lockstep episodes (they end at a bump) and K·T for the
environments (every sub-env steps each call). Times are CPU time of this process, each
variant the best of R rounds, the variants interleaved in each round, so a shared machine's
load falls on all of them alike; ``ratio`` is a variant's robot-steps/s over the lockstep
loop's at the same K; ``batches`` is the most lockstep batches one vector-env step ran (a
sub-env that autoresets after a bump starts a new one).

    .venv/bin/python bench/gym_speed.py [--steps T] [--repeat R] [--smoke]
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
# no synapses, both wheels at tanh(1.5): into the next wall, each robot at its own step
STRAIGHT = Genome.model_validate({"inputs": 8, "outputs": 2,
                                  "neurons": [{"id": 8, "bias": 1.5}, {"id": 9, "bias": 1.5}]})
Variant = Callable[[Genome, World, TaskConfig, int], tuple[int, float]]


def lockstep(genome: Genome, world: World, task: TaskConfig, k: int) -> tuple[int, float]:
    # sub-env i of the vector env plays episode 0 of seed SEED + i: the same episodes
    seeds = [cli_episode_seed(SEED + i, 0) for i in range(k)]
    t0 = time.process_time()
    out = evaluate_episodes([genome] * k, [world] * k, RobotConfig(), task, seeds)
    return sum(r.steps for r in out), time.process_time() - t0


BATCHES: dict[int, int] = {}  # K -> the most lockstep batches a vector env step ran


def drive(envs: KheperaVectorEnv | SyncVectorEnv, genome: Genome, k: int,
          steps: int) -> tuple[int, float]:
    policy = NetworkPolicy(genome, num_envs=k)
    t0 = time.process_time()
    obs, _ = envs.reset(seed=SEED)
    restarted = np.zeros(k, dtype=bool)
    most = 1
    for _ in range(steps):
        obs, _, terminated, truncated, _ = envs.step(policy(obs))
        policy.reset(restarted)
        restarted = terminated | truncated
        if isinstance(envs, KheperaVectorEnv):
            most = max(most, envs.batches)
    seconds = time.process_time() - t0
    envs.close()
    if isinstance(envs, KheperaVectorEnv):
        BATCHES[k] = most
    return k * steps, seconds


def vector_env(genome: Genome, world: World, task: TaskConfig, k: int) -> tuple[int, float]:
    return drive(KheperaVectorEnv(k, world, task), genome, k, task.steps)


def sync_vector_env(genome: Genome, world: World, task: TaskConfig, k: int) -> tuple[int, float]:
    envs = SyncVectorEnv([lambda: KheperaEnv(world, task) for _ in range(k)])
    return drive(envs, genome, k, task.steps)


def measure(title: str, genome: Genome, world: World, task: TaskConfig, sizes: list[int],
            repeat: int) -> None:
    lockstep(genome, world, task.model_copy(update={"steps": 3}), 1)  # load the kernels first
    print(f"\n{title}: T = {task.steps} steps, best of {repeat}")
    print(f"{'K':>4} {'variant':16} {'robot-steps':>12} {'steps/s':>10} {'ratio':>6} "
          f"{'batches':>8}")
    for k in sizes:
        variants: dict[str, Variant] = {"lockstep loop": lockstep, "vector env": vector_env}
        if k <= 32:
            variants["sync vector env"] = sync_vector_env
        best = {name: float("inf") for name in variants}
        counted: dict[str, int] = {}
        for _ in range(repeat):
            for name, run in variants.items():
                n, seconds = run(genome, world, task, k)
                best[name], counted[name] = min(best[name], seconds), n
        base = counted["lockstep loop"] / best["lockstep loop"]
        for name in variants:
            rate = counted[name] / best[name]
            batches = str(BATCHES[k]) if name == "vector env" else ""
            print(f"{k:>4} {name:16} {counted[name]:12,} {rate:10,.0f} {rate / base:6.2f} "
                  f"{batches:>8}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=500, help="T, control steps")
    parser.add_argument("--repeat", type=int, default=2, help="best of R rounds")
    parser.add_argument("--smoke", action="store_true", help="tiny: K = 1, 4, T = 20, R = 1")
    args = parser.parse_args()
    sizes, steps, repeat = ([1, 4], 20, 1) if args.smoke else ([1, 8, 32, 128], args.steps,
                                                               args.repeat)
    measure("obstacle avoidance in challenging",
            load_genome(ROOT / "experiments" / "braitenberg.json"), load_world("challenging"),
            TaskConfig(steps=steps), sizes, repeat)
    measure("straight ahead in challenging (every robot bumps: autoresets scatter the batch)",
            STRAIGHT, load_world("challenging"), TaskConfig(steps=steps), sizes, repeat)
    measure("phototaxis in light_open",
            load_genome(ROOT / "experiments" / "phototaxis_champion.json"),
            load_world("light_open"), TaskConfig(kind="phototaxis", steps=steps), sizes, repeat)


if __name__ == "__main__":
    main()
