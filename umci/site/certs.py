"""A site's certificate authority and its processes' certificates (``umci certs``).

Zenoh's mutual TLS identifies a client by its certificate's common name, and the
router's access-control list (:mod:`umci.site.access`) grants rights by that name. So
the name says both who and what: ``<name>.<role>``, e.g. ``relay.node`` for the node
``relay``, ``relay.link`` for its link plugins (and modem emulators), ``console.console``
for a console, ``recorder.observer`` for a recorder. Node and link names are scenario
names (``a-z``, ``0-9``, ``_``, ``-``), which never hold a dot, so the role can always be
told from the name. Every certificate is signed by the site's CA; a process and the
router trust that CA alone.

Layout of a site directory (what :func:`init_ca` and :func:`issue` write)::

    ca.pem  ca-key.pem                 the site's CA (keep ca-key.pem off the vessel's
                                       computers once every certificate is issued)
    router.pem  router-key.pem         the router's own certificate (SAN: localhost,
                                       127.0.0.1, and any hosts given to init_ca)
    <role>-<name>.pem  <role>-<name>-key.pem   one per process identity

Keys are ECDSA P-256 (what rustls, under Zenoh, accepts for TLS 1.3), written with
mode 0600 before a byte of them is; certificates are public (0644).
"""

from __future__ import annotations

import datetime
import ipaddress
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from umci.errors import UmciError
from umci.keys import check_name
from umci.site.roles import Role, common_name

#: How long a certificate is valid: a season of field work and more; reissue yearly.
VALIDITY_DAYS = 400
#: The CA outlives the certificates it signs.
CA_VALIDITY_DAYS = 3650
#: The names the router's certificate always answers to (a process on its computer).
LOCAL_HOSTS = ("localhost", "127.0.0.1")

CA_CERT = "ca.pem"
CA_KEY = "ca-key.pem"


@dataclass(frozen=True)
class Issued:
    """Where one certificate and its key are."""

    role: Role
    name: str
    certificate: Path
    key: Path

    @property
    def common_name(self) -> str:
        """The identity the router's access control sees."""
        return common_name(self.role, self.name)


def paths(directory: Path, role: Role, name: str) -> Issued:
    """Where :func:`issue` writes the certificate of ``name`` in ``role``."""
    stem = "router" if role is Role.ROUTER else f"{Role(role).value}-{name}"
    return Issued(Role(role), name, directory / f"{stem}.pem", directory / f"{stem}-key.pem")


def ca_paths(directory: Path) -> tuple[Path, Path]:
    """The CA's certificate and key in ``directory``."""
    return directory / CA_CERT, directory / CA_KEY


def init_ca(
    directory: Path, *, site: str = "umci", hosts: Sequence[str] = (), force: bool = False
) -> Issued:
    """Create the site's CA in ``directory`` and the router's certificate; return the latter.

    ``hosts``: the names and addresses other computers reach the router by (its
    certificate answers to them and to :data:`LOCAL_HOSTS`). Refuses to overwrite a CA
    unless ``force``: every certificate it signed would stop being trusted.
    """
    cert_path, key_path = ca_paths(directory)
    if cert_path.exists() and not force:
        raise UmciError(f"{directory} already holds a CA ({cert_path.name}); --force replaces it")
    directory.mkdir(parents=True, exist_ok=True)
    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, f"{site} site CA")])
    now = _now()
    cert = (
        x509.CertificateBuilder()
        .subject_name(name)
        .issuer_name(name)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=CA_VALIDITY_DAYS))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                key_cert_sign=True,
                crl_sign=True,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .sign(key, hashes.SHA256())
    )
    _write_key(key_path, key)
    _write_cert(cert_path, cert)
    return issue(directory, Role.ROUTER, "router", hosts=hosts, force=True)


def issue(
    directory: Path,
    role: Role,
    name: str,
    *,
    hosts: Sequence[str] = (),
    force: bool = False,
) -> Issued:
    """Issue ``name`` a certificate for ``role``, signed by the CA in ``directory``.

    ``name`` is a scenario-style name (a node's name for node and link certificates).
    ``hosts`` only matters for the router's certificate (see :func:`init_ca`). Refuses to
    overwrite an existing certificate unless ``force``.
    """
    role = Role(role)
    try:
        check_name(name, f"{role.value} name")
    except ValueError as exc:
        raise UmciError(str(exc)) from None
    ca_cert, ca_key = _load_ca(directory)
    issued = paths(directory, role, name)
    if issued.certificate.exists() and not force:
        raise UmciError(
            f"{issued.certificate} exists already; --force replaces it (the old one stays "
            "valid until it expires: the CA keeps no revocation list)"
        )
    key = ec.generate_private_key(ec.SECP256R1())
    now = _now()
    usage = [ExtendedKeyUsageOID.CLIENT_AUTH]
    builder = (
        x509.CertificateBuilder()
        .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name(role, name))]))
        .issuer_name(ca_cert.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=VALIDITY_DAYS))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()),
            critical=False,
        )
    )
    if role is Role.ROUTER:
        # The router also dials other routers (joined sites), hence client auth too.
        usage.insert(0, ExtendedKeyUsageOID.SERVER_AUTH)
        builder = builder.add_extension(
            x509.SubjectAlternativeName([_general_name(h) for h in (*LOCAL_HOSTS, *hosts)]),
            critical=False,
        )
    cert = builder.add_extension(x509.ExtendedKeyUsage(usage), critical=False).sign(
        ca_key, hashes.SHA256()
    )
    _write_key(issued.key, key)
    _write_cert(issued.certificate, cert)
    return issued


def issued_identities(directory: Path) -> list[tuple[Role, str]]:
    """The (role, name) of every process certificate in ``directory`` (not the router's),
    read from the certificates' common names: what the router's ACL is built for."""
    found = []
    for path in sorted(directory.glob("*.pem")):
        if path.name.endswith("-key.pem") or path.name in (CA_CERT, "router.pem"):
            continue
        try:
            cert = x509.load_pem_x509_certificate(path.read_bytes())
        except ValueError:
            continue  # not a certificate of ours
        cns = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
        name, _, role = str(cns[0].value).rpartition(".") if cns else ("", "", "")
        if name and role in Role._value2member_map_:
            found.append((Role(role), name))
    return found


def _load_ca(directory: Path) -> tuple[x509.Certificate, ec.EllipticCurvePrivateKey]:
    cert_path, key_path = ca_paths(directory)
    if not cert_path.exists() or not key_path.exists():
        raise UmciError(f"{directory} has no CA yet (no {CA_CERT}): run 'umci certs init' first")
    cert = x509.load_pem_x509_certificate(cert_path.read_bytes())
    key = serialization.load_pem_private_key(key_path.read_bytes(), password=None)
    if not isinstance(key, ec.EllipticCurvePrivateKey):
        raise UmciError(f"{key_path}: not the EC key umci certs init writes")
    return cert, key


def _general_name(host: str) -> x509.GeneralName:
    try:
        return x509.IPAddress(ipaddress.ip_address(host))
    except ValueError:
        return x509.DNSName(host)


def _now() -> datetime.datetime:
    return datetime.datetime.now(datetime.timezone.utc)


def _write_key(path: Path, key: ec.EllipticCurvePrivateKey) -> None:
    """Write ``key`` (PKCS#8 PEM) readable by its owner only, from the first byte."""
    data = key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )
    path.unlink(missing_ok=True)  # a new file, so that the mode below is the one it gets
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "wb") as out:
        out.write(data)


def _write_cert(path: Path, cert: x509.Certificate) -> None:
    path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    path.chmod(0o644)
