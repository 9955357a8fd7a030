"""Diagnostic of the fourteenth round (docs/phototaxis.md): does F, scored with more episodes,
tell the choices that meet the held-out bar from those that do not?

    python experiments/phototaxis_seeds/r14_worst_half/sharp_f.py score OUT.json NET.json [NET.json ...]
    python experiments/phototaxis_seeds/r14_worst_half/sharp_f.py auc OUT.json LABELS.txt

``score`` runs every network in F's 48 worlds (phototaxis_select.world_sets(1000, 32, 8, 8)) with
10 episodes each at episode seed 31 (not F's 29) and writes its successes per world. ``auc``
reads LABELS.txt (lines "NET.json pass|fail": the held-out bar, pooled over re-test seeds 11-13,
from each round's summary) and prints, among the choices at F ≥ 90 % as chosen (their
NET.scores.json beside NET.json), the ROC area of each measure, then every choice's row.
Run from the repository's root; ``sharp_f.json``, ``labels.txt`` and ``auc.txt`` beside this file
are the 45 choices of rounds 12-14.
"""

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # experiments/
import phototaxis_select as select

from ens3.common.network import load_genome

EPISODES, SEED = 10, 31
MOVING = ("moving", "pursuit")


def score(out: str, nets: list[str]) -> None:
    sets = select.world_sets(1000, 32, centre=8, pursuit=8)
    kinds = [k for ws in sets for k, _ in ws]
    table = {}
    for path in nets:
        genome = load_genome(path)
        table[path] = [x for ws in sets
                       for x in select.successes(genome, [w for _, w in ws], EPISODES, 2000, SEED)]
        print(path, f"{sum(table[path])}/{EPISODES * len(kinds)}", flush=True)
    Path(out).write_text(json.dumps({"kinds": kinds, "episodes": EPISODES, "successes": table}) + "\n")


def measures(per: list[int], kinds: list[str], episodes: int) -> dict[str, float]:
    """Figures read from one candidate's successes per world (higher is better)."""
    by_kind: dict[str, list[int]] = {}
    for kind, n in zip(kinds, per, strict=True):
        by_kind.setdefault(kind, []).append(n)
    still = [n for kind, n in zip(kinds, per, strict=True) if kind not in MOVING]
    return {"pooled": sum(per) / (episodes * len(per)),
            "worst kind": min(sum(v) / (episodes * len(v)) for v in by_kind.values()),
            "still-lamp worlds": sum(still) / (episodes * len(still)),
            "minus still worlds under 2/3": -sum(n < 2 * episodes / 3 for n in still)}


def as_chosen(net: str) -> tuple[list[int], list[str], int]:
    """The chosen candidate's successes in F as the round ran it (the first best pooled)."""
    f = json.loads(Path(net).with_suffix(".scores.json").read_text())
    best = max(f["candidates"], key=lambda n: sum(f["candidates"][n]))
    return f["candidates"][best], f["kinds"], f["episodes"]


def roc_area(passed: list[float], failed: list[float]) -> float:
    """P(a passing choice scores above a failing one), ties counting half."""
    wins = sum((a > b) + 0.5 * (a == b) for a in passed for b in failed)
    return wins / (len(passed) * len(failed))


def auc(out: str, labels: str) -> None:
    sharp = json.loads(Path(out).read_text())
    rows = []
    for line in Path(labels).read_text().split("\n"):
        if line.strip():
            net, verdict = line.split()
            rows.append((net, verdict == "pass", measures(*as_chosen(net)),
                         measures(sharp["successes"][net], sharp["kinds"], sharp["episodes"])))
    top = [r for r in rows if r[2]["pooled"] >= 0.9 - 1e-9]
    print(f"# {len(rows)} choices; {len(top)} at F >= 90 % as chosen, {sum(r[1] for r in top)} "
          "of them pass. ROC area among those (0.5 is chance):")
    for name in top[0][2]:
        for which, k in (("as chosen, 3 episodes", 2), (f"re-scored, {EPISODES} episodes", 3)):
            area = roc_area([r[k][name] for r in top if r[1]], [r[k][name] for r in top if not r[1]])
            print(f"#   {name}, {which}: {area:.2f}")
    drop = [100 * (r[2]["pooled"] - r[3]["pooled"]) for r in top]
    print(f"# F as chosen minus F re-scored, among those: mean {sum(drop) / len(drop):.1f} points, "
          f"largest {max(drop):.1f}")
    print("choice | held-out bar | F as chosen % | F re-scored %")
    for net, ok, chosen, again in sorted(rows, key=lambda r: -r[3]["pooled"]):
        print(f"{Path(net).stem} | {'pass' if ok else 'fail'} | {100 * chosen['pooled']:.0f} | "
              f"{100 * again['pooled']:.1f}")


if __name__ == "__main__":
    {"score": lambda: score(sys.argv[2], sys.argv[3:]),
     "auc": lambda: auc(sys.argv[2], sys.argv[3])}[sys.argv[1]]()
