"""``testbed certs``: a private CA and one certificate per process identity.

Each process of a locked-down deployment proves who it is with its own
certificate (mutual TLS); the common name is the identity that the router's
access control matches (``controller``, ``plant``, ``robot_1``, ...). Every
certificate may serve and connect (serverAuth + clientAuth), carries the
host addresses it may listen on as subject alternative names, and is signed
by one CA made here. Keys are EC P-256; private keys are written 0600.

Layout of the output directory::

    ca.pem  ca.key                 the CA (keep ca.key off the robots)
    <identity>.pem <identity>.key  one pair per identity
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from testbed.config import ConfigError
from testbed.keys import _check

VALID_DAYS = 365


def _name(cn: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "testbed"),
                      x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def _write_key(path: Path, key: ec.EllipticCurvePrivateKey) -> None:
    pem = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                            serialization.NoEncryption())
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(pem)


def _load_ca(out: Path) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    key = serialization.load_pem_private_key((out / "ca.key").read_bytes(), None)
    cert = x509.load_pem_x509_certificate((out / "ca.pem").read_bytes())
    assert isinstance(key, ec.EllipticCurvePrivateKey)
    return key, cert


def _make_ca(out: Path, now: dt.datetime) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    key = ec.generate_private_key(ec.SECP256R1())
    name = _name("testbed CA")
    cert = (x509.CertificateBuilder().subject_name(name).issuer_name(name)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - dt.timedelta(minutes=5))
            .not_valid_after(now + dt.timedelta(days=VALID_DAYS))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                         content_commitment=False, key_encipherment=False,
                                         data_encipherment=False, key_agreement=False,
                                         encipher_only=False, decipher_only=False), critical=True)
            .sign(key, hashes.SHA256()))
    _write_key(out / "ca.key", key)
    (out / "ca.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    return key, cert


def _san(names: list[str]) -> x509.SubjectAlternativeName:
    entries: list[x509.GeneralName] = []
    for n in names:
        try:
            entries.append(x509.IPAddress(ipaddress.ip_address(n)))
        except ValueError:
            entries.append(x509.DNSName(n))
    return x509.SubjectAlternativeName(entries)


def make_certs(out_dir: str | Path, identities: dict[str, list[str]]) -> list[Path]:
    """Write (or reuse) the CA and a key + certificate for each identity.

    ``identities`` maps an identity (the certificate's common name) to the
    addresses or DNS names it may serve on. An existing CA in ``out_dir`` is
    reused so certificates can be added later; identity files are replaced.
    Returns the certificate paths written.
    """
    for ident in identities:
        try:
            _check(ident, "identity")
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    now = dt.datetime.now(dt.UTC)
    ca_key, ca = _load_ca(out) if (out / "ca.key").exists() else _make_ca(out, now)
    written = []
    for ident, addresses in identities.items():
        key = ec.generate_private_key(ec.SECP256R1())
        cert = (x509.CertificateBuilder().subject_name(_name(ident)).issuer_name(ca.subject)
                .public_key(key.public_key()).serial_number(x509.random_serial_number())
                .not_valid_before(now - dt.timedelta(minutes=5))
                .not_valid_after(now + dt.timedelta(days=VALID_DAYS))
                .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
                .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                      ExtendedKeyUsageOID.CLIENT_AUTH]),
                               critical=False)
                .add_extension(_san(sorted({ident, "localhost", "127.0.0.1", *addresses})),
                               critical=False)
                .sign(ca_key, hashes.SHA256()))
        _write_key(out / f"{ident}.key", key)
        path = out / f"{ident}.pem"
        path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
        written.append(path)
    return written


def common_name(cert_path: str | Path) -> str:
    cert = x509.load_pem_x509_certificate(Path(cert_path).read_bytes())
    return str(cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value)
