"""A real campaign database for in-process tests: tests/integration/campaign/campaign.toml
(ENS³, NEAT and CMA-ES, one seed, three tiny generations), its runs evaluated inline by the
one run path (no zenoh, no worker processes: a few seconds)."""

from __future__ import annotations

from pathlib import Path

from ens3.common.campaign import load_campaign
from ens3.coordinator.campaign import pre_registration, read_cells, runs_to_drive
from ens3.coordinator.dispatch.transport import Transport
from ens3.coordinator.runner import coordinate
from ens3.coordinator.store.sqlite import Store
from ens3.coordinator.watch import Watch

CAMPAIGN = Path(__file__).resolve().parent / "integration" / "campaign" / "campaign.toml"


def build_campaign_db(path: Path, campaign: Path = CAMPAIGN, register: bool = False) -> Path:
    """The campaign's DB; ``register``: pre-registered first, as ``ens3 campaign`` does."""
    spec = load_campaign(campaign)
    cells = read_cells(campaign, spec)
    with Store.open(path) as store:
        if register:
            reg = pre_registration(campaign, spec)
            store.register_campaign(reg.name, reg.sha256, reg.text, reg.seeds, reg.arms)
        coordinate(store, runs_to_drive(store, cells, {}), Transport(inline=True),
                   watch=Quiet())
    return path


class Quiet(Watch):
    """A watch that shows nothing."""
