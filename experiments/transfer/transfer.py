"""Issue 38's transfer test: evolve with the default and with the calibrated model, test both
champions on an emulated robot with hidden parameters through ``ens3 transfer``.

    nice -n 10 python experiments/transfer/transfer.py HIDDEN.toml --seeds 1 2 3 4 5 \\
        --out experiments/transfer/results.json

HIDDEN.toml is the emulator's robot file (RobotConfig fields plus an ``[emulator]`` table); keep
it out of the repository. For each model (default.toml, calibrated.toml) and seed, with real
processes: ``ens3 robot-emulator --robot HIDDEN --world simple --lockstep`` on a pty (one dt per
D command: a robot-worker late on a loaded machine does not let the robot run on), ``ens3
coordinator --linger``, one ``ens3 worker``; when the last generation is in (its champion is
queued for one robot episode by ``[robot_tests]``), ``ens3 transfer DB:best --episodes E`` queues
E more; then ``ens3 robot-worker --between reposition --speedup 1000`` runs them and the run ends.
``ens3 transfer-report DB --json`` gives the rows; the table printed at the end is docs/robot.md's.
"""

from __future__ import annotations

import argparse
import json
import os
import select
import signal
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ENS3 = [sys.executable, "-m", "ens3"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start(args: list[str], log: Path) -> subprocess.Popen[str]:
    return subprocess.Popen([*ENS3, *args], stdout=subprocess.PIPE, stderr=log.open("w"),
                            text=True)


def wait_line(proc: subprocess.Popen[str], want: str, timeout: float) -> str:
    """Read proc's stdout until a line containing ``want``; return it."""
    assert proc.stdout is not None
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if select.select([proc.stdout], [], [], 0.5)[0]:
            line = proc.stdout.readline()
            if not line:
                raise RuntimeError(f"{proc.args!r} ended before printing {want!r}")
            if want in line:
                return line.strip()
    raise RuntimeError(f"{proc.args!r}: no {want!r} in {timeout} s")


def stop(proc: subprocess.Popen[str]) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def one_run(model: str, seed: int, hidden: Path, work: Path, episodes: int,
            speedup: float) -> list[dict[str, object]]:
    db = work / f"{model}-s{seed}.sqlite"
    db.unlink(missing_ok=True)
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    procs: list[subprocess.Popen[str]] = []
    try:
        emu = start(["robot-emulator", "--robot", str(hidden), "--world", "simple",
                     "--speedup", str(speedup), "--seed", str(seed), "--lockstep"], work / f"{model}-s{seed}.emu")
        procs.append(emu)
        pty = wait_line(emu, "/dev/", 120)
        coord = start(["coordinator", str(HERE / f"{model}.toml"), "--db", str(db), "--seed",
                       str(seed), "--listen", endpoint, "--linger", "1800"],
                      work / f"{model}-s{seed}.coord")
        procs.append(coord)
        worker = start(["worker", "--connect", endpoint, "-n", "1"], work / f"{model}-s{seed}.wk")
        procs.append(worker)
        wait_line(coord, "gen   19", 1800)
        time.sleep(2.0)  # the last generation's row is written after its line
        queued = subprocess.run([*ENS3, "transfer", f"{db}:best", "--connect", endpoint,
                                 "--episodes", str(episodes)], capture_output=True, text=True,
                                check=True)
        print(f"  {queued.stdout.strip()}", flush=True)
        robot = subprocess.Popen(  # its stdout (one line per job, late steps included) kept
            [*ENS3, "robot-worker", "--port", pty, "--connect", endpoint, "--between",
             "reposition", "--speedup", str(speedup)],
            stdout=(work / f"{model}-s{seed}.robot").open("w"), stderr=subprocess.STDOUT,
            text=True)
        procs.append(robot)
        coord.wait(1800)
    finally:
        for proc in reversed(procs):
            stop(proc)
    report = subprocess.run([*ENS3, "transfer-report", str(db), "--json"], capture_output=True,
                            text=True, check=True)
    rows: list[dict[str, object]] = json.loads(report.stdout)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("hidden", type=Path, help="the emulator's robot file (hidden truth)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    parser.add_argument("--episodes", type=int, default=4, help="ens3 transfer --episodes")
    parser.add_argument("--speedup", type=float, default=1000.0,
                        help="the robot-worker's (the emulator is in --lockstep)")
    parser.add_argument("--models", nargs="+", default=["default", "calibrated"])
    parser.add_argument("--work", type=Path, default=Path("runs/transfer"))
    parser.add_argument("--out", type=Path, default=HERE / "results.json")
    args = parser.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    results: dict[str, list[dict[str, object]]] = {m: [] for m in args.models}
    for seed in args.seeds:
        for model in results:
            t0 = time.monotonic()
            rows = one_run(model, seed, args.hidden.resolve(), args.work, args.episodes,
                           args.speedup)
            for row in rows:
                row["seed"] = seed
            results[model].extend(rows)
            print(f"{model} seed {seed}: {len(rows)} row(s) in {time.monotonic() - t0:.0f} s: "
                  + "; ".join(f"ratio {r['ratio']}, robot bumps {r['robot_bumps']}/"
                              f"{r['robot_episodes']}" for r in rows), flush=True)
            args.out.write_text(json.dumps(results, indent=1))
    print_table(results)


def print_table(results: dict[str, list[dict[str, object]]]) -> None:
    print("| model | seed | champion | sim fitness | robot fitness | robot/sim | sim bumps | "
          "robot bumps |")
    print("|---|---|---|---|---|---|---|---|")
    for model, rows in results.items():
        for r in rows:
            print(f"| {model} | {r['seed']} | {r['number']} | {r['sim_fitness']:.1f} | "
                  f"{r['robot_fitness']:.1f} | {r['ratio']:.2f} | "
                  f"{r['sim_bumps']}/{r['sim_episodes']} | {r['robot_bumps']}/"
                  f"{r['robot_episodes']} |")
    for model, rows in results.items():
        ratios = [float(r["ratio"]) for r in rows]  # type: ignore[arg-type]
        bumps = sum(int(r["robot_bumps"]) for r in rows)  # type: ignore[call-overload]
        eps = sum(int(r["robot_episodes"]) for r in rows)  # type: ignore[call-overload]
        if ratios:
            print(f"{model}: median robot/sim {statistics.median(ratios):.2f} over "
                  f"{len(ratios)} champions; robot bump rate {bumps}/{eps}")


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    main()
