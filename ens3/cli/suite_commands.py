"""ens3 CLI: behaviour suites — ``ens3 retest NET SUITE`` (docs/suites.md).

A thin adapter over ``ens3.analysis.retest``: the network argument is a file or ``DB:REF``
(``DB:champion`` too); a sealed suite's use is recorded in a run DB — ``--db``, else the DB
``NET`` names — and refused up front when there is none to record it in.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from ens3.common.errors import Ens3Error
from ens3.coordinator.netref import resolve_network, split_db_ref

if TYPE_CHECKING:
    from ens3.analysis.retest import SuiteReport

Net = Annotated[str, typer.Argument(help="network: FILE.json, DB:ID, DB:best or DB:champion")]
SuiteArg = Annotated[Path, typer.Argument(help="suite TOML file (docs/suites.md)")]
Json = Annotated[bool, typer.Option("--json", help="print one JSON object")]
Db = Annotated[Path | None, typer.Option(
    "--db", help="run DB that records the use of a sealed suite (default: NET's DB)")]


def retest(network: Net, suite: SuiteArg, json_: Json = False, db: Db = None) -> None:
    """Run a suite on a network: per world its successes with a Wilson 95 % interval, and
    whether the suite passes (every world at its bar)."""
    from ens3.analysis.retest import retest as run_suite
    from ens3.analysis.retest import suite_use
    from ens3.common.suite import load_suite

    found = load_suite(suite)
    genome = resolve_network(network)
    ledger = _ledger(network, found.sealed, db, suite)
    report = run_suite(genome, found)
    if ledger is not None:  # before anything is shown: a consultation seen is a consultation
        from ens3.coordinator.store.sqlite import Store

        with Store.open(ledger) as store:
            store.record_suite_use(suite_use(found, report, genome, network, "retest"))
    if json_:
        return typer.echo(json.dumps(report.to_json()))
    typer.echo(_table(report, found.bar))


def _ledger(network: str, sealed: bool, db: Path | None, suite: Path) -> Path | None:
    """Where a sealed suite's use is recorded; None for an unsealed suite."""
    if not sealed:
        return None
    if db is not None:
        return db
    ref = split_db_ref(network)
    if ref is not None and ref[0].exists():
        return ref[0]
    raise Ens3Error(f"{suite}: a sealed suite: every use is recorded in a run DB; give --db DB "
                    "(or the network as DB:REF)")


def _table(report: SuiteReport, bar: float) -> str:
    from ens3.analysis.tables import table

    rows = [(w.world, f"{w.successes}/{w.episodes}", f"{100 * w.rate:.0f}%",
             f"[{100 * w.low:.0f}%, {100 * w.high:.0f}%]", "pass" if w.passed else "FAIL")
            for w in report.worlds]
    verdict = "passes" if report.passed else "fails"
    sealed = " (sealed)" if report.sealed else ""
    return (table(["world", "successes", "rate", "Wilson 95 %", f"bar {100 * bar:.0f}%"], rows)
            + f"\nsuite {report.suite}{sealed} {verdict}")


def register(app: typer.Typer) -> None:
    app.command()(retest)
