"""A deployment directory (``ens3 deploy init``): credentials and one zenoh config per role.

Layout (docs/deploy.md)::

    DIR/deploy.json                   hosts, port, identities, revoked names (no secrets)
    DIR/ca/ca.pem, ca.key             the CA: stays with the administrator, never copied out
    DIR/coordinator/                  ca.pem, coordinator.pem, coordinator.key, zenoh.json5,
                                      revoked.txt (``revocation``: watched while it runs)
    DIR/workers/NAME/                 ca.pem, NAME.pem, NAME.key, zenoh.json5
    DIR/robot-workers/NAME/, DIR/operators/NAME/   the same
    DIR/routers/NAME/                 ca.pem, NAME.pem, NAME.key, zenoh.json5 (``add-router``)

Each role directory is everything one host needs, and holds no other role's key. Every
config speaks only ``tls/`` with mutual authentication; the coordinator's runs zenoh as a
router, and so does each extra router (``ens3 router``), which dials its upstream (the
coordinator or another router): together a tree of routers, a mesh. An identity connects to
the router it is attached to (``--via``; the coordinator by default); clients never talk to
each other. Every router carries the access control (``ens3.deployment.acl``) naming each
identity's certificate, since an identity is checked where it attaches; so adding or revoking
an identity rewrites every router's config (restart them to apply it: zenoh reads access
control at start). A revocation also takes effect without a restart: the coordinator watches
``revoked.txt`` beside its config and refuses a listed identity everything from then on.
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
from ens3.deployment import acl, pki, revocation
from ens3.deployment.secrets import write_private
from ens3.deployment.zenoh_config import RETRY

ROLES = {"worker": "workers", "robot-worker": "robot-workers", "operator": "operators"}
NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,62}$")
DEFAULT_PORT = 7447
INVENTORY = "deploy.json"
COORDINATOR = "coordinator"  # its certificate's common name, and the default attach point


def init(root: Path, hosts: list[str], port: int = DEFAULT_PORT, workers: Sequence[str] = (),
         robot_workers: Sequence[str] = (), operators: Sequence[str] = ()) -> list[Path]:
    """Create the CA, the coordinator's credentials and every identity; the role dirs."""
    if (root / INVENTORY).exists():
        raise Ens3Error(f"{root}: already a deployment (add identities with "
                        "`ens3 deploy add-worker`)")
    _check_hosts(hosts, "--coordinator")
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


def add(root: Path, name: str, role: str, via: str | None = None) -> Path:
    """A new identity of ``role``, attached to router ``via`` (default: the coordinator);
    rewrites every router's access control."""
    inv = load(root)
    ca = pki.Issued((root / "ca" / "ca.pem").read_bytes(), _read_ca_key(root))
    path = _add(root, inv, ca, name, role, via)
    _save(root, inv)
    return path


def add_router(root: Path, name: str, hosts: list[str], upstream: str = COORDINATOR,
               port: int = DEFAULT_PORT) -> Path:
    """A router ``router.NAME`` listening on ``hosts``:``port`` and dialing ``upstream`` (the
    coordinator or a router already made); identities attach to it with ``--via NAME``."""
    inv = load(root)
    routers = inv.setdefault("routers", {})
    if not NAME.match(name):
        raise Ens3Error(f"{name!r}: a router name is letters, digits, '-' and '_' (at most 63)")
    if name in routers or name == COORDINATOR:
        raise Ens3Error(f"{root}: there is already a router named {name!r}")
    if upstream != COORDINATOR and upstream not in routers:
        raise Ens3Error(f"--upstream {upstream!r}: no such router (the coordinator or one of: "
                        f"{', '.join(routers) or 'none yet'})")
    _check_hosts(hosts, "--host")
    ca = pki.Issued((root / "ca" / "ca.pem").read_bytes(), _read_ca_key(root))
    issued = pki.issue(ca, f"router.{name}", hosts)
    where = root / "routers" / name
    pki.write_public(where / "ca.pem", ca.cert_pem)
    pki.write_public(where / f"{name}.pem", issued.cert_pem)
    write_private(where / f"{name}.key", issued.key_pem)
    routers[name] = {"hosts": hosts, "port": port, "upstream": upstream}
    _save(root, inv)
    return where


def revoke(root: Path, name: str) -> str:
    """Remove an identity: its directory goes and no router's access control names its
    certificate any more, so everything it sends is denied (restart the routers)."""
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


def _check_hosts(hosts: list[str], flag: str) -> None:
    if not hosts:
        raise Ens3Error(f"{flag}: give at least one host name or address")
    for h in hosts:
        if not re.fullmatch(r"[A-Za-z0-9.:_-]{1,253}", h):
            raise Ens3Error(f"{flag}: {h!r} is not a host name or address")


def _read_ca_key(root: Path) -> bytes:
    try:
        return (root / "ca" / "ca.key").read_bytes()
    except OSError:
        raise Ens3Error(f"{root}/ca/ca.key: the CA key is needed to add an identity") from None


def _add(root: Path, inv: dict[str, Any], ca: pki.Issued, name: str, role: str,
         via: str | None = None) -> Path:
    if via is not None and via != COORDINATOR and via not in inv.get("routers", {}):
        raise Ens3Error(f"--via {via!r}: no such router (add it with `ens3 deploy add-router`)")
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
    if via is not None and via != COORDINATOR:
        inv["identities"][cn]["via"] = via
    client = client_config(inv, ca.cert_pem, issued, via)
    write_private(where / "zenoh.json5", json.dumps(client, indent=1).encode())
    return where


def _save(root: Path, inv: dict[str, Any]) -> None:
    """Write the inventory and (re)write every router's config (the coordinator's too)."""
    coord = root / "coordinator"
    ca_pem = (coord / "ca.pem").read_bytes()
    server = pki.Issued((coord / "coordinator.pem").read_bytes(),
                        (coord / "coordinator.key").read_bytes())
    config = coordinator_config(inv, ca_pem, server)
    write_private(coord / "zenoh.json5", json.dumps(config, indent=1).encode())
    revocation.write(revocation.beside(coord / "zenoh.json5"), inv["revoked"])
    for name in inv.get("routers", {}):
        where = root / "routers" / name
        own = pki.Issued((where / f"{name}.pem").read_bytes(),
                         (where / f"{name}.key").read_bytes())
        config = router_config(inv, ca_pem, own, name)
        write_private(where / "zenoh.json5", json.dumps(config, indent=1).encode())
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


def _router(inv: dict[str, Any], ca_pem: bytes, own: pki.Issued, port: int,
            me: str) -> dict[str, Any]:
    """A router listening on every address with ``own``, carrying the access control."""
    config = _common({
        "root_ca_certificate_base64": _b64(ca_pem),
        "listen_certificate_base64": _b64(own.cert_pem),
        "listen_private_key_base64": _b64(own.key_pem),
    })
    config["mode"] = "router"
    config["listen"] = {"endpoints": [f"tls/0.0.0.0:{port}"]}
    by_role: dict[str, list[str]] = {role: [] for role in ROLES}
    for cn, ident in sorted(inv["identities"].items()):
        by_role[ident["role"]].append(cn)
    # the coordinator and the other routers: a router sees their certificates, not the
    # identities behind them, which the router they attach to has checked
    mesh = [COORDINATOR, *(f"router.{r}" for r in inv.get("routers", {}))]
    config["access_control"] = acl.access_control(by_role, [cn for cn in mesh if cn != me])
    return config


def coordinator_config(inv: dict[str, Any], ca_pem: bytes, server: pki.Issued) -> dict[str, Any]:
    return _router(inv, ca_pem, server, inv["port"], COORDINATOR)


def router_config(inv: dict[str, Any], ca_pem: bytes, own: pki.Issued,
                  name: str) -> dict[str, Any]:
    """Router ``name``: listens on its port and dials its upstream, retrying forever (either
    may start first)."""
    spec = inv["routers"][name]
    config = _router(inv, ca_pem, own, spec["port"], f"router.{name}")
    tls = config["transport"]["link"]["tls"]  # it dials with the certificate it serves with
    tls["connect_certificate_base64"] = _b64(own.cert_pem)
    tls["connect_private_key_base64"] = _b64(own.key_pem)
    config["connect"] = _dial(inv, spec["upstream"])
    return config


def client_config(inv: dict[str, Any], ca_pem: bytes, own: pki.Issued,
                  via: str | None = None) -> dict[str, Any]:
    config = _common({
        "root_ca_certificate_base64": _b64(ca_pem),
        "connect_certificate_base64": _b64(own.cert_pem),
        "connect_private_key_base64": _b64(own.key_pem),
    })
    # A peer, not a client: it may start before the coordinator and keeps retrying (a client
    # gives up at once). It listens nowhere and scouts nothing, so it talks to the router it
    # is attached to only.
    config["mode"] = "peer"
    config["listen"] = {"endpoints": []}
    config["connect"] = _dial(inv, via or COORDINATOR)
    return config


def _dial(inv: dict[str, Any], router: str) -> dict[str, Any]:
    """The ``connect`` section for the coordinator's or a router's every address."""
    spec = inv if router == COORDINATOR else inv["routers"][router]
    return {"endpoints": [f"tls/{_host(h)}:{spec['port']}" for h in spec["hosts"]],
            "timeout_ms": 1000, "exit_on_failure": False,
            "retry": json.loads(RETRY)}  # the same backoff as every ens3 session


def _host(h: str) -> str:
    return f"[{h}]" if ":" in h else h  # an IPv6 address in an endpoint
