"""zenoh key expressions (docs/design.md §5). One place, so both sides agree."""

from __future__ import annotations

PREFIX = "ens3"


def announce(run: str) -> str:
    return f"{PREFIX}/{run}/announce"


def lease(run: str) -> str:
    return f"{PREFIX}/{run}/lease"


def submit(run: str) -> str:
    return f"{PREFIX}/{run}/submit"


def status(run: str) -> str:
    return f"{PREFIX}/{run}/status"


def control(run: str) -> str:
    return f"{PREFIX}/{run}/control"


def worker_token(kind: str, worker_id: str) -> str:
    return f"{PREFIX}/workers/{kind}/{worker_id}"


WORKERS = f"{PREFIX}/workers/**"
ALL_ANNOUNCE = f"{PREFIX}/*/announce"
ALL_LEASE = f"{PREFIX}/*/lease"
