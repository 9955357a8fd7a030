"""Re-test phototaxis champions on the held-out worlds (docs/phototaxis.md): 20 fresh episodes
each (seed 11, never an evolution seed), the training length; prints one table row per champion.

    python experiments/phototaxis_retest.py NET.json [NET.json ...] [--episodes 20] [--steps 600]

Per world: approach and stay (reached a lamp facing it within 100 mm, never left its disc, no
bump), and for the moving lamp also the median follow fraction (within 150 mm after reaching
it) and how many episodes followed ≥ 60 % of the time.
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from ens3.common.network import load_genome
from ens3.common.robot import RobotConfig
from ens3.common.seeding import cli_episode_seed
from ens3.common.task import TaskConfig
from ens3.common.world import load_world
from ens3.worker.behaviour import phototaxis_behaviour
from ens3.worker.evaluate import evaluate_episodes

HERE = Path(__file__).parent / "worlds"
STAY = ("light_heldout_mid", "light_heldout_behind", "light_heldout_obstacles",
        "light_heldout_open")
MOVING = "light_heldout_moving"


def behaviours(net: str, world_name: str, episodes: int, steps: int) -> list[dict]:
    genome, world = load_genome(net), load_world(str(HERE / f"{world_name}.toml"))
    task = TaskConfig(kind="phototaxis", steps=steps)
    results = evaluate_episodes([genome] * episodes, [world] * episodes, RobotConfig(), task,
                                [cli_episode_seed(11, k) for k in range(episodes)], trace=True)
    return [phototaxis_behaviour(r, world, RobotConfig(), steps) for r in results]


def row(net: str, episodes: int, steps: int) -> str:
    cells = []
    for name in STAY:
        b = behaviours(net, name, episodes, steps)
        cells.append(f"{100 * sum(x['approach_and_stay'] for x in b) / episodes:.0f} %")
    b = behaviours(net, MOVING, episodes, steps)
    follow = [x["follow_fraction"] or 0.0 for x in b]
    good = sum(f >= 0.6 for f in follow)
    cells.append(f"{100 * statistics.median(follow):.0f} % ({good}/{episodes} ≥ 60 %)")
    return f"| {net} | " + " | ".join(cells) + " |"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("nets", nargs="+")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--steps", type=int, default=600)
    args = ap.parse_args()
    print("| champion | " + " | ".join(STAY) + f" | {MOVING}: median follow |")
    print("|---" * (len(STAY) + 2) + "|")
    for net in args.nets:
        print(row(net, args.episodes, args.steps), flush=True)


if __name__ == "__main__":
    main()
