"""The ``trust`` table: per identity, its probation's ledger and its quarantine (what
``ens3.coordinator.dispatch.verify`` and the lease book learnt), so a restarted coordinator
still refuses an identity it caught lying until an operator clears it (``ens3 trust clear``).

Each function runs inside the caller's transaction (one ``Session``)."""

from __future__ import annotations

from typing import Any, cast

from sqlalchemy import Table, delete, select
from sqlalchemy.dialects.sqlite import insert as sqlite_insert
from sqlalchemy.orm import Session

from ens3.coordinator.store.models import TrustRow
from ens3.coordinator.store.records import TrustInfo

TRUST = cast(Table, TrustRow.__table__)


def trust(s: Session) -> dict[str, TrustInfo]:
    """Every identity's row, by identity."""
    rows = s.execute(select(TRUST).order_by(TRUST.c.identity)).mappings()
    return {r["identity"]: TrustInfo(**r) for r in rows}


def record(s: Session, identity: str, now: float, held: int | None,
           quarantined: str | None) -> None:
    """Set the identity's ledger count (``held``) and/or quarantine (a reason); a None leaves
    that column as it is (a new row: 0 held, not quarantined)."""
    values: dict[str, Any] = {"identity": identity, "held": held or 0,
                              "quarantined": quarantined, "updated_at": now}
    update: dict[str, Any] = {"updated_at": now}
    if held is not None:
        update["held"] = held
    if quarantined is not None:
        update["quarantined"] = quarantined
    s.execute(sqlite_insert(TRUST).values(values).on_conflict_do_update(
        index_elements=["identity"], set_=update))


def clear(s: Session, identity: str) -> bool:
    """Forget what was learnt of the identity (quarantine and probation); False if nothing was."""
    result = s.execute(delete(TRUST).where(TRUST.c.identity == identity))
    return bool(getattr(result, "rowcount", 0))
