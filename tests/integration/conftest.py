"""Fixtures shared by the integration tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.integration.helpers import TINY, ens3


@pytest.fixture(scope="session")
def inline_reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny experiment run undisturbed with ``ens3 run --inline``: the lineage that
    attacked, faulted or repaired runs must end with. Copy it before writing to it."""
    db = tmp_path_factory.mktemp("inline-ref") / "ref.sqlite"
    ens3("run", str(TINY), "--inline", "--db", str(db))
    return db

