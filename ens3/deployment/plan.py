"""A deployment directory (``ens3 deploy init``): credentials and one zenoh config per role.

Layout (docs/deploy.md)::

    DIR/deploy.json                   hosts, port, identities, revoked names (no secrets)
    DIR/ca/ca.pem, ca.key             the CA: stays with the administrator, never copied out
    DIR/coordinator/                  ca.pem, coordinator.pem, coordinator.key, zenoh.json5
    DIR/workers/NAME/                 ca.pem, NAME.pem, NAME.key, zenoh.json5
    DIR/robot-workers/NAME/, DIR/operators/NAME/   the same

Each role directory is everything one host needs, and holds no other role's key. Every
config speaks only ``tls/`` with mutual authentication; the coordinator's runs zenoh as the
router every other host connects to (clients never talk to each other) and carries the access
control (``ens3.deployment.acl``) naming each identity's certificate, so adding or revoking an
identity rewrites the coordinator's config (restart the coordinator to apply it: zenoh reads
access control at start).
"""

from __future__ import annotations

import base64
import json
import re
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ens3.common import limits
from ens3.common.errors import Ens3Error
from ens3.deployment import acl, pki
from ens3.deployment.secrets import write_private
from ens3.deployment.zenoh_config import RETRY

ROLES = {"worker": "workers", "robot-worker": "robot-workers", "operator": "operators"}
NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,62}$")
DEFAULT_PORT = 7447
INVENTORY = "deploy.json"


def init(root: Path, hosts: list[str], port: int = DEFAULT_PORT, workers: Sequence[str] = (),
         robot_workers: Sequence[str] = (), operators: Sequence[str] = ()) -> list[Path]:
    """Create the CA, the coordinator's credentials and every identity; the role dirs."""
    if (root / INVENTORY).exists():
        raise Ens3Error(f"{root}: already a deployment (add identities with "
                        "`ens3 deploy add-worker`)")
    if not hosts:
        raise Ens3Error("--coordinator: give at least one host name or address")
    for h in hosts:
        if not re.fullmatch(r"[A-Za-z0-9.:_-]{1,253}", h):
            raise Ens3Error(f"--coordinator: {h!r} is not a host name or address")
    ca = pki.make_ca()
    pki.write_public(root / "ca" / "ca.pem", ca.cert_pem)
    write_private(root / "ca" / "ca.key", ca.key_pem)
    inv: dict[str, Any] = {"format": "ens3.deploy/1", "hosts": hosts, "port": port,
                           "identities": {}, "revoked": []}
    server = pki.issue(ca, "coordinator", hosts)
    coord = root / "coordinator"
    pki.write_public(coord / "ca.pem", ca.cert_pem)
    pki.write_public(coord / "coordinator.pem", server.cert_pem)
    write_private(coord / "coordinator.key", server.key_pem)
    made = [coord]
    for role, names in (("worker", workers), ("robot-worker", robot_workers),
                        ("operator", operators)):
        for name in names:
            made.append(_add(root, inv, ca, name, role))
    _save(root, inv)
    return made


def add(root: Path, name: str, role: str) -> Path:
    """A new identity of ``role``; rewrites the coordinator's access control."""
    inv = load(root)
    ca = pki.Issued((root / "ca" / "ca.pem").read_bytes(), _read_ca_key(root))
    path = _add(root, inv, ca, name, role)
    _save(root, inv)
    return path


def revoke(root: Path, name: str) -> str:
    """Remove an identity: its directory goes and the coordinator's access control no longer
    names its certificate, so everything it sends is denied (restart the coordinator)."""
    inv = load(root)
    cn = next((cn for cn, i in inv["identities"].items() if i["name"] == name), None)
    if cn is None:
        raise Ens3Error(f"{root}: no identity {name!r} (see {root / INVENTORY})")
    ident = inv["identities"].pop(cn)
    inv["revoked"].append(cn)
    shutil.rmtree(root / ROLES[ident["role"]] / name, ignore_errors=True)
    _save(root, inv)
    return cn


def load(root: Path) -> dict[str, Any]:
    try:
        inv = json.loads((root / INVENTORY).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise Ens3Error(f"{root}: not a deployment made by `ens3 deploy init` ({exc})") from None
    if inv.get("format") != "ens3.deploy/1":
        raise Ens3Error(f"{root / INVENTORY}: not an ens3.deploy/1 file")
    return dict(inv)


def _read_ca_key(root: Path) -> bytes:
    try:
        return (root / "ca" / "ca.key").read_bytes()
    except OSError:
        raise Ens3Error(f"{root}/ca/ca.key: the CA key is needed to add an identity") from None


def _add(root: Path, inv: dict[str, Any], ca: pki.Issued, name: str, role: str) -> Path:
    if role not in ROLES:
        raise Ens3Error(f"unknown role {role!r} (one of {', '.join(ROLES)})")
    if not NAME.match(name):
        raise Ens3Error(f"{name!r}: a name is letters, digits, '-' and '_' (at most 63)")
    if any(i["name"] == name for i in inv["identities"].values()):
        raise Ens3Error(f"{root}: there is already an identity named {name!r}")
    cn = f"{role}.{name}"
    if cn in inv["revoked"]:  # its old certificate would be let in again under that name
        raise Ens3Error(f"{name!r} was revoked; give the new identity another name")
    issued = pki.issue(ca, cn)
    where = root / ROLES[role] / name
    pki.write_public(where / "ca.pem", ca.cert_pem)
    pki.write_public(where / f"{name}.pem", issued.cert_pem)
    write_private(where / f"{name}.key", issued.key_pem)
    inv["identities"][cn] = {"role": role, "name": name}
    client = client_config(inv, ca.cert_pem, issued)
    write_private(where / "zenoh.json5", json.dumps(client, indent=1).encode())
    return where


def _save(root: Path, inv: dict[str, Any]) -> None:
    """Write the inventory and (re)write the coordinator's config from it."""
    coord = root / "coordinator"
    server = pki.Issued((coord / "coordinator.pem").read_bytes(),
                        (coord / "coordinator.key").read_bytes())
    config = coordinator_config(inv, (coord / "ca.pem").read_bytes(), server)
    write_private(coord / "zenoh.json5", json.dumps(config, indent=1).encode())
    pki.write_public(root / INVENTORY, (json.dumps(inv, indent=1) + "\n").encode())


def _b64(data: bytes) -> str:
    return base64.b64encode(data).decode()


def _common(tls: dict[str, Any]) -> dict[str, Any]:
    """What every role's config shares: TLS only, no scouting, bounded messages."""
    return {
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"link": {
            "protocols": ["tls", "quic"],
            "tls": {"enable_mtls": True, "verify_name_on_connect": True, **tls},
            "rx": {"max_message_size": limits.MAX_MESSAGE_BYTES + 64 * 1024},
        }},
        "low_pass_filter": [{
            "id": "ens3-message-size", "messages": ["put", "delete", "query", "reply"],
            "key_exprs": ["ens3/**"], "size_limit": limits.MAX_MESSAGE_BYTES,
        }],
    }


def coordinator_config(inv: dict[str, Any], ca_pem: bytes, server: pki.Issued) -> dict[str, Any]:
    config = _common({
        "root_ca_certificate_base64": _b64(ca_pem),
        "listen_certificate_base64": _b64(server.cert_pem),
        "listen_private_key_base64": _b64(server.key_pem),
    })
    config["mode"] = "router"
    config["listen"] = {"endpoints": [f"tls/0.0.0.0:{inv['port']}"]}
    by_role: dict[str, list[str]] = {role: [] for role in ROLES}
    for cn, ident in sorted(inv["identities"].items()):
        by_role[ident["role"]].append(cn)
    config["access_control"] = acl.access_control(by_role)
    return config


def client_config(inv: dict[str, Any], ca_pem: bytes, own: pki.Issued) -> dict[str, Any]:
    config = _common({
        "root_ca_certificate_base64": _b64(ca_pem),
        "connect_certificate_base64": _b64(own.cert_pem),
        "connect_private_key_base64": _b64(own.key_pem),
    })
    # A peer, not a client: it may start before the coordinator and keeps retrying (a client
    # gives up at once). It listens nowhere and scouts nothing, so it talks to the
    # coordinator's router only.
    config["mode"] = "peer"
    config["listen"] = {"endpoints": []}
    config["connect"] = {"endpoints": [f"tls/{_host(h)}:{inv['port']}" for h in inv["hosts"]],
                         "timeout_ms": 1000, "exit_on_failure": False,
                         "retry": json.loads(RETRY)}  # the same backoff as every ens3 session
    return config


def _host(h: str) -> str:
    return f"[{h}]" if ":" in h else h  # an IPv6 address in an endpoint
