"""Choose a phototaxis run's champion by re-testing its last elites in training-side worlds
(docs/phototaxis.md, third round of issue 19): never a held-out world.

    python experiments/phototaxis_select.py RUN.sqlite -o NET.json [--last 109] [--gens 10] [--top 3]

Candidates: the `top` best members of each of the generations last−gens+1 … last (distinct
individuals; `last` defaults to the run's last generation). Each runs 10 episodes of 2000
steps, seed 23 (neither an evolution seed nor the held-out re-test's 11), in `light_mid`,
`light_anywhere`, `light_search` (stages of experiments/phototaxis.toml), `light_hidden` and
`light_centre` (worlds of experiments/worlds/ that are no stage and not held out). Its score is
approach and stay in the worst of those worlds, then the mean over them; the best candidate is
written to NET.json (the first one on a tie, in generation order).
"""

from __future__ import annotations

import argparse
import json
import sqlite3
from pathlib import Path

from ens3.common.network import parse_genome, save_genome
from ens3.common.robot import RobotConfig
from ens3.common.seeding import cli_episode_seed
from ens3.common.task import TaskConfig
from ens3.common.world import load_world
from ens3.worker.behaviour import phototaxis_behaviour
from ens3.worker.evaluate import evaluate_episodes

HERE = Path(__file__).parent / "worlds"
WORLDS = ("light_mid", "light_anywhere", "light_search", "light_hidden", "light_centre")
SEED = 23


def candidates(db: sqlite3.Connection, last: int, gens: int, top: int) -> list[int]:
    out: list[int] = []
    for g in range(last - gens + 1, last + 1):
        for (n,) in db.execute("SELECT number FROM members WHERE generation = ? AND fitness IS NOT "
                               "NULL ORDER BY fitness DESC LIMIT ?", (g, top)):
            if n not in out:
                out.append(n)
    return out


def stays(genome, world, episodes: int, steps: int) -> float:
    task = TaskConfig(kind="phototaxis", steps=steps)
    results = evaluate_episodes([genome] * episodes, [world] * episodes, RobotConfig(), task,
                                [cli_episode_seed(SEED, k) for k in range(episodes)], trace=True)
    return sum(phototaxis_behaviour(r, world, RobotConfig(), steps)["approach_and_stay"]
               for r in results) / episodes


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("db")
    ap.add_argument("-o", "--output", required=True)
    ap.add_argument("--last", type=int, help="last generation of the window (default: the run's)")
    ap.add_argument("--gens", type=int, default=10)
    ap.add_argument("--top", type=int, default=3)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--steps", type=int, default=2000)
    args = ap.parse_args()
    db = sqlite3.connect(f"file:{args.db}?mode=ro", uri=True)
    last = args.last if args.last is not None else \
        db.execute("SELECT MAX(generation) FROM members").fetchone()[0]
    worlds = [load_world(str(HERE / f"{name}.toml")) for name in WORLDS]
    best = None
    for n in candidates(db, last, args.gens, args.top):
        row = db.execute("SELECT genome FROM individuals WHERE number = ?", (n,)).fetchone()
        genome = parse_genome(json.loads(row[0]), f"{args.db}:{n}")
        fractions = [stays(genome, w, args.episodes, args.steps) for w in worlds]
        score = (min(fractions), sum(fractions) / len(fractions))
        print(f"individual {n}: " + ", ".join(f"{w} {100 * f:.0f} %"
                                              for w, f in zip(WORLDS, fractions, strict=True)), flush=True)
        if best is None or score > best[0]:
            best = (score, n, genome)
    assert best is not None, "no candidates"
    save_genome(best[2], args.output)
    print(f"chosen: individual {best[1]} (worst world {100 * best[0][0]:.0f} %, "
          f"mean {100 * best[0][1]:.0f} %) -> {args.output}")


if __name__ == "__main__":
    main()
