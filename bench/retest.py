"""How fast ``ens3 retest`` runs a suite: every episode of every world in lockstep batches
(``ens3.analysis.retest.successes``) against the baseline of one episode at a time
(``evaluate_episode`` with its trace, then the same judge) — the same counts, measured in the
same run.

    .venv/bin/python bench/retest.py [--suite experiments/suites/obstacles.toml] [--net NET]
                                     [--episodes K] [--steps T] [--json]
    .venv/bin/python bench/retest.py --smoke    # 2 episodes of 50 steps a world

Prints episodes per second both ways and the ratio (lockstep / one at a time).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from ens3.analysis.retest import successes, suite_task
from ens3.common.network import load_genome
from ens3.common.robot import RobotConfig
from ens3.common.seeding import cli_episode_seed
from ens3.common.suite import load_suite
from ens3.worker.criteria import judge
from ens3.worker.evaluate import evaluate_episode, warm_up

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", default=str(ROOT / "experiments" / "suites" / "obstacles.toml"))
    ap.add_argument("--net", default=str(ROOT / "experiments" / "modular" / "module_a.json"))
    ap.add_argument("--episodes", type=int, help="per world (default: the suite's)")
    ap.add_argument("--steps", type=int, help="per episode (default: the suite's)")
    ap.add_argument("--smoke", action="store_true", help="2 episodes of 50 steps a world")
    ap.add_argument("--json", action="store_true", help="one JSON object")
    args = ap.parse_args()
    suite = load_suite(args.suite)
    episodes, steps = (2, 50) if args.smoke else (args.episodes or suite.episodes,
                                                  args.steps or suite.steps)
    suite = suite.model_copy(update={"episodes": episodes, "steps": steps})
    genome, worlds, robot = load_genome(args.net), suite.load_worlds(), RobotConfig()
    warm_up()

    t0 = time.perf_counter()
    lockstep = successes(genome, suite, worlds, robot)
    t_lockstep = time.perf_counter() - t0

    t0 = time.perf_counter()
    single = []
    task = suite_task(suite, genome)
    for world in worlds:
        ok = 0
        for k in range(episodes):
            seed = cli_episode_seed(suite.seed, k)
            ep = evaluate_episode(genome, world, robot, task, seed, trace=True)
            ok += judge(suite.criterion, ep, world.for_episode(seed), robot, steps)
        single.append(ok)
    t_single = time.perf_counter() - t0

    n = episodes * len(worlds)
    figures = {"suite": suite.name, "episodes": n, "steps": steps,
               "lockstep_episodes_per_s": round(n / t_lockstep, 2),
               "single_episodes_per_s": round(n / t_single, 2),
               "ratio": round(t_single / t_lockstep, 2), "same_counts": lockstep == single}
    if args.json:
        print(json.dumps(figures))
        return
    print(f"{suite.name}: {n} episodes of {steps} steps; lockstep {figures['lockstep_episodes_per_s']}"
          f" episodes/s, one at a time {figures['single_episodes_per_s']} episodes/s: "
          f"x{figures['ratio']} (same counts: {figures['same_counts']})")
    if lockstep != single:
        raise SystemExit("the two ways counted differently")


if __name__ == "__main__":
    main()
