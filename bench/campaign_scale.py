"""Campaign at scale: many runs of one campaign served at once by many workers, every run
progressing (issue 20, deliverable 3).

One `ens3 campaign FILE --workers N` process (the coordinator, one dispatcher per run on one
zenoh session, N local sim workers), a campaign of ``--runs`` runs (ENS³ and NEAT arms,
seeds 1…runs/2) all driven at once (``concurrent`` = runs), tiny obstacle-avoidance runs
(``--generations`` generations of 10 individuals, one 100-step episode each) so the dispatch
is what is measured, not the simulator. Baseline in the same invocation: the same campaign
with 2 workers. Read from the campaign's DB afterwards (plain sqlite3):

* wall time and selection evaluations/s;
* per run: when its first generation completed, the longest gap between two of its
  generations completing, whether it finished — "every run progressing" is the largest of
  those gaps against the whole campaign's time;
* how many distinct workers served each run, and Jain's index over the workers' shares.

    python bench/campaign_scale.py [--runs 40] [--workers 64] [--generations 4] [--json] [--smoke]
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import re
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import time
from contextlib import closing
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

EXPERIMENT = """name = "scale"
seed = 1
generations = {generations}
outputs = 2

[task]
kind = "obstacle"
steps = 100
episodes = 1

[selection]
size = 10
min_size = 8
max_size = 14

[[stages]]
world = "challenging"
"""

CAMPAIGN = """name = "scale"
seeds = {seeds}
concurrent = {runs}
threshold = 100.0

[[arms]]
name = "ens3"
experiment = "scale.toml"

[[arms]]
name = "neat"
experiment = "scale.toml"
overrides = {{ algorithm = "neat", neat = {{ pop_size = 10 }} }}

[held_out]
worlds = ["challenging"]
episodes = 1
"""


@dataclass
class Measured:
    workers: int
    runs: int
    wall_s: float  # the whole `ens3 campaign` process, workers' start-up included
    serving_s: float  # first result stored → last generation completed
    evaluations: int
    first_done_s: tuple[float, float]  # median, max over runs: first generation completed
    worst_gap_s: float  # the longest wait of any run between two of its generations
    finished: int
    workers_per_run: tuple[int, int]  # min, median distinct workers that served a run
    jain: float
    # After every run's first generation (each worker has compiled its kernels by then):
    steady_per_s: float = 0.0  # evaluations/s from then to the end
    steady_gap_s: float = 0.0  # the longest wait of any run between two of its generations
    verified: tuple[int, int] = (0, 0)  # results the coordinator re-computed, of those accepted
    backups: tuple[int, int] = (0, 0)  # backup leases at generations' tails, and those that won
    # The worst wait taken apart: what held that run's generation (``_anatomy``).
    worst: dict[str, object] = field(default_factory=dict)

    @property
    def evals_per_s(self) -> float:
        return self.evaluations / self.serving_s


def jain(xs: list[float]) -> float:
    """Jain's fairness index: 1 when every worker did the same share, 1/n when one did all."""
    return sum(xs) ** 2 / (len(xs) * sum(x * x for x in xs)) if xs and any(xs) else 0.0


def campaign(runs: int, workers: int, generations: int) -> Measured:
    with tempfile.TemporaryDirectory() as d:
        (Path(d) / "scale.toml").write_text(EXPERIMENT.format(generations=generations))
        (Path(d) / "c.toml").write_text(CAMPAIGN.format(seeds=runs // 2, runs=runs))
        db = Path(d) / "c.sqlite"
        t = time.time()
        done = subprocess.run([sys.executable, "-m", "ens3", "campaign", f"{d}/c.toml",
                               "--db", str(db), "--workers", str(workers)], cwd=ROOT,
                              capture_output=True, text=True)
        wall = time.time() - t
        if done.returncode != 0:
            sys.exit(f"campaign_scale.py: ens3 campaign failed: {done.stderr.strip()[-500:]}")
        with closing(sqlite3.connect(db)) as con:
            m = _read(con, workers, runs, wall, generations)
            m.worst = _anatomy(con)
        m.verified = _verified(done.stderr)
        m.backups = _backups(done.stderr)
        return m


def _backups(stderr: str) -> tuple[int, int]:
    """Backup leases and backups whose result came first, summed over the runs' lines
    "coordinator: backups leased X, won Y" (each backup leased is one extra evaluation)."""
    found = re.findall(r"backups leased (\d+), won (\d+)", stderr)
    return sum(int(x) for x, _ in found), sum(int(y) for _, y in found)


def _verified(stderr: str) -> tuple[int, int]:
    """Re-computed and accepted results, summed over the runs' lines "coordinator:
    verification re-computed X of Y accepted results"."""
    found = re.findall(r"verification re-computed (\d+) of (\d+) accepted", stderr)
    return sum(int(x) for x, _ in found), sum(int(y) for _, y in found)


def _read(con: sqlite3.Connection, workers: int, runs: int, wall: float,
          generations: int) -> Measured:
    """The figures, timed from the first result stored anywhere (the workers' start-up, 64
    processes importing and compiling on 2 cores, is in the wall time only)."""
    t0 = con.execute("SELECT MIN(created_at) FROM evaluations").fetchone()[0]
    end = con.execute("SELECT MAX(completed_at) FROM generations").fetchone()[0]
    first, gaps, later, served, finished = [], [], [], [], 0
    for (run_id,) in con.execute("SELECT id FROM runs ORDER BY id"):
        times = [t for (t,) in con.execute(
            "SELECT completed_at FROM generations WHERE run_id = ? AND completed_at IS NOT NULL "
            "ORDER BY generation", (run_id,))]
        finished += len(times) >= generations
        if times:
            first.append(times[0] - t0)
            gaps.append(max(b - a for a, b in zip([t0, *times], times, strict=False)))
            later += [b - a for a, b in itertools.pairwise(times)]
        served.append(con.execute("SELECT COUNT(DISTINCT worker_id) FROM evaluations "
                                  "WHERE run_id = ?", (run_id,)).fetchone()[0])
    shares = [float(n) for (n,) in con.execute(
        "SELECT COUNT(*) FROM evaluations GROUP BY worker_id")]
    evaluations = con.execute("SELECT COUNT(*) FROM evaluations e JOIN jobs j ON j.id = e.job_id "
                              "WHERE j.purpose = 'selection'").fetchone()[0]
    t1 = t0 + max(first, default=0.0)
    after = con.execute("SELECT COUNT(*) FROM evaluations WHERE created_at > ?", (t1,)).fetchone()[0]
    steady = (after / (end - t1) if end > t1 else 0.0, max(later, default=0.0))
    return Measured(workers, runs, wall, end - t0, evaluations,
                    (statistics.median(first), max(first)) if first else (0.0, 0.0),
                    max(gaps, default=0.0), finished,
                    (min(served, default=0), int(statistics.median(served)) if served else 0),
                    jain(shares), *steady)


def _anatomy(con: sqlite3.Connection) -> dict[str, object]:
    """The longest wait of any run between two generations (or from the first result to its
    first), taken apart: the loop breeding the generation (previous completed → its jobs
    written), serving it (jobs written → its last result in), and closing it (last result →
    completed: verification, the generation's record); and the job whose result came last —
    how often it was leased, why it last went back, who finally did it."""
    t0 = con.execute("SELECT MIN(created_at) FROM evaluations").fetchone()[0]
    worst: dict[str, object] = {}
    for run_id, g, created, completed in con.execute(
            "SELECT run_id, generation, created_at, completed_at FROM generations "
            "WHERE completed_at IS NOT NULL ORDER BY run_id, generation").fetchall():
        prev = con.execute("SELECT completed_at FROM generations WHERE run_id = ? AND "
                           "generation = ?", (run_id, g - 1)).fetchone()
        start = prev[0] if prev else max(t0, created)
        if completed - start <= float(str(worst.get("wait_s", -1.0))):
            continue
        last = con.execute(
            "SELECT j.id, j.attempts, j.last_error, j.lease_owner, j.done_at, e.duration_s "
            "FROM jobs j LEFT JOIN evaluations e ON e.job_id = j.id WHERE j.run_id = ? AND "
            "j.generation = ? AND j.purpose = 'selection' ORDER BY j.done_at DESC LIMIT 1",
            (run_id, g)).fetchone()
        worst = {"run": run_id, "generation": g, "wait_s": round(completed - start, 1),
                 "breeding_s": round(max(0.0, created - start), 1),
                 "serving_s": round((last[4] or created) - max(start, created), 1),
                 "closing_s": round(completed - (last[4] or created), 1),
                 "last_job": last[0], "leases": last[1], "last_given_back": last[2],
                 "done_by": last[3], "episode_s": round(last[5] or 0.0, 2)}
    return worst


def _show(m: Measured) -> None:
    print(f"{m.runs} runs, {m.workers:2d} workers: {m.evaluations} selection evaluations in "
          f"{m.serving_s:.1f} s, {m.evals_per_s:.0f}/s ({m.wall_s:.1f} s wall with start-up); "
          f"{m.finished} of {m.runs} runs finished")
    print(f"   first generation done {m.first_done_s[0]:.1f} s after the first result (median "
          f"run), {m.first_done_s[1]:.1f} s (last run); longest wait of any run for its next "
          f"generation {m.worst_gap_s:.1f} s ({m.worst_gap_s / m.serving_s:.0%} of the serving "
          "time)")
    print(f"   after every run's first generation: {m.steady_per_s:.0f} evaluations/s, the longest "
          f"wait of any run between two of its generations {m.steady_gap_s:.1f} s")
    print(f"   distinct workers serving a run: min {m.workers_per_run[0]}, median "
          f"{m.workers_per_run[1]}; Jain's index over the {m.workers} workers {m.jain:.3f}; "
          f"the coordinator re-computed {m.verified[0]} of {m.verified[1]} accepted results "
          "(every identity's first 32 on probation, the top 3 a generation, 5 % at random)")
    print(f"   backup leases at generations' tails: {m.backups[0]} (extra evaluations, "
          f"{100 * m.backups[0] / max(1, m.evaluations):.1f} % of the selection evaluations), "
          f"{m.backups[1]} of them first in")
    print(f"   the worst wait taken apart: {m.worst}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=40, help="runs of the campaign (even: 2 arms)")
    ap.add_argument("--workers", type=int, default=64)
    ap.add_argument("--generations", type=int, default=4)
    ap.add_argument("--json", action="store_true", help="last line: the figures as one object")
    ap.add_argument("--smoke", action="store_true", help="tiny: 4 runs, 2 workers")
    a = ap.parse_args()
    if a.smoke:
        a.runs, a.workers, a.generations = 4, 2, 2  # one campaign: 2 workers is the baseline
    if a.runs < 2 or a.runs % 2 or a.runs > 256 or not 1 <= a.workers <= 256 \
            or not 1 <= a.generations <= 100:
        ap.error("--runs must be even, 2 to 256; --workers 1 to 256; --generations 1 to 100")
    load = os.getloadavg()
    main_run = campaign(a.runs, a.workers, a.generations)
    two = campaign(a.runs, 2, a.generations) if a.workers != 2 else main_run
    print(f"load average {load[0]:.1f} before, {os.getloadavg()[0]:.1f} after; "
          f"{a.generations} generations a run, 10 individuals, one 100-step episode each")
    _show(main_run)
    if two is not main_run:
        _show(two)
        print(f"{a.workers} workers: {main_run.evals_per_s / two.evals_per_s:.2f}x the rate of 2 "
              "(baseline)")
    if a.json:
        print(json.dumps({
            "runs": a.runs, "workers": a.workers, "generations": a.generations,
            "wall_s": round(main_run.wall_s, 1),
            "serving_s": round(main_run.serving_s, 1), "evals_per_s": round(main_run.evals_per_s, 1),
            "evals_per_s_2_workers": round(two.evals_per_s, 1),
            "steady_per_s": round(main_run.steady_per_s, 1),
            "steady_per_s_2_workers": round(two.steady_per_s, 1),
            "steady_gap_s": round(main_run.steady_gap_s, 1),
            "finished": main_run.finished, "worst_gap_s": round(main_run.worst_gap_s, 1),
            "first_done_s_max": round(main_run.first_done_s[1], 1),
            "workers_per_run_min": main_run.workers_per_run[0], "jain": round(main_run.jain, 4),
            "verified": main_run.verified[0], "accepted": main_run.verified[1],
            "backups": main_run.backups[0], "backups_won": main_run.backups[1],
            "worst_gap_s_2_workers": round(two.worst_gap_s, 1),
            "worst": main_run.worst, "worst_2_workers": two.worst,
            "loadavg": [round(x, 2) for x in (load[0], os.getloadavg()[0])]}))


if __name__ == "__main__":
    main()
