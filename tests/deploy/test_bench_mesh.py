"""`bench/dispatch.py --mesh` where network namespaces cannot be made: one line naming why,
exit 2, before anything is measured (its run through a real mesh takes ~30 s at --smoke size:
it is measured by hand, docs/scale.md; the mesh itself is tests/deploy/test_mesh.py's)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "bench" / "dispatch.py"


def test_mesh_without_namespaces_is_a_one_line_error() -> None:
    """Without the `ip` command (or without root) --mesh refuses at once with the reason."""
    env = {**os.environ, "PATH": str(ROOT / "no-such-dir")}  # no `ip` to be found
    done = subprocess.run([sys.executable, str(BENCH), "--smoke", "--mesh"], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stderr[-2000:]
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(
        "dispatch.py: error: --mesh needs network namespaces: "), done.stderr
    assert ("`ip` command" in lines[0]) == (os.geteuid() == 0)  # as root: the missing tool
    assert done.stdout == ""  # nothing measured

