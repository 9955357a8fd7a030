"""Every benchmark script in bench/ runs at its tiny size (``--smoke``), so none can rot
unnoticed: a script is a file of bench/ with a ``__main__`` block (bench/baseline_loop.py is a
module the others import)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted(p for p in (ROOT / "bench").glob("*.py")
                 if 'if __name__ == "__main__":' in p.read_text())


@pytest.mark.slow
@pytest.mark.parametrize("script", SCRIPTS, ids=[p.name for p in SCRIPTS])
def test_benchmark_runs_at_its_smoke_size(script: Path) -> None:
    """``python bench/X.py --smoke`` exits 0 and prints its figures (a benchmark that crashes,
    or that lost its --smoke, fails here)."""
    done = subprocess.run([sys.executable, str(script), "--smoke"], cwd=ROOT,
                          capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip(), "printed no figures"


@pytest.mark.slow
def test_dispatch_bench_mixes_simulating_workers_with_no_op_ones() -> None:
    """``bench/dispatch.py --worker mix``: half the workers run the real sim worker's loop
    with the simulator; both kinds get jobs, the figures say how many per kind, and the same
    workers were also measured against the null coordinator (the transport's ceiling)."""
    done = subprocess.run([sys.executable, str(ROOT / "bench" / "dispatch.py"), "--smoke",
                           "--worker", "mix", "--steps", "5", "--json"], cwd=ROOT,
                          capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr[-2000:]
    figures = json.loads(done.stdout.strip().splitlines()[-1])
    assert figures["worker"] == "mix" and figures["steps"] == 5, figures
    assert figures["jobs_by_kind"]["sim"] > 0 and figures["jobs_by_kind"]["lean"] > 0, figures
    assert sum(figures["jobs_by_kind"].values()) == figures["jobs"], figures
    assert figures["ceiling_per_s"] > 0 and figures["ratio_to_ceiling"] > 0, figures
