"""What one episode request of the workbench costs: CPU seconds per robot-step and per
synapse-step, fitted, beside the figures the workbench's bound uses (``workbench.episodes``).

    .venv/bin/python bench/episode_cost.py            # the full grid (~4 min of CPU)
    .venv/bin/python bench/episode_cost.py --smoke    # a tiny grid, short episodes
    .venv/bin/python bench/episode_cost.py --json     # the figures as one JSON line as well

Both requests a page may send are timed as the episode child runs them (``episodes.think``: one
traced episode; ``episodes.lesion_table``: every lesion of the network, its episodes in lockstep
batches), in this process, in CPU seconds (``time.process_time``: what the request takes from
the machine, not what other processes on a loaded machine take from it), the median of
``--repeat`` runs after one warm-up run of each kind (the simulator's kernels are compiled or
loaded once per process; the workbench's episode children are warmed before their first
request). The networks hold the robot still (tiny weights), so no episode ends early on a bump:
every planned step is run, and that is the most a request can cost.

For each kind, ``seconds = a · robot_steps + b · synapse_steps + c`` is fitted by least squares
of the relative errors (numpy ``lstsq``) over a grid of network sizes, steps and episodes, where robot_steps = episodes
× steps and synapse_steps = robot_steps × (synapses + neurons). Printed: a, b, c, the fit's
worst relative error on the grid, the coefficients the bound uses and their ratio to the fitted
ones (≥ 1: the bound is on the safe side), the most any request of the grid cost beside the
bound's estimate of it (≤ 1: the bound never underestimated), and one request outside the grid — the issue-35
lesion cut to a tenth of its steps (6 self-loops, 20 episodes, 2,000 steps) — measured beside
what both models predict (a ratio).
"""

from __future__ import annotations

import argparse
import functools
import json
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ens3.common.world import World, load_world
from ens3.workbench import episodes
from ens3.workbench.episodes import EPISODE_COST, LESION_COST, CostModel, EpisodeRequest


def network(hidden: int, synapses: int, loops: int = 0) -> dict[str, Any]:
    """8 inputs, 2 motors, ``hidden`` more neurons; ``synapses`` among them
    (``loops`` of them self-loops), all of weight 0: the robot only drifts (motor noise),
    never far enough to bump."""
    ids = list(range(8, 10 + hidden))
    pairs = [(s, t) for t in ids for s in range(8 + len(ids)) if s != t][:synapses - loops]
    pairs += [(i, i) for i in ids[:loops]]
    assert len(pairs) == synapses, (hidden, synapses, loops)
    return {"format": "ens3.network/1", "inputs": 8, "outputs": 2,
            "neurons": [{"id": i, "bias": 0.0} for i in ids],
            "synapses": [{"source": s, "target": t, "weight": 0.0} for s, t in pairs]}


def cpu(fn: Callable[[], Any], repeat: int) -> float:
    """The median CPU seconds of ``repeat`` calls."""
    times = []
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return statistics.median(times)


def counts(req: EpisodeRequest, lesion: bool) -> tuple[int, int]:
    """(robot_steps, synapse_steps) of a request: what the bound counts."""
    genome = episodes.checked_genome(req.genome)
    runs = episodes.lesion_runs(genome, req.episodes) if lesion else 1
    steps = episodes.task_for(genome, req.steps).steps * runs
    return steps, steps * (len(genome.synapses) + len(genome.neurons))


def measure(points: list[EpisodeRequest], lesion: bool, world: World,
            repeat: int) -> list[tuple[int, int, float]]:
    """(robot_steps, synapse_steps, CPU seconds) of each request."""
    run = episodes.run_lesions if lesion else episodes.run_episode
    rows = []
    for req in points:
        got = run(req, world)
        bumps = got["intact"]["bumped"] + sum(r["bumped"] for r in got["rows"]) if lesion \
            else got["bumped"]
        assert bumps == 0, "a robot bumped: an episode ended early"
        rows.append((*counts(req, lesion), cpu(functools.partial(run, req, world), repeat)))
    return rows


def fit(rows: list[tuple[int, int, float]]) -> tuple[np.ndarray, float]:
    """(a, b, c) of ``seconds = a·robot + b·synapse + c`` and the worst relative error; the
    squares summed are of relative errors (each row divided by its time), so the small
    requests count as much as the big ones."""
    x = np.array([[r, s, 1.0] for r, s, _ in rows])
    y = np.array([t for _, _, t in rows])
    coef, *_ = np.linalg.lstsq(x / y[:, None], np.ones_like(y), rcond=None)
    return coef, float(np.max(np.abs(x @ coef - y) / y))


def grids(smoke: bool) -> tuple[list[EpisodeRequest], list[EpisodeRequest]]:
    """The episode and lesion requests timed: network sizes × steps (× episodes)."""
    scale = 10 if smoke else 1
    think = [EpisodeRequest(genome=network(h, n), world="simple", steps=s // scale)
             for h, n in ([(0, 2), (40, 400), (88, 900)] if smoke else
                          [(0, 2), (10, 50), (30, 200), (60, 500), (88, 900)])
             for s in ((2000, 6000) if smoke else (2000, 6000, 12000))]
    lesion = [EpisodeRequest(genome=network(h, n, loops), world="simple", steps=s // scale,
                             episodes=e)
              for h, n, loops in ([(4, 6, 6), (20, 100, 0)] if smoke else
                                  [(4, 6, 6), (10, 30, 4), (20, 100, 0), (30, 100, 10)])
              for e, s in ([(2, 500), (4, 1000)] if smoke else
                           [(1, 2000), (4, 500), (10, 1000)])]
    return think, lesion


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--smoke", action="store_true", help="a tiny grid of short episodes")
    ap.add_argument("--json", action="store_true", help="also print the figures as JSON")
    args = ap.parse_args()
    repeat = 1 if args.smoke else args.repeat
    world = load_world("simple")
    warm = EpisodeRequest(genome=network(0, 2, 2), world="simple", steps=20, episodes=1)
    episodes.think(warm, world)  # the kernels, compiled or loaded: not timed
    episodes.lesion_table(warm, world)
    think, lesion = grids(args.smoke)
    figures: dict[str, Any] = {}
    print("CPU seconds = a · robot_steps + b · synapse_steps + c, fitted (median of "
          f"{repeat} run(s) a request)")
    for kind, points, used in (("episode", think, EPISODE_COST), ("lesion", lesion, LESION_COST)):
        rows = measure(points, kind == "lesion", world, repeat)
        (a, b, c), worst = fit(rows)
        figures[kind] = {"robot_step_s": a, "synapse_step_s": b, "fixed_s": c,
                         "worst_fit_error": worst, "points": len(rows),
                         "used_robot_step_s": used.robot_step_s,
                         "used_synapse_step_s": used.synapse_step_s, "budget_s": used.budget_s}
        print(f"  {kind:8s} a = {a * 1e6:7.2f} µs/robot-step   b = {b * 1e9:7.1f} ns/synapse-step"
              f"   c = {c * 1e3:6.1f} ms   ({len(rows)} requests, worst fit error "
              f"{worst:.0%}); one robot-step costs {a / b:,.0f} synapse-steps")
        over = max(t / used.seconds(r, s) for r, s, t in rows)
        figures[kind]["worst_measured_over_bound"] = over
        print(f"  {'':8s} the bound uses a = {used.robot_step_s * 1e6:.2f} µs "
              f"(ratio {used.robot_step_s / a:.2f}), b = {used.synapse_step_s * 1e9:.1f} ns "
              f"(ratio {used.synapse_step_s / b:.2f}); budget {used.budget_s:g} s of CPU; "
              f"measured / the bound's estimate ≤ {over:.2f} over the grid")
    steps = 200 if args.smoke else 2000
    attack = EpisodeRequest(genome=network(4, 6, 6), world="simple", steps=steps, episodes=20)
    robot, synapse = counts(attack, lesion=True)
    took = cpu(functools.partial(episodes.run_lesions, attack, world), repeat)
    fitted = CostModel(figures["lesion"]["robot_step_s"], figures["lesion"]["synapse_step_s"], 0)
    print(f"  check: 6 self-loops × 20 episodes × {steps:,} steps ({robot:,} robot-steps, "
          f"{synapse:,} synapse-steps): {took:.2f} s measured, {fitted.seconds(robot, synapse):.2f}"
          f" s fitted (ratio {took / fitted.seconds(robot, synapse):.2f}), "
          f"{LESION_COST.seconds(robot, synapse):.2f} s by the bound's model "
          f"(ratio {took / LESION_COST.seconds(robot, synapse):.2f}); the full 20,000 steps: "
          f"{LESION_COST.seconds(robot * 20_000 // steps, synapse * 20_000 // steps):.0f}"
          f" s by the bound's model, over the {LESION_COST.budget_s:g} s budget: refused")
    figures["check"] = {"robot_steps": robot, "synapse_steps": synapse, "measured_s": took}
    if args.json:
        print(json.dumps(figures))


if __name__ == "__main__":
    main()
