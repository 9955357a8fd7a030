"""Diagnostic of the fourteenth round (docs/phototaxis.md): score networks in F's 48 worlds
(generator seeds 1000, 1001, 1002: 32 generated, 8 centre, 8 pursuit) with 10 episodes each,
episode seed 31 (independent of F's 29), and write each network's successes per world.

    python experiments/phototaxis_seeds/r14_worst_half/sharp_f.py OUT.json NET.json [NET.json ...]

Run from the repository's root. ``auc.txt`` beside this file is its output for the 45 choices of
rounds 12-14, set against their held-out outcome (summary.txt of each round's folder).
"""

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # experiments/
import phototaxis_select as select

from ens3.common.network import load_genome

select.GEN_SEED = 31
gen = select._generator()
sets = [gen.generated_worlds(1000, 32, gen.KINDS), gen.generated_worlds(1001, 8, ("centre",)),
        gen.generated_worlds(1002, 8, ("pursuit",))]
kinds = [k for ws in sets for k, _ in ws]
out = {}
for path in sys.argv[2:]:
    genome = load_genome(path)
    out[path] = [x for ws in sets for x in select.successes(genome, [w for _, w in ws], 10, 2000)]
    print(path, f"{sum(out[path])}/{10 * len(kinds)}", flush=True)
Path(sys.argv[1]).write_text(json.dumps({"kinds": kinds, "episodes": 10, "successes": out}) + "\n")
