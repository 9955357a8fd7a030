"""Issue 38's transfer test in simulated time: the table of docs/robot.md, "The transfer test".

    nice -n 10 python experiments/transfer/virtual.py HIDDEN.toml --seeds 1 2 3 4 5 \\
        --out experiments/transfer/virtual.json

For each seed and model (default.toml, calibrated.toml): evolve in this process (``ens3 run
--inline``), then run the champion E episodes on the emulated robot of HIDDEN.toml (the
emulator's firmware, :class:`EmulatedKhepera` with the file's hidden truth, spoken to through
the serial codec and :class:`KheperaLink` by the robot-worker's own :class:`KheperaBody` and
episode loop, in simulated time: ``ens3/worker/robot/virtual.py``), and E episodes in the
simulator with the model it was evolved with, from the same start poses. robot/sim is the
ratio of the two means. The same thing through real processes, a pty and ``ens3 transfer`` is
transfer.py; it takes about 4 minutes a run on a shared 2-core machine, this about one.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
from pathlib import Path

import numpy as np

from ens3.api import evaluate, open_db, run_experiment
from ens3.common.network import Network
from ens3.common.robot import RobotConfig, load_robot
from ens3.common.task import TaskConfig
from ens3.common.world import load_world
from ens3.worker.episode import run_episode
from ens3.worker.robot.emulator import EmulatedKhepera, emulated_body
from ens3.worker.robot.khepera import KheperaBody
from ens3.worker.robot.protocol import KheperaLink
from ens3.worker.robot.virtual import VirtualPort, VirtualTime

HERE = Path(__file__).resolve().parent
WORLD = "simple"
STEPS = 400


def robot_episodes(genome: object, model: RobotConfig, hidden: Path, starts: list[tuple[float, float, float]],
                   seed: int) -> list[tuple[float, bool]]:
    world = load_world(WORLD)
    task = TaskConfig(kind="obstacle", steps=STEPS)
    out = []
    for k, (x, y, theta) in enumerate(starts):
        body, _, _ = emulated_body(world, str(hidden), 1000 * seed + k, (x, y, math.radians(theta)))
        emulator = EmulatedKhepera(body)
        clock = VirtualTime(emulator)
        robot = KheperaBody(KheperaLink(VirtualPort(emulator)), model, clock=clock.clock,
                            sleep=clock.sleep)
        r = run_episode(Network(genome), robot, task)  # type: ignore[arg-type]
        out.append((float(r.fitness), bool(r.bumped)))
    return out


def one(model_name: str, seed: int, hidden: Path, work: Path, episodes: int) -> dict[str, object]:
    db = work / f"{model_name}-s{seed}.sqlite"
    db.unlink(missing_ok=True)
    run_experiment(HERE / f"{model_name}.toml", db=db, seed=seed)
    with open_db(db) as run:
        genome = run.network("best")
    model = RobotConfig() if model_name == "default" else load_robot(HERE / "robot.toml")
    rng = np.random.default_rng(seed)
    world = load_world(WORLD)
    starts = [world.sample_start(rng) for _ in range(episodes)]
    degrees = [(x, y, math.degrees(t)) for x, y, t in starts]
    sim = [evaluate(genome, WORLD, seed=seed, start=s, steps=STEPS, task="obstacle",
                    robot=model).episodes[0] for s in degrees]
    real = robot_episodes(genome, model, hidden, degrees, seed)
    sim_f = statistics.mean(r.fitness for r in sim)
    robot_f = statistics.mean(f for f, _ in real)
    return {"model": model_name, "seed": seed, "sim_fitness": sim_f, "robot_fitness": robot_f,
            "ratio": robot_f / sim_f if sim_f else float("nan"),
            "sim_bumps": sum(r.bumped for r in sim), "robot_bumps": sum(b for _, b in real),
            "episodes": episodes}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("hidden", type=Path)
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    parser.add_argument("--episodes", type=int, default=6)
    parser.add_argument("--work", type=Path, default=Path("runs/transfer-virtual"))
    parser.add_argument("--out", type=Path, default=HERE / "virtual.json")
    args = parser.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, object]] = []
    for seed in args.seeds:
        for model in ("default", "calibrated"):
            row = one(model, seed, args.hidden.resolve(), args.work, args.episodes)
            rows.append(row)
            print(json.dumps(row), flush=True)
            args.out.write_text(json.dumps(rows, indent=1))
    table(rows)


def table(rows: list[dict[str, object]]) -> None:
    print("| model | seed | sim fitness | robot fitness | robot/sim | sim bumps | robot bumps |")
    print("|---|---|---|---|---|---|---|")
    for r in sorted(rows, key=lambda r: (str(r["model"]) != "default", int(r["seed"]))):  # type: ignore[call-overload]
        print(f"| {r['model']} | {r['seed']} | {r['sim_fitness']:.1f} | {r['robot_fitness']:.1f} "
              f"| {r['ratio']:.2f} | {r['sim_bumps']}/{r['episodes']} | "
              f"{r['robot_bumps']}/{r['episodes']} |")
    for model in ("default", "calibrated"):
        mine = [r for r in rows if r["model"] == model]
        if mine:
            ratios = [float(r["ratio"]) for r in mine]  # type: ignore[arg-type]
            bumps = sum(int(r["robot_bumps"]) for r in mine)  # type: ignore[call-overload]
            eps = sum(int(r["episodes"]) for r in mine)  # type: ignore[call-overload]
            print(f"**{model}**: median robot/sim {statistics.median(ratios):.2f} over "
                  f"{len(mine)} seeds; robot bumps {bumps}/{eps}")


if __name__ == "__main__":
    main()
