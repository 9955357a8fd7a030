"""How fast ENS³ finds good obstacle avoidance: generations to a good champion, over seeds.

Runs experiments/obstacle_avoidance.toml inline (one process per seed, --jobs at a time). Every
10 generations, the champion (best of that generation) is re-tested on 10 fresh 2000-step
episodes in `challenging`, the harder world, whatever stage the run was in.

"Good" (the README's bar): the champion survives at least 8 of the 10 episodes with a mean
F_α of at least 1500 (of 4000 possible: 2 per step at full speed straight ahead), i.e. it
moves fast and mostly straight, turns at walls and lasts the episode. The hand-made
Braitenberg avoider (experiments/braitenberg.json) is re-tested the same way, as a baseline.

    python bench/evolution.py [--seeds 1 2 3 4 5] [--jobs 2] [--generations 100]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from ens3.common.network import Genome, load_genome
from ens3.common.robot import RobotConfig
from ens3.common.seeding import cli_episode_seed
from ens3.common.task import TaskConfig
from ens3.common.world import load_world
from ens3.coordinator.store.sqlite import Store
from ens3.worker.evaluate import evaluate_episode

ROOT = Path(__file__).resolve().parents[1]
EXPERIMENT = ROOT / "experiments" / "obstacle_avoidance.toml"
RETESTS = 10
GOOD_SURVIVED = 8
GOOD_FITNESS = 1500.0


def run(experiment: Path, seed: int, generations: int, out: Path) -> Path:
    db = out / f"seed{seed}.sqlite"
    subprocess.run([sys.executable, "-m", "ens3", "run", str(experiment), "--inline", "--seed",
                    str(seed), "--generations", str(generations), "--db", str(db)],
                   check=True, capture_output=True, cwd=ROOT)
    return db


def retest(genome: Genome, seed: int, steps: int | None = None) -> tuple[float, int]:
    """Mean fitness and episodes survived of 10 fresh episodes in `challenging`."""
    task = TaskConfig() if steps is None else TaskConfig(steps=steps)
    world, robot = load_world("challenging"), RobotConfig()
    runs = [evaluate_episode(genome, world, robot, task, cli_episode_seed(1000 + seed, k))
            for k in range(RETESTS)]
    return float(np.mean([r.fitness for r in runs])), sum(r.steps == task.steps for r in runs)


def is_good(mean: float, survived: int) -> bool:
    return survived >= GOOD_SURVIVED and mean >= GOOD_FITNESS


def summarise(seed: int, db: Path, steps: int | None = None) -> str:
    with Store.open(db, readonly=True) as store:
        run_id = store.latest_run().id  # type: ignore[union-attr]
        champions = []
        g = 0
        while (info := store.generation(run_id, g)) is not None and info.stats:
            champions.append(store.individual(run_id, info.stats["best_individual"]))
            g += 1
    first_good = None
    for g in range(9, len(champions), 10):
        genome = Genome.model_validate(champions[g].genome)  # type: ignore[union-attr]
        if is_good(*retest(genome, seed, steps)):
            first_good = g
            break
    final = Genome.model_validate(champions[-1].genome)  # type: ignore[union-attr]
    mean, survived = retest(final, seed, steps)
    good = "—" if first_good is None else str(first_good)
    return (f"seed {seed}: first good champion at generation {good:>3}   final champion "
            f"{len(final.hidden_ids)} hidden / {len(final.synapses):>2} synapses: mean "
            f"{mean:6.1f}, survived {survived}/{RETESTS}{'  good' if is_good(mean, survived) else ''}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--generations", type=int, default=100)
    ap.add_argument("--experiment", type=Path, default=EXPERIMENT)
    ap.add_argument("--smoke", action="store_true",
                    help="a tiny size (seconds): one seed, the test suite's tiny experiment")
    a = ap.parse_args()
    if a.smoke:
        a.seeds, a.jobs, a.generations = [1], 1, 2
        a.experiment = ROOT / "tests" / "integration" / "tiny.toml"
    steps = 30 if a.smoke else None  # the re-tests' episode length (None: the task's)
    with tempfile.TemporaryDirectory() as d, ThreadPoolExecutor(a.jobs) as pool:
        dbs = list(pool.map(lambda s: run(a.experiment, s, a.generations, Path(d)), a.seeds))
        for seed, db in zip(a.seeds, dbs, strict=True):
            print(summarise(seed, db, steps), flush=True)
    mean, survived = retest(load_genome(ROOT / "experiments" / "braitenberg.json"), 0, steps)
    print(f"baseline, the hand-made Braitenberg avoider: mean {mean:6.1f}, "
          f"survived {survived}/{RETESTS}")


if __name__ == "__main__":
    main()
