"""``ens3.evaluate_many`` vs a loop of ``ens3.evaluate`` calls: the same results, CPU time.

N different networks (the Braitenberg avoider with every weight and bias jittered), each
for E episodes of T steps in ``challenging``: once as N calls of ``ens3.evaluate`` (each a
lockstep batch of E), once as one ``ens3.evaluate_many`` (one batch of N·E, in batches of up
to 256). Checks the results are identical, then prints each variant's CPU time (best of R)
and the speed-up.

    .venv/bin/python bench/evaluate_many.py [--networks N] [--episodes E] [--steps T]
                                            [--repeat R] [--smoke]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import ens3

ROOT = Path(__file__).resolve().parents[1]


def population(n: int) -> list[ens3.Genome]:
    base = ens3.load_network(ROOT / "experiments" / "braitenberg.json").model_dump()
    rng = np.random.default_rng(0)
    return [ens3.Genome.model_validate({
        **base,
        "neurons": [{**x, "bias": x["bias"] + rng.normal(0, 0.3)} for x in base["neurons"]],
        "synapses": [{**x, "weight": x["weight"] + rng.normal(0, 0.3)}
                     for x in base["synapses"]]}) for _ in range(n)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--networks", type=int, default=32)
    parser.add_argument("--episodes", type=int, default=1)
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--smoke", action="store_true", help="tiny: N = 4, T = 20, R = 1")
    args = parser.parse_args()
    n, e, steps, repeat = (4, 1, 20, 1) if args.smoke else (args.networks, args.episodes,
                                                             args.steps, args.repeat)
    nets = population(n)
    kw = {"episodes": e, "seed": 3, "steps": steps}
    ens3.evaluate(nets[0], "challenging", episodes=1, steps=3)  # load the kernels first
    best = {"evaluate loop": float("inf"), "evaluate_many": float("inf")}
    for _ in range(repeat):
        t0 = time.process_time()
        one = [ens3.evaluate(net, "challenging", **kw) for net in nets]
        best["evaluate loop"] = min(best["evaluate loop"], time.process_time() - t0)
        t0 = time.process_time()
        many = ens3.evaluate_many(nets, "challenging", **kw)
        best["evaluate_many"] = min(best["evaluate_many"], time.process_time() - t0)
        assert [m.episodes for m in many] == [o.episodes for o in one], "results differ"
    robot_steps = sum(r.steps for o in one for r in o.episodes)
    print(f"{n} networks × {e} episode(s) × T = {steps} in challenging ({robot_steps:,} "
          f"robot-steps), best of {repeat}; results identical")
    for name, seconds in best.items():
        print(f"  {name:14} {seconds:8.3f} s CPU  {robot_steps / seconds:10,.0f} robot-steps/s")
    print(f"  speed-up       {best['evaluate loop'] / best['evaluate_many']:8.2f}×")


if __name__ == "__main__":
    main()
