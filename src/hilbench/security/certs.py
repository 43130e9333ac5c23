"""The lab's certificates: one CA, one certificate per role (`hilbench certs DIR`).

The role is the certificate's common name (`hilbench-runner`, `hilbench-node-plant`, ...);
the Zenoh access control of every peer keys its rules on it (`hilbench.security.zenoh_tls`).
Private keys are written with mode 0600 and never printed.
"""

from __future__ import annotations

import datetime as dt
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from hilbench.security import DEFAULT_DAYS

# The names live in roles.py (a run without --tls needs them, not cryptography); kept
# importable from here.
from hilbench.security.roles import CA_CERT as CA_CERT
from hilbench.security.roles import CA_KEY as CA_KEY
from hilbench.security.roles import OBSERVER_ROLE as OBSERVER_ROLE
from hilbench.security.roles import ROLE_PREFIX as ROLE_PREFIX
from hilbench.security.roles import RUNNER_ROLE as RUNNER_ROLE
from hilbench.security.roles import cert_file as cert_file
from hilbench.security.roles import key_file as key_file
from hilbench.security.roles import node_role as node_role

CA_DAYS = 3650


@dataclass(frozen=True)
class Authority:
    """The lab CA's certificate and key, loaded or freshly made."""

    cert: x509.Certificate
    key: ec.EllipticCurvePrivateKey


def _name(cn: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "hilbench lab"),
                      x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def _write_key(path: Path, key: ec.EllipticCurvePrivateKey) -> None:
    data = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())
    # Created 0600 from the start: never a moment where another user could read it.
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.chmod(path, 0o600)


def _write_cert(path: Path, cert: x509.Certificate) -> None:
    path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))


def make_authority(directory: Path, days: int = CA_DAYS) -> Authority:
    """Make a new lab CA in `directory` (ca.pem, ca.key)."""
    key = ec.generate_private_key(ec.SECP256R1())
    now = dt.datetime.now(dt.UTC)
    name = _name("hilbench lab CA")
    cert = (x509.CertificateBuilder().subject_name(name).issuer_name(name)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - dt.timedelta(minutes=5))
            .not_valid_after(now + dt.timedelta(days=days))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True,
                                         crl_sign=True, content_commitment=False,
                                         key_encipherment=False, data_encipherment=False,
                                         key_agreement=False, encipher_only=False,
                                         decipher_only=False), critical=True)
            .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()),
                           critical=False)
            .sign(key, hashes.SHA256()))
    directory.mkdir(parents=True, exist_ok=True)
    _write_key(directory / CA_KEY, key)
    _write_cert(directory / CA_CERT, cert)
    return Authority(cert, key)


def load_authority(directory: Path) -> Authority:
    """The CA already in `directory`."""
    cert = x509.load_pem_x509_certificate((directory / CA_CERT).read_bytes())
    key = serialization.load_pem_private_key((directory / CA_KEY).read_bytes(), password=None)
    if not isinstance(key, ec.EllipticCurvePrivateKey):
        raise ValueError(f"{directory / CA_KEY}: not an EC key made by `hilbench certs`")
    return Authority(cert, key)


def issue(authority: Authority, directory: Path, role: str, hosts: Iterable[str] = (),
          days: int = DEFAULT_DAYS, not_before: dt.datetime | None = None,
          not_after: dt.datetime | None = None) -> Path:
    """Issue `role`'s certificate and key into `directory`; returns the certificate's path.

    `hosts` (DNS names or IP addresses) become subject alternative names; `localhost` is
    always one, since rustls will not accept a certificate without any.
    """
    import ipaddress

    key = ec.generate_private_key(ec.SECP256R1())
    now = dt.datetime.now(dt.UTC)
    start = not_before or now - dt.timedelta(minutes=5)
    end = not_after or now + dt.timedelta(days=days)
    alt: list[x509.GeneralName] = [x509.DNSName("localhost")]
    for h in hosts:
        try:
            alt.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            alt.append(x509.DNSName(h))
    cert = (x509.CertificateBuilder().subject_name(_name(role))
            .issuer_name(authority.cert.subject).public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(start).not_valid_after(end)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.SubjectAlternativeName(alt), critical=False)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                  ExtendedKeyUsageOID.CLIENT_AUTH]),
                           critical=False)
            .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(
                authority.key.public_key()), critical=False)
            .sign(authority.key, hashes.SHA256()))
    directory.mkdir(parents=True, exist_ok=True)
    _write_key(key_file(directory, role), key)
    _write_cert(cert_file(directory, role), cert)
    return cert_file(directory, role)
