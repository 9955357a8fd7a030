"""Choose a phototaxis run's champion by re-testing its last elites in training-side worlds
(docs/phototaxis.md, third round of issue 19): never a held-out world.

    python experiments/phototaxis_select.py RUN.sqlite -o NET.json [--last 109] [--gens 10] [--top 3]

Candidates: the `top` best members of each of the generations last−gens+1 … last (distinct
individuals; `last` defaults to the run's last generation; ``--last 179 329`` takes the
candidates of both windows, the earlier first, so that it wins a tie). Each runs 10 episodes of 2000
steps, seed 23 (neither an evolution seed nor the held-out re-test's 11), in `light_mid`,
`light_anywhere`, `light_search` (stages of experiments/phototaxis.toml), `light_hidden` and
`light_centre` (worlds of experiments/worlds/ that are no stage and not held out). Its score is
approach and stay in the worst of those worlds, then the mean over them; the best candidate is
written to NET.json (the first one on a tie, in generation order).

Fourth round (docs/phototaxis.md): ``--generated K`` scores the candidates in K random worlds of
experiments/phototaxis_worlds.py (generator seed ``--world-seed``, default 1000; kinds mid-floor,
behind a screen, near a wall, moving lamp; ``--kinds`` another cycle) instead, ``--gen-episodes``
episodes each (seed 29); ``--centre K2`` adds K2 worlds of the kind ``centre`` (a lamp ≥ 550 mm
from every wall; generator seed world-seed + 1), ``--pursuit K3`` K3 of the kind ``pursuit`` (a
lamp round a rectangle; generator seed world-seed + 2; thirteenth round). Success in an episode: approach and stay; with
a moving lamp, follow ≥ 60 % of the time after reaching it. ``--score pooled`` (the default):
the fraction of all (world, episode) pairs; ``--score kinds``: the worst kind's fraction, then
the pooled one (it did worse). ``--scores FILE.json`` writes every candidate's successes per
world; ``--from-scores F.json [G.json ...]`` re-scores such files (their worlds pooled) without
simulating; ``--only N,N,...`` restricts the candidates (a second stage). The settings the doc
recommends (5 of 6 run seeds over the bar at each of the re-test seeds 11, 12 and 13, but not
the same five; 4 of 6 over their 60 episodes together): the 5 best of each of the last 40
generations, 32 generated worlds and 8 centre worlds, 3 episodes each, pooled:

    python experiments/phototaxis_select.py RUN.sqlite -o NET.json --generated 32 --centre 8 --gens 40 --top 5
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sqlite3
import sys
import time
from pathlib import Path

from ens3.common import limits as L
from ens3.common.errors import Ens3Error, ScriptParser, int_in, read_text, script_main
from ens3.common.network import Genome, parse_genome, save_genome
from ens3.common.robot import RobotConfig
from ens3.common.seeding import cli_episode_seed
from ens3.common.task import TaskConfig
from ens3.common.world import World, load_world
from ens3.worker.behaviour import episode_behaviours
from ens3.worker.evaluate import evaluate_episodes

HERE = Path(__file__).parent / "worlds"
WORLDS = ("light_mid", "light_anywhere", "light_search", "light_hidden", "light_centre")
SEED = 23
GEN_SEED = 29  # episode seed in generated worlds: no evolution seed, not 11 or 12 (re-tests), not 23
FOLLOW_BAR = 0.6


def _generator():
    """experiments/phototaxis_worlds.py as a module (it is a script, not part of ens3)."""
    path = Path(__file__).parent / "phototaxis_worlds.py"
    spec = importlib.util.spec_from_file_location("phototaxis_worlds", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["phototaxis_worlds"] = module
    spec.loader.exec_module(module)
    return module


def successes(genome, worlds, episodes: int, steps: int, seed: int = GEN_SEED) -> list[int]:
    """Per world, in how many of ``episodes`` episodes (seed 29 unless told) the genome
    succeeds: approach and stay, or with a moving lamp follow ≥ 60 %; all episodes in one
    lockstep call."""
    task = TaskConfig(kind="phototaxis", steps=steps)
    runs = [w for w in worlds for _ in range(episodes)]
    seeds = [cli_episode_seed(seed, k) for k in range(len(runs))]
    results = evaluate_episodes([genome] * len(runs), runs, RobotConfig(), task, seeds, trace=True)
    out = [0] * len(worlds)
    behaviours = episode_behaviours(results, runs, seeds, RobotConfig(), steps)
    for k, (b, w) in enumerate(zip(behaviours, runs, strict=True)):
        ok = (b["follow_fraction"] or 0.0) >= FOLLOW_BAR if w.moving_lamps else b["approach_and_stay"]
        out[k // episodes] += int(ok)
    return out


def score_of(per_world: list[int], kinds: list[str], episodes: int, how: str) -> tuple[float, ...]:
    pooled = sum(per_world) / (episodes * len(per_world))
    if how == "pooled":
        return (pooled,)
    by_kind: dict[str, list[int]] = {}
    for kind, n in zip(kinds, per_world, strict=True):
        by_kind.setdefault(kind, []).append(n)
    worst = min(sum(v) / (episodes * len(v)) for v in by_kind.values())
    return (worst, pooled)


def _window(last: int, gens: int) -> range:
    """The generations of the window of ``gens`` that ends at ``last`` (none before 0)."""
    return range(max(0, last - gens + 1), last + 1)


def candidates(db: sqlite3.Connection, lasts: list[int], gens: int, top: int) -> list[int]:
    """The ``top`` best members of each generation of the windows of ``gens`` generations that
    end at ``lasts``, in window then generation order, each individual once."""
    out: list[int] = []
    for g in (g for last in lasts for g in _window(last, gens)):
        for (n,) in db.execute("SELECT number FROM members WHERE generation = ? AND fitness IS NOT "
                               "NULL ORDER BY fitness DESC LIMIT ?", (g, top)):
            if n not in out:
                out.append(n)
    return out


def stays(genome, world, episodes: int, steps: int) -> float:
    task = TaskConfig(kind="phototaxis", steps=steps)
    seeds = [cli_episode_seed(SEED, k) for k in range(episodes)]
    results = evaluate_episodes([genome] * episodes, [world] * episodes, RobotConfig(), task,
                                seeds, trace=True)
    behaviours = episode_behaviours(results, [world] * episodes, seeds, RobotConfig(), steps)
    return sum(b["approach_and_stay"] for b in behaviours) / episodes


def parser() -> ScriptParser:
    """The script's flags (experiments/phototaxis_restarts.py passes them on)."""
    ap = ScriptParser(prog=Path(__file__).name)
    ap.add_argument("db")
    ap.add_argument("-o", "--output", required=True)
    ap.add_argument("--last", type=int_in(0, L.MAX_GENERATIONS), nargs="+",
                    help="last generation of the window (default: the run's); several: the "
                    "candidates of every window")
    ap.add_argument("--gens", type=int_in(1, L.MAX_GENERATIONS), default=10)
    ap.add_argument("--top", type=int_in(1, L.MAX_POPULATION), default=3)
    ap.add_argument("--episodes", type=int_in(1, 1000), default=10)
    ap.add_argument("--steps", type=int_in(1, L.MAX_STEPS), default=2000)
    ap.add_argument("--generated", type=int_in(0, 10_000), default=0,
                    help="score in this many generated worlds (0: the five fixed worlds)")
    ap.add_argument("--world-seed", type=int_in(0, L.MAX_ID - 1), default=1000)
    ap.add_argument("--kinds", help="comma-separated world kinds to cycle through (default: the "
                    "generator's KINDS; e.g. centre)")
    ap.add_argument("--gen-episodes", type=int_in(1, 1000), default=3)
    ap.add_argument("--centre", type=int_in(0, 10_000), default=0,
                    help="also this many 'centre' worlds (generator seed world-seed + 1)")
    ap.add_argument("--pursuit", type=int_in(0, 10_000), default=0,
                    help="also this many 'pursuit' worlds (generator seed world-seed + 2)")
    ap.add_argument("--score", choices=("pooled", "kinds"), default="pooled")
    ap.add_argument("--only", help="comma-separated individual numbers: these candidates only "
                    "(e.g. the first of a --from-scores ranking, for a second stage)")
    ap.add_argument("--scores", help="write every candidate's successes per world to this JSON")
    ap.add_argument("--from-scores", nargs="+",
                    help="re-score these --scores files (their worlds pooled); no simulation")
    return ap


def open_run(path: str) -> tuple[sqlite3.Connection, int]:
    """A run database, read-only, and its last generation; one line if it is none."""
    try:
        db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        final = db.execute("SELECT MAX(generation) FROM members").fetchone()[0]
    except sqlite3.Error as exc:
        raise Ens3Error(f"{path}: not a run database ({exc})") from None
    if final is None:
        raise Ens3Error(f"{path}: no generation has been run")
    return db, final


def main() -> None:
    args = parser().parse_args()
    if not Path(args.output).parent.is_dir():  # said now, not after minutes of episodes
        raise Ens3Error(f"-o {args.output}: no such folder")
    db, final = open_run(args.db)
    last = args.last or [final]
    if args.generated or args.from_scores:
        choose_generated(db, last, args)
        return
    worlds = [load_world(str(HERE / f"{name}.toml")) for name in WORLDS]
    best = None
    for n, genome in {n: _genome(db, n, args.db) for n in _pool(db, last, args)}.items():
        fractions = [stays(genome, w, args.episodes, args.steps) for w in worlds]
        score = (min(fractions), sum(fractions) / len(fractions))
        print(f"individual {n}: " + ", ".join(f"{w} {100 * f:.0f} %"
                                              for w, f in zip(WORLDS, fractions, strict=True)), flush=True)
        if best is None or score > best[0]:
            best = (score, n, genome)
    assert best is not None, "_pool gives at least one"
    save_genome(best[2], args.output)
    print(f"chosen: individual {best[1]} (worst world {100 * best[0][0]:.0f} %, "
          f"mean {100 * best[0][1]:.0f} %) -> {args.output}")


def _pool(db: sqlite3.Connection, last: list[int], args: argparse.Namespace) -> list[int]:
    """The candidates: ``--only`` if given (in its order), else the usual window; never none."""
    if args.only:
        try:
            return [int(n) for n in args.only.split(",")]
        except ValueError:
            raise Ens3Error(f"--only {args.only!r}: not comma-separated individual numbers") from None
    pool = candidates(db, last, args.gens, args.top)
    if not pool:
        windows = ", ".join(f"{w[0]}–{w[-1]}" for w in (_window(g, args.gens) for g in last))
        raise Ens3Error(f"{args.db}: no evaluated member in generations {windows}")
    return pool


def _genome(db: sqlite3.Connection, n: int, origin: str) -> Genome:
    row = db.execute("SELECT genome FROM individuals WHERE number = ?", (n,)).fetchone()
    if row is None:
        raise Ens3Error(f"{origin}: no individual {n}")
    return parse_genome(json.loads(row[0]), f"{origin}:{n}")


def _scores(paths: list[str], pool: list[int]) -> tuple[list[str], int, dict[str, list[int]]]:
    """Kinds, episodes and each candidate's successes per world, from ``--scores`` files."""
    files = []
    for path in paths:
        try:
            f = json.loads(read_text(Path(path)))
            files.append((f["kinds"], int(f["episodes"]), f["candidates"]))
        except (ValueError, KeyError, TypeError):
            raise Ens3Error(f"{path}: not a --scores file of phototaxis_select.py") from None
    episodes = files[0][1]
    if any(e != episodes for _, e, _ in files):
        raise Ens3Error("--from-scores: the files were scored with different episode counts")
    missing = [n for n in pool if any(str(n) not in c for _, _, c in files)]
    if missing:
        raise Ens3Error(f"--from-scores: individual {missing[0]} is not in every file")
    kinds = [k for ks, _, _ in files for k in ks]
    return kinds, episodes, {str(n): [x for _, _, c in files for x in c[str(n)]] for n in pool}


def world_sets(world_seed: int, generated: int, centre: int = 0, pursuit: int = 0,
               kinds: tuple[str, ...] | None = None) -> list[list[tuple[str, World]]]:
    """F's worlds, (kind, world) pairs in sets: ``generated`` worlds cycling through ``kinds``
    (the generator's KINDS by default) at generator seed ``world_seed``, then ``centre`` centre
    worlds at world_seed + 1 and ``pursuit`` pursuit worlds at world_seed + 2 (empty sets left
    out)."""
    gen = _generator()
    sets = [gen.generated_worlds(world_seed, generated, kinds or gen.KINDS)]
    if centre:  # a lamp ≥ 550 mm from every wall
        sets.append(gen.generated_worlds(world_seed + 1, centre, ("centre",)))
    if pursuit:  # a lamp round a rectangle (thirteenth round)
        sets.append(gen.generated_worlds(world_seed + 2, pursuit, ("pursuit",)))
    return sets


def choose_generated(db: sqlite3.Connection, last: list[int],
                     args: argparse.Namespace) -> tuple[int, float]:
    """The fourth round's choice: every candidate in K generated worlds. Returns the chosen
    individual and its score (the first number of its score: pooled, or the worst kind's)."""
    if args.from_scores:
        kinds, episodes, table = _scores(args.from_scores, _pool(db, last, args))
    else:
        kinds_cycle = tuple(args.kinds.split(",")) if args.kinds else None
        sets = world_sets(args.world_seed, args.generated, args.centre, args.pursuit, kinds_cycle)
        kinds, episodes = [k for ws in sets for k, _ in ws], args.gen_episodes
        table = {}
        pool = {n: _genome(db, n, args.db) for n in _pool(db, last, args)}  # all read first
        for n, genome in pool.items():
            t0 = time.perf_counter()
            # one call a set: each set's episode seeds start at 0, as when run on its own
            table[str(n)] = [x for ws in sets
                             for x in successes(genome, [w for _, w in ws], episodes, args.steps)]
            print(f"individual {n}: {sum(table[str(n)])}/{episodes * len(kinds)} "
                  f"({time.perf_counter() - t0:.1f} s)", flush=True)
        if args.scores:
            Path(args.scores).write_text(json.dumps(
                {"db": args.db, "world_seed": args.world_seed, "kinds": kinds,
                 "episodes": episodes, "steps": args.steps, "candidates": table}) + "\n")
    best = None
    for key, per_world in table.items():  # generation order; the first one wins a tie
        score = score_of(per_world, kinds, episodes, args.score)
        if best is None or score > best[0]:
            best = (score, int(key))
    assert best is not None, "_pool gives at least one"
    ranking = sorted(table, key=lambda key: score_of(table[key], kinds, episodes, args.score),
                     reverse=True)  # stable: generation order on a tie
    print("ranking: " + ",".join(ranking))
    save_genome(_genome(db, best[1], args.db), args.output)
    per_kind: dict[str, list[int]] = {}
    for kind, n in zip(kinds, table[str(best[1])], strict=True):
        per_kind.setdefault(kind, []).append(n)
    print(f"chosen: individual {best[1]} (score {', '.join(f'{100 * x:.0f} %' for x in best[0])}; "
          + ", ".join(f"{k} {100 * sum(v) / (episodes * len(v)):.0f} %" for k, v in per_kind.items())
          + f") -> {args.output}")
    return best[1], best[0][0]


if __name__ == "__main__":
    script_main(main, Path(__file__).name)
