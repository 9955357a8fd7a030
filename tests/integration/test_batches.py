"""Lockstep batches end to end: the lineage does not depend on how jobs are batched."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.integration.helpers import TINY, canonical_lineage, ens3

pytestmark = pytest.mark.slow


def test_same_lineage_whatever_the_batch(tmp_path: Path) -> None:
    """Inline (a generation's jobs in one batch) and two workers leasing 3 jobs at a time
    (batches of 1..3, cut differently every generation) store the same lineage."""
    inline, small = tmp_path / "inline.sqlite", tmp_path / "small.sqlite"
    ens3("run", str(TINY), "--inline", "--db", str(inline))
    ens3("run", str(TINY), "--workers", "2", "--batch", "3", "--db", str(small))
    assert canonical_lineage(inline) == canonical_lineage(small)
    assert len(canonical_lineage(inline)[3]) > 20  # evaluations
