"""A real campaign database for in-process tests: tests/integration/campaign/campaign.toml
(ENS³, NEAT and CMA-ES, one seed, three tiny generations), its runs evaluated inline by the
campaign runner (no zenoh, no worker processes: a few seconds)."""

from __future__ import annotations

from pathlib import Path

from ens3.common.campaign import load_campaign
from ens3.coordinator.campaign import CampaignRunner, read_cells
from ens3.coordinator.store.sqlite import Store

CAMPAIGN = Path(__file__).resolve().parent / "integration" / "campaign" / "campaign.toml"


def build_campaign_db(path: Path, campaign: Path = CAMPAIGN) -> Path:
    cells = read_cells(campaign, load_campaign(campaign))
    with Store.open(path) as store:
        CampaignRunner(store, cells, {}, concurrent=1, session=None).run()
    return path
