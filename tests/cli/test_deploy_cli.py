"""`ens3 deploy`: a CA, per-identity certificates and per-role zenoh configs that hold only
their own key, speak only TLS with mutual authentication, and name every identity in the
coordinator's access control."""

from __future__ import annotations

import json
import stat
from pathlib import Path
from typing import Any

from cryptography import x509

ROLE_DIRS = ["coordinator", "workers/w1", "workers/w2", "robot-workers/k1", "operators/op"]


def _init(cli: Any, root: Path) -> None:
    out = cli("deploy", "init", str(root), "--coordinator", "coord.lab,198.18.0.1",
              "--workers", "w1,w2", "--robot-workers", "k1", "--operators", "op")
    assert out.returncode == 0, out.stderr


def test_init_writes_one_private_key_per_role_dir_mode_0600(tmp_path: Path, cli: Any) -> None:
    """Every key and config is 0600; a role dir holds its own key and no other (the CA key
    stays in ca/); every certificate is signed by the CA."""
    root = tmp_path / "d"
    _init(cli, root)
    keys = {p: p.read_bytes() for p in root.rglob("*.key")}
    assert {str(p.relative_to(root)) for p in keys} == {
        "ca/ca.key", "coordinator/coordinator.key", "workers/w1/w1.key", "workers/w2/w2.key",
        "robot-workers/k1/k1.key", "operators/op/op.key"}
    for path in [*keys, *root.rglob("zenoh.json5")]:
        assert stat.S_IMODE(path.stat().st_mode) == 0o600, path
    ca = x509.load_pem_x509_certificate((root / "ca/ca.pem").read_bytes())
    for d in ROLE_DIRS:
        mine = root / d
        others = [k for p, k in keys.items() if p.parent != mine]
        for f in mine.iterdir():
            data = f.read_bytes()
            assert not any(k.strip() in data for k in others), f"{f} holds another's key"
            if f.suffix == ".json5":  # the embedded key is base64 of the PEM
                assert not any(_b64_in(k, data) for k in others), f
        cert = x509.load_pem_x509_certificate((mine / f"{mine.name}.pem").read_bytes())
        cert.verify_directly_issued_by(ca)


def _b64_in(key: bytes, data: bytes) -> bool:
    import base64

    return base64.b64encode(key) in data


def test_configs_are_tls_only_mutual_and_name_every_identity(tmp_path: Path, cli: Any) -> None:
    """Coordinator: a router on tls/, mTLS, TLS/QUIC only, deny by default, each identity's
    certificate name under its role. Others: peers dialing tls/HOST:7447 for each host."""
    root = tmp_path / "d"
    _init(cli, root)
    coord = json.loads((root / "coordinator/zenoh.json5").read_text())
    assert coord["mode"] == "router" and coord["listen"]["endpoints"] == ["tls/0.0.0.0:7447"]
    link = coord["transport"]["link"]
    assert link["protocols"] == ["tls", "quic"] and link["tls"]["enable_mtls"] is True
    acl = coord["access_control"]
    assert acl["enabled"] and acl["default_permission"] == "deny"
    subjects = {s["id"]: s["cert_common_names"] for s in acl["subjects"]}
    names = ["worker.w1", "worker.w2", "robot-worker.k1", "operator.op"]
    assert subjects == {cn: [cn] for cn in names}  # one subject per certificate
    grants = {p["subjects"][0]: set(p["rules"]) for p in acl["policies"]}
    rules = {r["id"]: r for r in acl["rules"]}
    for cn in names:  # what each may send names it, and only it: workers ask no status
        own = [rules[r] for r in grants[cn] if "ingress" in rules[r]["flows"]
               and rules[r]["messages"] != ["declare_subscriber"]]
        assert {k for r in own for k in r["key_exprs"]} == ({
            f"ens3/*/lease/{cn}", f"ens3/*/submit/{cn}", f"ens3/workers/{cn}/*",
            "ens3/*/manifest/*"}  # manifests: content-addressed, the same for every worker
            if cn.startswith(("worker.", "robot-worker.")) else {
            f"ens3/*/status/{cn}", f"ens3/*/control/{cn}"})
    assert not any(("lease" in k or "manifest" in k)  # operators lease nothing
                   for r in grants["operator.op"]
                   for k in rules[r]["key_exprs"] if "ingress" in rules[r]["flows"])
    assert not any("declare_queryable" in r["messages"] and "ingress" in r["flows"]
                   for r in acl["rules"])  # nobody remote may serve a run
    worker = json.loads((root / "workers/w1/zenoh.json5").read_text())
    assert worker["connect"]["endpoints"] == ["tls/coord.lab:7447", "tls/198.18.0.1:7447"]
    assert worker["listen"]["endpoints"] == [] and worker["transport"]["link"]["tls"][
        "enable_mtls"] is True
    cert = x509.load_pem_x509_certificate((root / "coordinator/coordinator.pem").read_bytes())
    san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert san.get_values_for_type(x509.DNSName) == ["coord.lab"]
    assert [str(a) for a in san.get_values_for_type(x509.IPAddress)] == ["198.18.0.1"]


def test_add_worker_and_revoke_rewrite_the_access_control(tmp_path: Path, cli: Any) -> None:
    """add-worker names the new certificate in the coordinator's ACL; revoke removes it and
    its directory, and the name cannot be issued again (its old certificate would pass)."""
    root = tmp_path / "d"
    _init(cli, root)

    def workers() -> list[str]:
        acl = json.loads((root / "coordinator/zenoh.json5").read_text())["access_control"]
        return sorted(n for s in acl["subjects"] for n in s["cert_common_names"]
                      if n.startswith("worker."))

    assert cli("deploy", "add-worker", str(root), "w3").returncode == 0
    assert workers() == ["worker.w1", "worker.w2", "worker.w3"]
    assert (root / "workers/w3/w3.key").exists()
    assert cli("deploy", "revoke", str(root), "w3").returncode == 0
    assert workers() == ["worker.w1", "worker.w2"] and not (root / "workers/w3").exists()
    again = cli("deploy", "add-worker", str(root), "w3")
    assert again.returncode == 2 and "was revoked" in again.stderr
    for bad, reason in ((["add-worker", str(root), "a b"], "a name is"),
                        (["revoke", str(root), "nobody"], "no identity"),
                        (["init", str(root), "--coordinator", "x"], "already a deployment"),
                        (["add-worker", str(tmp_path / "none"), "w"], "not a deployment")):
        out = cli("deploy", *bad)
        assert out.returncode == 2 and reason in out.stderr and out.stderr.count("\n") == 1


def test_credential_directories_are_0700_whatever_the_umask(tmp_path: Path) -> None:
    """Under ``umask 000`` every directory `deploy init` makes is still 0700."""
    import os

    from ens3.deployment.plan import init

    old = os.umask(0)
    try:
        init(tmp_path / "d", ["198.18.0.1"], workers=["w1"], operators=["op"])
    finally:
        os.umask(old)
    dirs = [p for p in (tmp_path / "d").rglob("*") if p.is_dir()] + [tmp_path / "d"]
    assert len(dirs) >= 7
    assert {stat.S_IMODE(p.stat().st_mode) for p in dirs} == {0o700}
