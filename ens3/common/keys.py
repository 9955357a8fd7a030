"""zenoh key expressions (docs/design.md §5). One place, so both sides agree.

Per-identity key spaces (docs/deploy.md, "Trust model"): a worker leases on
``ens3/<run>/lease/<identity>``, submits on ``ens3/<run>/submit/<identity>`` and holds its
liveliness tokens under ``ens3/workers/<identity>/``. With the configs of ``ens3 deploy`` the
identity is the peer's certificate common name and the coordinator's access control lets each
certificate use only its own key space, so the coordinator learns who sent a request from the
key, which the peer cannot choose. The identity's prefix is its role (``worker.``,
``robot-worker.``, ``operator.``); an identity without one of these prefixes is a sim worker
(a local ``ens3 run`` without certificates).
"""

from __future__ import annotations

import re

PREFIX = "ens3"
ROLES = ("worker", "robot-worker", "operator")
# Printable, bounded, one key chunk: no '/', '*', '$', '?', '#' or control characters.
IDENTITY = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,127}")


def announce(run: str) -> str:
    return f"{PREFIX}/{run}/announce"


def lease(run: str, identity: str) -> str:
    return f"{PREFIX}/{run}/lease/{identity}"


def submit(run: str, identity: str) -> str:
    return f"{PREFIX}/{run}/submit/{identity}"


def leases(run: str) -> str:
    """What the coordinator serves: every identity's lease key of the run."""
    return f"{PREFIX}/{run}/lease/*"


def submits(run: str) -> str:
    return f"{PREFIX}/{run}/submit/*"


def status(run: str, asker: str | None = None) -> str:
    """The run's status key; with ``asker``, that identity's own door to it (the access
    control of ``ens3 deploy`` lets an operator query only ``status/<its CN>``); without, the
    shared door of a loopback run without certificates."""
    return f"{PREFIX}/{run}/status" + (f"/{asker}" if asker else "")


def control(run: str, asker: str | None = None) -> str:
    return f"{PREFIX}/{run}/control" + (f"/{asker}" if asker else "")


QUERIES = ("status", "control")  # what is asked of a run, rather than leased from it


def asked_as(selector: str, asker: str | None) -> str:
    """``selector`` (a run's status or control key) at the door of identity ``asker``; any
    other selector, or no asker, unchanged."""
    parts = selector.split("/")
    if asker and len(parts) == 3 and parts[0] == PREFIX and parts[2] in QUERIES:
        return f"{selector}/{asker}"
    return selector


def worker_token(identity: str, instance: str) -> str:
    """One worker process's liveliness token (an identity may run several processes)."""
    return f"{PREFIX}/workers/{identity}/{instance}"


def valid_identity(name: str) -> bool:
    return IDENTITY.fullmatch(name) is not None


def identity_of(key: str) -> str | None:
    """The identity a lease or submit key names (its last chunk), None if it names none."""
    last = str(key).rsplit("/", 1)[-1]
    return last if valid_identity(last) else None


def token_identity(key: str) -> str | None:
    """The identity of a liveliness token ``ens3/workers/<identity>/<instance>``."""
    parts = str(key).split("/")
    if len(parts) != 4 or parts[:2] != [PREFIX, "workers"] or not valid_identity(parts[3]):
        return None
    return parts[2] if valid_identity(parts[2]) else None


def role_of(identity: str) -> str:
    """``worker`` (sim), ``robot-worker`` or ``operator``: the prefix before the first dot;
    an identity without a known prefix is a sim worker."""
    prefix = identity.split(".", 1)[0]
    return prefix if prefix in ROLES and "." in identity else "worker"


def target_of(identity: str) -> str | None:
    """The jobs this identity may lease: 'sim', 'robot', or None (an operator leases none)."""
    return {"worker": "sim", "robot-worker": "robot"}.get(role_of(identity))


WORKERS = f"{PREFIX}/workers/**"
ALL_ANNOUNCE = f"{PREFIX}/*/announce"


def manifest(run: str, digest: str) -> str:
    """A generation manifest (``common.manifest``) by its hash: a worker queries it once."""
    return f"{PREFIX}/{run}/manifest/{digest}"


def manifests(run: str) -> str:
    """What the coordinator answers: every manifest of the run."""
    return f"{PREFIX}/{run}/manifest/*"
