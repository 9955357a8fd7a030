"""A phototaxis recipe with restarts (docs/phototaxis.md, twelfth round of issue 19): run the
experiment, choose the run's champion with phototaxis_select.py's F, and while the choice scores
below the bar, run again from the next seed. The champion is the first choice over the bar, or,
if no run reaches it, the best-scoring choice (the earliest on a tie).

    python experiments/phototaxis_restarts.py EXPERIMENT.toml --seed S --dir DIR -o NET.json [--runs 4] [--bar 95]

Run k = 0, 1, … has the evolution seed S + 1000·k, so run 0 is ``ens3 run EXPERIMENT --seed
S``. Its database is DIR/seedS_runK.sqlite and F's successes of every candidate are in
DIR/seedS_runK.scores.json. F is phototaxis_select.py with the settings the doc recommends
(``--generated 32 --centre 8 --gens 40 --top 5``; ``--choice=FLAGS`` gives others). It is scored
in generated worlds only, never a held-out one.

What DIR already holds is used: a finished run is not run again, an unfinished one goes on
(``ens3 run --resume``), and a run whose scores file exists is re-scored from it without
simulating. A restart that is killed goes on where it stopped, and the same S gives the same
champion. A restart costs a whole run: in the twelfth round (docs/phototaxis.md) six run seeds
took 17 runs, and the champions met the held-out bar on 4 of 6 (one run each: 2 of 6).
"""

from __future__ import annotations

import json
import shlex
import sqlite3
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import phototaxis_select as select  # a sibling script: experiments/ is the script's sys.path[0]

from ens3.common import limits as L
from ens3.common.errors import Ens3Error, ScriptParser, int_in, script_main

SEED_STEP = 1000  # run k's seed is S + 1000·k: never a run seed of the doc's tables (1–99)
CHOICE = "--generated 32 --centre 8 --gens 40 --top 5"  # F as the doc recommends it


@dataclass(frozen=True)
class Choice:
    run: int  # k
    seed: int
    individual: int
    score: float  # F's pooled success, 0–1


def run_seed(seed: int, k: int) -> int:
    return seed + SEED_STEP * k


def pick(choices: list[Choice], bar: float) -> Choice | None:
    """The first choice at or over the bar, or None: then another run, or :func:`best`."""
    return next((c for c in choices if c.score >= bar), None)


def best(choices: list[Choice]) -> Choice:
    """The highest score; the earliest run on a tie."""
    return max(choices, key=lambda c: (c.score, -c.run))


def run_status(db: Path) -> str | None:
    """'finished', 'running', 'interrupted' or 'failed' for the run in ``db``; None: no file."""
    if not db.exists():
        return None
    try:
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
        try:
            row = con.execute("SELECT status FROM runs ORDER BY id LIMIT 1").fetchone()
        finally:
            con.close()
    except sqlite3.Error as exc:
        raise Ens3Error(f"{db}: not a run database ({exc})") from None
    if row is None:
        raise Ens3Error(f"{db}: holds no run; remove it to start this run afresh")
    return str(row[0])


def evolve(experiment: str, seed: int, db: Path, workers: int | None) -> None:
    """``ens3 run`` (or ``--resume``) until the run in ``db`` is finished; its output is the
    user's to watch."""
    status = run_status(db)
    if status == "finished":
        return
    where = ["--resume", str(db)] if status is not None else [experiment, "--seed", str(seed),
                                                               "--db", str(db)]
    how = ["--inline"] if workers is None else ["--workers", str(workers)]
    done = subprocess.run([sys.executable, "-m", "ens3", "run", *where, *how], check=False)
    if done.returncode != 0 or run_status(db) != "finished":
        raise Ens3Error(f"{db}: ens3 run stopped (exit {done.returncode}) before the run was "
                        "finished; this command goes on from there when run again")


def choice_flags(text: str) -> list[str]:
    """``--choice``'s flags, checked before any run: phototaxis_select.py's own, and F's kind."""
    flags = shlex.split(text)
    if {"--from-scores", "--scores", "-o", "--output"} & set(flags):
        raise Ens3Error(f"--choice={text!r}: the files are this script's to name")
    if not select.parser().parse_args(["run.sqlite", "-o", "net.json", *flags]).generated:
        raise Ens3Error(f"--choice={text!r}: F needs --generated K (generated worlds)")
    return flags


def choose(db: Path, flags: list[str], k: int, seed: int) -> Choice:
    """F's choice of run ``db``, written beside it; from its scores file when there is one."""
    scores = db.with_suffix(".scores.json")
    more = ["--from-scores", str(scores)] if scores.exists() else ["--scores", str(scores)]
    args = select.parser().parse_args([str(db), "-o", str(db.with_suffix(".json")), *flags, *more])
    con, final = select.open_run(str(db))
    try:
        individual, score = select.choose_generated(con, args.last or [final], args)
    finally:
        con.close()
    return Choice(k, seed, individual, score)


def main() -> None:
    ap = ScriptParser(prog=Path(__file__).name)
    ap.add_argument("experiment")
    ap.add_argument("--seed", type=int_in(0, L.MAX_ID - 100 * SEED_STEP), required=True)
    ap.add_argument("--dir", required=True, help="folder of the runs' databases and choices")
    ap.add_argument("-o", "--output", required=True)
    ap.add_argument("--runs", type=int_in(1, 100), default=4, help="at most this many runs")
    ap.add_argument("--bar", type=int_in(0, 100), default=95,
                    help="F's score (%%) that ends the restarts")
    ap.add_argument("--choice", default=CHOICE, help="phototaxis_select.py's flags for F, "
                    f"as one string (--choice='...'; default {CHOICE!r})")
    ap.add_argument("--workers", "-n", type=int_in(1, 1024),
                    help="local worker processes (default: evaluate inline)")
    args = ap.parse_args()
    folder, output = Path(args.dir), Path(args.output)
    for path, what in ((folder, "--dir"), (output.parent, "-o")):
        if not path.is_dir():  # said now, not after an hour of evolution
            raise Ens3Error(f"{what} {path}: no such folder")
    if not Path(args.experiment).is_file():
        raise Ens3Error(f"{args.experiment}: no such experiment file")
    flags, bar = choice_flags(args.choice), args.bar / 100
    choices: list[Choice] = []
    over: Choice | None = None
    for k in range(args.runs):
        seed = run_seed(args.seed, k)
        db = folder / f"seed{args.seed}_run{k}.sqlite"
        evolve(args.experiment, seed, db, args.workers)
        c = choose(db, flags, k, seed)
        choices.append(c)
        print(f"run {k} (seed {seed}): individual {c.individual}, F {100 * c.score:.0f} %", flush=True)
        if (over := pick(choices, bar)) is not None:
            break
    chosen = over or best(choices)
    source = folder / f"seed{args.seed}_run{chosen.run}.json"
    output.write_text(source.read_text())
    summary = {"experiment": args.experiment, "seed": args.seed, "bar": bar,
               "runs": [vars(c) for c in choices], "chosen": vars(chosen)}
    output.with_suffix(".restarts.json").write_text(json.dumps(summary, indent=1) + "\n")
    reached = "over the bar" if over else "none over the bar: the best"
    print(f"champion: run {chosen.run} (seed {chosen.seed}), individual {chosen.individual}, "
          f"F {100 * chosen.score:.0f} % ({reached}) -> {output}")


if __name__ == "__main__":
    script_main(main, Path(__file__).name)
