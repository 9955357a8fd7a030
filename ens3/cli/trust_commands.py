"""ens3 CLI: ``ens3 trust list|clear DB`` — what verification learnt of each identity (its
probation, its quarantine), kept in the run database across coordinator restarts
(docs/deploy.md, "Trust model")."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from ens3.common.errors import Ens3Error

if TYPE_CHECKING:
    from ens3.coordinator.store.sqlite import Store

Db = Annotated[Path, typer.Argument(help="the run database (.db)")]


def _store(path: Path, readonly: bool = False) -> Store:
    from ens3.coordinator.store.sqlite import Store

    if not path.is_file():
        raise Ens3Error(f"{path}: no such database")
    return Store.open(path, readonly=readonly)


def list_trust(db: Db) -> None:
    """Each identity the coordinator has judged: results that held, and its quarantine."""
    with _store(db, readonly=True) as store:
        rows = store.trust()
    if not rows:
        print("no identity judged yet")
    for t in rows.values():
        state = f"quarantined: {t.quarantined}" if t.quarantined else "trusted"
        print(f"{t.identity}\theld {t.held}\t{state}")


def clear(db: Db, identity: Annotated[str, typer.Argument(help="the identity to forgive")]) -> None:
    """Lift an identity's quarantine and forget its probation (it starts afresh, on probation);
    a running coordinator sees it at its next start."""
    with _store(db) as store:
        if not store.clear_trust(identity):
            raise Ens3Error(f"{identity}: the database holds nothing of this identity "
                            "(see `ens3 trust list DB`)")
    print(f"{identity}: cleared; a coordinator started on {db} leases to it again, on probation")


def register(app: typer.Typer) -> None:
    """Add the ``trust`` group to ``app``."""
    trust_app = typer.Typer(help="Identities caught lying or erring, and their probation "
                                 "(docs/deploy.md).", no_args_is_help=True)
    trust_app.command("list")(list_trust)
    trust_app.command("clear")(clear)
    app.add_typer(trust_app, name="trust")
