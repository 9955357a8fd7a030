"""`ens3 deploy add-router` and `--via`: the configs of a mesh of routers (no root needed; the
run across a real mesh is tests/deploy/test_mesh.py)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from ens3.common.errors import Ens3Error
from ens3.deployment import plan
from tests.ens3cli import ens3_error, ens3_ok


def config(path: Path) -> dict[str, Any]:
    return dict(json.loads(path.read_text()))


def subjects(cfg: dict[str, Any]) -> dict[str, list[str]]:
    return {s["id"]: s["cert_common_names"] for s in cfg["access_control"]["subjects"]}


@pytest.fixture
def root(tmp_path: Path) -> Path:
    root = tmp_path / "lab"
    ens3_ok("deploy", "init", root, "--coordinator", "coord.lab", "--workers", "w0",
            "--operators", "")
    ens3_ok("deploy", "add-router", root, "a", "--host", "a.lab,198.18.0.2")
    ens3_ok("deploy", "add-router", root, "b", "--host", "b.lab", "--upstream", "a",
            "--port", "7450")
    ens3_ok("deploy", "add-worker", root, "w1", "--via", "b")
    ens3_ok("deploy", "add-operator", root, "op", "--via", "a")
    return root


def test_each_router_dials_its_upstream_and_checks_every_identity(root: Path) -> None:
    """A router listens on its port and dials its upstream's every address with its own
    certificate; every router (the coordinator's too) names every identity in its access
    control and trusts the links of the coordinator and the other routers, never itself."""
    coord, a, b = (config(root / d / "zenoh.json5")
                   for d in ("coordinator", "routers/a", "routers/b"))
    assert a["mode"] == b["mode"] == "router"
    assert a["connect"]["endpoints"] == ["tls/coord.lab:7447"]
    assert b["connect"]["endpoints"] == ["tls/a.lab:7447", "tls/198.18.0.2:7447"]
    assert b["listen"]["endpoints"] == ["tls/0.0.0.0:7450"]
    assert "connect" not in coord  # the coordinator is dialed, it dials nobody
    tls = b["transport"]["link"]["tls"]
    assert tls["enable_mtls"] and tls["connect_certificate_base64"] \
        == tls["listen_certificate_base64"]
    identities = {"worker.w0", "worker.w1", "operator.op"}
    for cfg, mesh in ((coord, ["router.a", "router.b"]), (a, ["coordinator", "router.b"]),
                      (b, ["coordinator", "router.a"])):
        assert cfg["access_control"]["default_permission"] == "deny"
        assert subjects(cfg) == {"mesh": mesh, **{cn: [cn] for cn in identities}}


def test_an_identity_dials_only_the_router_it_is_attached_to(root: Path) -> None:
    """`--via b` makes a config that dials router b only; without it, the coordinator."""
    assert config(root / "workers/w1/zenoh.json5")["connect"]["endpoints"] == ["tls/b.lab:7450"]
    assert config(root / "operators/op/zenoh.json5")["connect"]["endpoints"] == [
        "tls/a.lab:7447", "tls/198.18.0.2:7447"]
    assert config(root / "workers/w0/zenoh.json5")["connect"]["endpoints"] == [
        "tls/coord.lab:7447"]


def test_a_revoked_identity_leaves_every_router(root: Path) -> None:
    """Revoking rewrites the routers' access control too: the name is in none of them."""
    ens3_ok("deploy", "revoke", root, "w1")
    for d in ("coordinator", "routers/a", "routers/b"):
        assert "worker.w1" not in subjects(config(root / d / "zenoh.json5"))


def test_a_deployment_without_routers_trusts_no_link(tmp_path: Path) -> None:
    """Without routers the coordinator's access control is per identity only."""
    plan.init(tmp_path / "one", ["coord.lab"], workers=["w"])
    assert "mesh" not in subjects(config(tmp_path / "one/coordinator/zenoh.json5"))


@pytest.mark.parametrize(("argv", "says"), [
    (["add-router", "{root}", "c", "--host", "c.lab", "--upstream", "nowhere"], "no such router"),
    (["add-router", "{root}", "a", "--host", "a2.lab"], "already a router named 'a'"),
    (["add-router", "{root}", "coordinator", "--host", "x.lab"], "already a router"),
    (["add-router", "{root}", "c", "--host", "bad host!"], "is not a host name"),
    (["add-router", "{root}", "c/../x", "--host", "c.lab"], "a router name is"),
    (["add-worker", "{root}", "w2", "--via", "nowhere"], "--via 'nowhere': no such router"),
])
def test_bad_mesh_flags_are_one_line_errors(root: Path, argv: list[str], says: str) -> None:
    """A bad router name, host, upstream or attach point: one line naming it, exit 2, and
    the deployment unchanged."""
    before = (root / "deploy.json").read_text()
    assert says in ens3_error("deploy", *[a.format(root=root) for a in argv])
    assert (root / "deploy.json").read_text() == before


def test_ens3_router_refuses_a_config_that_is_not_a_router(root: Path) -> None:
    """`ens3 router` on a worker's config: one line saying so, no session left open."""
    assert "not a router's config" in ens3_error(
        "router", "--zenoh-config", root / "workers/w1/zenoh.json5")


def test_ens3_router_refuses_to_route_in_clear_off_loopback(root: Path) -> None:
    """`--listen tcp/0.0.0.0:…` needs --insecure, as the coordinator's does."""
    assert "--insecure" in ens3_error("router", "--zenoh-config",
                                      root / "routers/a/zenoh.json5", "--listen",
                                      "tcp/0.0.0.0:7451")


def test_add_router_needs_a_deployment(tmp_path: Path) -> None:
    with pytest.raises(Ens3Error, match="not a deployment"):
        plan.add_router(tmp_path / "none", "a", ["a.lab"])
