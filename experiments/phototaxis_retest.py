"""Re-test phototaxis champions on the held-out worlds (docs/phototaxis.md): 20 fresh episodes
each (seed 11, never an evolution seed, unless ``--seed`` says otherwise: 12 for a second
look), 2000 steps (the paper's episode length) unless ``--steps`` says otherwise; prints one
table row per champion.

    python experiments/phototaxis_retest.py NET.json [NET.json ...] [--episodes 20] [--steps 2000] [--seed 11] [--set second|third]

``--set second`` re-tests on the second held-out set (``experiments/worlds/light_second_*``):
harder worlds written after the fourth round's champions were chosen (docs/phototaxis.md);
``--set third`` on the third (``light_third_*``), written in the sixth round before any of its
champions was run in it.

Per world: approach and stay (reached a lamp facing it within 100 mm, never left its disc, no
bump), and for the moving lamp also the median follow fraction (within 150 mm after reaching
it) and how many episodes followed ≥ 60 % of the time. The last column says whether the
champion meets issue 19's bar: approach and stay in ≥ 70 % of the episodes of every still-lamp
world and a median follow fraction ≥ 60 %.
"""

from __future__ import annotations

import statistics
from pathlib import Path

from ens3.common import limits as L
from ens3.common.errors import ScriptParser, int_in, script_main
from ens3.common.network import Genome, load_genome
from ens3.common.robot import RobotConfig
from ens3.common.seeding import cli_episode_seed
from ens3.common.task import TaskConfig
from ens3.common.world import load_world
from ens3.worker.behaviour import episode_behaviours
from ens3.worker.evaluate import evaluate_episodes

HERE = Path(__file__).parent / "worlds"
SETS = {  # name: (still-lamp worlds, the moving-lamp world)
    "heldout": (("light_heldout_mid", "light_heldout_behind", "light_heldout_obstacles",
                 "light_heldout_open"), "light_heldout_moving"),
    # written after the fourth round's champions were chosen; never used to choose one
    "second": (("light_second_mid800", "light_second_rect", "light_second_obstacles",
                "light_second_screen", "light_second_screen_far", "light_second_corner",
                "light_second_corner_far"), "light_second_moving"),
    # written in the sixth round before any champion was run in it; never used to choose one
    "third": (("light_third_partial", "light_third_partial_far", "light_third_nook",
               "light_third_two_screens", "light_third_long", "light_third_small",
               "light_third_cylinders"), "light_third_moving"),
}
STAY, MOVING = SETS["heldout"]
STAY_BAR, FOLLOW_BAR = 0.7, 0.6  # issue 19's acceptance bar


def behaviours(genome: Genome, world_name: str, episodes: int, steps: int,
               seed: int = 11) -> list[dict]:
    world = load_world(str(HERE / f"{world_name}.toml"))
    task = TaskConfig(kind="phototaxis", steps=steps)
    seeds = [cli_episode_seed(seed, k) for k in range(episodes)]
    results = evaluate_episodes([genome] * episodes, [world] * episodes, RobotConfig(), task,
                                seeds, trace=True)
    return episode_behaviours(results, [world] * episodes, seeds, RobotConfig(), steps)


def row(net: str, genome: Genome, episodes: int, steps: int, seed: int = 11,
        worlds: str = "heldout") -> str:
    stay, moving = SETS[worlds]
    cells, meets = [], True
    for name in stay:
        b = behaviours(genome, name, episodes, steps, seed)
        stayed = sum(x["approach_and_stay"] for x in b) / episodes
        meets = meets and stayed >= STAY_BAR
        cells.append(f"{100 * stayed:.0f} %")
    b = behaviours(genome, moving, episodes, steps, seed)
    follow = [x["follow_fraction"] or 0.0 for x in b]  # never reached: followed for none of it
    good = sum(f >= FOLLOW_BAR for f in follow)
    meets = meets and statistics.median(follow) >= FOLLOW_BAR
    cells.append(f"{100 * statistics.median(follow):.0f} % ({good}/{episodes} ≥ 60 %)")
    cells.append("**yes**" if meets else "no")
    return f"| {net} | " + " | ".join(cells) + " |"


def main() -> None:
    ap = ScriptParser(prog=Path(__file__).name)
    ap.add_argument("nets", nargs="+")
    ap.add_argument("--episodes", type=int_in(1, 1000), default=20)
    ap.add_argument("--steps", type=int_in(1, L.MAX_STEPS), default=2000)
    ap.add_argument("--seed", type=int_in(0, L.MAX_ID), default=11,
                    help="episode seed (default 11, the re-test's)")
    ap.add_argument("--set", default="heldout", choices=sorted(SETS),
                    help="heldout (default); second: the harder set of the fifth round; third: the sixth round's")
    args = ap.parse_args()
    genomes = [load_genome(net) for net in args.nets]  # every file read before the table starts
    stay, moving = SETS[args.set]
    print("| champion | " + " | ".join(stay) + f" | {moving}: median follow | meets the bar |")
    print("|---" * (len(stay) + 3) + "|")
    for net, genome in zip(args.nets, genomes, strict=True):
        print(row(net, genome, args.episodes, args.steps, args.seed, args.set), flush=True)


if __name__ == "__main__":
    script_main(main, Path(__file__).name)
