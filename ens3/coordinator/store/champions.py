"""The champion a run chose and the uses of sealed suites: their rows in and out
(``champions``, ``suite_uses``; docs/schema.md). Called by ``Store`` inside its transactions."""

from __future__ import annotations

from sqlalchemy import insert, select
from sqlalchemy.orm import Session

from ens3.coordinator.store.models import ChampionRow, SuiteUseRow
from ens3.coordinator.store.records import ChampionRecord, SuiteUse


def set_champion(s: Session, c: ChampionRecord) -> None:
    """Store the run's champion; a run chooses once (a second call for the run is refused by
    the primary key, so a resumed run cannot silently change its choice)."""
    s.execute(insert(ChampionRow).values(
        run_id=c.run_id, number=c.number, successes=c.successes, episodes=c.episodes,
        scores=c.scores, chosen_at=c.chosen_at))


def champion(s: Session, run_id: int) -> ChampionRecord | None:
    row = s.execute(select(ChampionRow.__table__).where(ChampionRow.run_id == run_id)).mappings().first()
    return None if row is None else ChampionRecord(**row)


def record_suite_use(s: Session, use: SuiteUse) -> None:
    s.execute(insert(SuiteUseRow).values(
        suite_hash=use.suite_hash, suite_name=use.suite_name, used_at=use.used_at,
        command=use.command, network=use.network, network_hash=use.network_hash,
        passed=use.passed))


def suite_uses(s: Session, suite_hash: str | None = None) -> list[SuiteUse]:
    """Every recorded use (of one suite, if ``suite_hash``), oldest first."""
    t = SuiteUseRow.__table__
    stmt = select(t.c.suite_hash, t.c.suite_name, t.c.used_at, t.c.command, t.c.network,
                  t.c.network_hash, t.c.passed).order_by(t.c.used_at, t.c.id)
    if suite_hash is not None:
        stmt = stmt.where(t.c.suite_hash == suite_hash)
    return [SuiteUse(**r) for r in s.execute(stmt).mappings()]
