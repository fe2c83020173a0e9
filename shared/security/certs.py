"""A certificate authority and one certificate per identity, made with ``cryptography``.

Every identity (a robot id, an operator or observer name, the router) gets an
ECDSA P-256 key and a certificate whose subject common name (CN) is the
identity: the router's access control matches that CN (``cert_common_names``).

Only the router's certificate is a TLS *server* certificate (extended key
usage serverAuth, subjectAltName = ``localhost``, 127.0.0.1, ::1 and the
host it is reached at: rustls, zenoh's TLS, checks the name there, never in
the CN). Every other identity gets a *client* certificate (clientAuth only,
no subjectAltName), so an operator's certificate cannot pose as the router.

Pure builders (``make_ca``, ``make_leaf``) and small writers: a private key is
written with mode 0600 from its creation (``os.open`` with the mode, never
chmod after the fact) and never over an existing file unless asked.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

CA_COMMON_NAME = "stairpilot-ca"
ORGANIZATION = "stairpilot"
DEFAULT_VALID_DAYS = 730  # leaf certificates; re-run `keys init --force` before they expire
CA_VALID_DAYS_EXTRA = 365  # the CA outlives its leaves by a year
# Certificates are valid from an hour ago: a robot computer whose clock is a few
# minutes behind must still accept a certificate made just now.
BACKDATE = dt.timedelta(hours=1)
LOOPBACK_NAMES = ("localhost",)
LOOPBACK_IPS = ("127.0.0.1", "::1")
PRIVATE_KEY_MODE = 0o600
CERTIFICATE_MODE = 0o644


@dataclass(frozen=True)
class Credential:
    """A private key and the certificate that goes with it."""

    key: ec.EllipticCurvePrivateKey
    certificate: x509.Certificate

    @property
    def common_name(self) -> str:
        return common_name_of(self.certificate)


def new_key() -> ec.EllipticCurvePrivateKey:
    return ec.generate_private_key(ec.SECP256R1())


def _name(common_name: str) -> x509.Name:
    return x509.Name([
        x509.NameAttribute(NameOID.ORGANIZATION_NAME, ORGANIZATION),
        x509.NameAttribute(NameOID.COMMON_NAME, common_name),
    ])


def common_name_of(certificate: x509.Certificate) -> str:
    return certificate.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value


def make_ca(*, valid_days: int = DEFAULT_VALID_DAYS, now: dt.datetime | None = None,
            common_name: str = CA_COMMON_NAME) -> Credential:
    """A self-signed CA that may sign leaf certificates only (path length 0)."""
    now = now or dt.datetime.now(dt.timezone.utc)
    key = new_key()
    name = _name(common_name)
    public = key.public_key()
    cert = (
        x509.CertificateBuilder()
        .subject_name(name)
        .issuer_name(name)
        .public_key(public)
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - BACKDATE)
        .not_valid_after(now + dt.timedelta(days=valid_days + CA_VALID_DAYS_EXTRA))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(x509.KeyUsage(
            digital_signature=True, content_commitment=False, key_encipherment=False,
            data_encipherment=False, key_agreement=False, key_cert_sign=True, crl_sign=True,
            encipher_only=False, decipher_only=False), critical=True)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(public), critical=False)
        .sign(key, hashes.SHA256())
    )
    return Credential(key, cert)


def _alt_name(host: str) -> x509.GeneralName:
    try:
        return x509.IPAddress(ipaddress.ip_address(host))
    except ValueError:
        return x509.DNSName(host)


def make_leaf(ca: Credential, common_name: str, *, server: bool = False, hosts: tuple[str, ...] = (),
              valid_days: int = DEFAULT_VALID_DAYS, now: dt.datetime | None = None) -> Credential:
    """A certificate for ``common_name`` signed by ``ca``.

    ``server``: a TLS server (and client) certificate whose subjectAltName is
    ``localhost``, 127.0.0.1, ::1 and ``hosts`` (IP addresses or DNS names: the
    router's address); otherwise a client-only certificate with no
    subjectAltName.
    """
    now = now or dt.datetime.now(dt.timezone.utc)
    key = new_key()
    public = key.public_key()
    builder = (
        x509.CertificateBuilder()
        .subject_name(_name(common_name))
        .issuer_name(ca.certificate.subject)
        .public_key(public)
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - BACKDATE)
        .not_valid_after(now + dt.timedelta(days=valid_days))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(x509.KeyUsage(
            digital_signature=True, content_commitment=False, key_encipherment=False,
            data_encipherment=False, key_agreement=False, key_cert_sign=False, crl_sign=False,
            encipher_only=False, decipher_only=False), critical=True)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(public), critical=False)
        .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca.key.public_key()), critical=False)
    )
    if server:
        names: list[str] = []
        for host in (*LOOPBACK_NAMES, *LOOPBACK_IPS, *hosts):
            if host not in names:
                names.append(host)
        builder = builder.add_extension(x509.ExtendedKeyUsage(
            [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
        builder = builder.add_extension(x509.SubjectAlternativeName([_alt_name(h) for h in names]), critical=False)
    else:
        builder = builder.add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
    return Credential(key, builder.sign(ca.key, hashes.SHA256()))


# ---------------------------------------------------------------- files


def certificate_pem(certificate: x509.Certificate) -> bytes:
    return certificate.public_bytes(serialization.Encoding.PEM)


def private_key_pem(key: ec.EllipticCurvePrivateKey) -> bytes:
    """PKCS#8 PEM, unencrypted (zenoh reads it unattended at start)."""
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())


def write_file(path: Path, data: bytes, *, mode: int, overwrite: bool) -> None:
    """Write ``data`` to ``path`` created with ``mode`` (never readable by others on the way).

    An existing file is replaced only when ``overwrite``; it is removed first so
    the new file gets ``mode`` whatever the old one had.
    """
    if overwrite and (path.exists() or path.is_symlink()):
        path.unlink()
    # O_EXCL: never follow a symlink or write into a file someone else made
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, mode)
    with os.fdopen(fd, "wb") as f:
        os.fchmod(f.fileno(), mode)  # the umask narrows the mode at creation; say exactly what we mean
        f.write(data)


def write_credential(credential: Credential, cert_path: Path, key_path: Path, *, overwrite: bool) -> None:
    write_file(key_path, private_key_pem(credential.key), mode=PRIVATE_KEY_MODE, overwrite=overwrite)
    write_file(cert_path, certificate_pem(credential.certificate), mode=CERTIFICATE_MODE, overwrite=overwrite)


def load_certificate(path: Path) -> x509.Certificate:
    return x509.load_pem_x509_certificate(Path(path).read_bytes())
