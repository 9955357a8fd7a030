"""A run poisoned by an older ens3 (an impossible fitness stored, a NaN parameter stored as
null): resuming refuses with one line; `ens3 db repair` makes it resumable with the lineage it
would have had."""

from __future__ import annotations

import json
import shutil
import sqlite3
from pathlib import Path
from typing import Any

import pytest

from tests.integration.helpers import canonical_lineage

pytestmark = pytest.mark.slow


def poison(db: Path) -> None:
    """What the old coordinator left after a crash in the last generation: +1e308 stored for
    both episodes of one individual (finite, so it was accepted; the mean is inf), and
    `task.k1 = null` from `ens3 set task.k1=NaN`."""
    con = sqlite3.connect(db)
    with con:
        last = con.execute("SELECT max(generation) FROM generations").fetchone()[0]
        con.execute("UPDATE generations SET completed_at = NULL, stats = NULL, timings = NULL "
                    "WHERE generation = ?", (last,))
        con.execute("UPDATE members SET fitness = NULL WHERE generation = ?", (last,))
        number = con.execute("SELECT min(number) FROM evaluations WHERE generation = ?",
                             (last,)).fetchone()[0]
        con.execute("UPDATE evaluations SET fitness = 1e308, worker_id = 'evil' "
                    "WHERE generation = ? AND number = ?", (last, number))
        params = json.loads(con.execute("SELECT params FROM runs").fetchone()[0])
        params["task"]["k1"] = None
        con.execute("UPDATE runs SET params = ?, status = 'interrupted', finished_at = NULL",
                    (json.dumps(params),))
    con.close()


def test_poisoned_run_refuses_then_repair_resumes_to_the_same_lineage(
        tmp_path: Path, inline_reference: Path, cli: Any) -> None:
    """Resume of a poisoned run: exit 2, one line naming the run and `ens3 db repair` (it used
    to die on `non-finite fitness inf` at every resume); after the repair the resumed run
    finishes with the undisturbed lineage."""
    db = tmp_path / "p.sqlite"
    shutil.copy(inline_reference, db)
    poison(db)
    refused = cli("run", "--resume", str(db), "--inline")
    assert refused.returncode == 2, refused.stderr
    assert "poisoned by an older ens3" in refused.stderr and "ens3 db repair" in refused.stderr
    assert refused.stderr.count("\n") == 1
    fixed = cli("db", "repair", str(db)).stdout
    assert fixed.count("evaluation dropped") == 2 and "task.k1" in fixed and "reset to 1.0" in fixed
    assert "nothing to repair" in cli("db", "repair", str(db)).stdout
    assert cli("run", "--resume", str(db), "--inline").returncode == 0
    assert canonical_lineage(db) == canonical_lineage(inline_reference)
