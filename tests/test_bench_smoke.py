"""Every benchmark script in bench/ runs at its tiny size (``--smoke``), so none can rot
unnoticed: a script is a file of bench/ with a ``__main__`` block (bench/baseline_loop.py is a
module the others import)."""

from __future__ import annotations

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
