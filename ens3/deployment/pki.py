"""A small PKI for one ens3 deployment, made with the ``cryptography`` package (no openssl).

One CA signs a server certificate for the coordinator (its zenoh router: every host name or
address workers will dial is a subjectAltName) and one client certificate per identity (a
worker, a robot-worker, an operator), whose common name ``ROLE.NAME`` is what the
coordinator's access control matches. Keys are ECDSA P-256; a private key is only ever
written with mode 0600, and only into the directory of the identity it belongs to.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from ens3.common.errors import Ens3Error

CA_YEARS = 10
CERT_DAYS = 825  # identities are renewed by adding them again


@dataclass(frozen=True)
class Issued:
    """A certificate and its private key, PEM-encoded."""

    cert_pem: bytes
    key_pem: bytes


def new_key() -> ec.EllipticCurvePrivateKey:
    return ec.generate_private_key(ec.SECP256R1())


def key_pem(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())


def _name(cn: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "ens3"),
                      x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def make_ca(cn: str = "ens3 deployment CA") -> Issued:
    """A self-signed CA that may sign end-entity certificates only (path length 0)."""
    key = new_key()
    now = dt.datetime.now(dt.UTC)
    cert = (
        x509.CertificateBuilder()
        .subject_name(_name(cn)).issuer_name(_name(cn))
        .public_key(key.public_key()).serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(now + dt.timedelta(days=365 * CA_YEARS))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                     content_commitment=False, key_encipherment=False,
                                     data_encipherment=False, key_agreement=False,
                                     encipher_only=False, decipher_only=False), critical=True)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()),
                       critical=False)
        .sign(key, hashes.SHA256())
    )
    return Issued(cert.public_bytes(serialization.Encoding.PEM), key_pem(key))


def issue(ca: Issued, cn: str, hosts: list[str] | None = None) -> Issued:
    """A certificate for ``cn`` signed by ``ca``. With ``hosts`` it is a server certificate
    (subjectAltName = those names and addresses; usable as a client too); without, a client
    certificate for mutual TLS."""
    ca_cert = x509.load_pem_x509_certificate(ca.cert_pem)
    ca_key = serialization.load_pem_private_key(ca.key_pem, None)
    if not isinstance(ca_key, ec.EllipticCurvePrivateKey):
        raise Ens3Error("the deployment CA key is not an EC key")
    key = new_key()
    now = dt.datetime.now(dt.UTC)
    usages = [ExtendedKeyUsageOID.CLIENT_AUTH]
    builder = (
        x509.CertificateBuilder()
        .subject_name(_name(cn)).issuer_name(ca_cert.subject)
        .public_key(key.public_key()).serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(now + dt.timedelta(days=CERT_DAYS))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()),
                       critical=False)
    )
    if hosts:
        usages.insert(0, ExtendedKeyUsageOID.SERVER_AUTH)
        builder = builder.add_extension(x509.SubjectAlternativeName(
            [_alt_name(h) for h in hosts]), critical=False)
    cert = (builder.add_extension(x509.ExtendedKeyUsage(usages), critical=False)
            .sign(ca_key, hashes.SHA256()))
    return Issued(cert.public_bytes(serialization.Encoding.PEM), key_pem(key))


def _alt_name(host: str) -> x509.GeneralName:
    try:
        return x509.IPAddress(ipaddress.ip_address(host))
    except ValueError:
        return x509.DNSName(host)


def common_name(cert_pem: bytes) -> str:
    cert = x509.load_pem_x509_certificate(cert_pem)
    return str(cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value)


def config_identity(config: Any) -> str | None:
    """The common name of the client certificate a zenoh config connects with (inline, as
    ``ens3 deploy`` writes it, or as a file), None without one. That name is the identity the
    coordinator's access control lets this peer use (``ens3.common.keys``)."""
    import base64
    import json

    def get(key: str) -> Any:
        try:
            return json.loads(config.get_json(f"transport/link/tls/{key}"))
        except Exception:  # an absent key: zenoh says so in its own way
            return None

    pem: bytes | None = None
    if inline := get("connect_certificate_base64"):
        pem = base64.b64decode(inline)
    elif path := get("connect_certificate"):
        try:
            pem = Path(path).read_bytes()
        except OSError as exc:
            raise Ens3Error(f"{path}: cannot read the client certificate: {exc}") from None
    if not pem:
        return None
    try:
        return common_name(pem)
    except (ValueError, IndexError):
        raise Ens3Error("the zenoh config's client certificate is not a PEM certificate "
                        "with a common name") from None


def write_public(path: Path, data: bytes) -> None:
    """A certificate or inventory (no secret), in a credential directory made 0700."""
    from ens3.deployment.secrets import private_dirs

    private_dirs(path.parent)
    path.write_bytes(data)
    os.chmod(path, 0o644)
