"""Campaign pre-registrations (table ``campaigns``): written once, before a campaign's first run,
and read back to check a resumed campaign and for ``ens3 compare``'s report."""

from __future__ import annotations

import time
from typing import Any

from sqlalchemy import insert, inspect, select
from sqlalchemy.orm import Session

from ens3.coordinator.store.models import CampaignRow
from ens3.coordinator.store.records import Registration


def register(s: Session, name: str, file_sha256: str, file_text: str, seeds: list[int],
             arms: list[str]) -> Registration:
    """Store the pre-registration of campaign ``name`` (there must be none yet)."""
    row: dict[str, Any] = {"name": name, "file_sha256": file_sha256, "file_text": file_text,
                           "seeds": [int(x) for x in seeds], "arms": list(arms),
                           "registered_at": time.time()}
    s.execute(insert(CampaignRow).values(row))
    return Registration(**row)


def registration(s: Session, name: str) -> Registration | None:
    """Campaign ``name``'s pre-registration, or None if it has none (or, opened read-only
    before an upgrade, the file has no ``campaigns`` table yet: a DB of an older ens3)."""
    if not inspect(s.connection()).has_table(CampaignRow.__tablename__):
        return None
    row = s.execute(select(CampaignRow.__table__).where(CampaignRow.name == name)
                    ).mappings().first()
    return None if row is None else Registration(**row)


def has_table(s: Session, name: str) -> bool:
    """Whether the file has table ``name`` (a file opened read-only is not upgraded)."""
    return bool(inspect(s.connection()).has_table(name))
