"""DDS Security for the lab-network mode: keystore, enclaves, and the start-up checks.

``srm security create-keystore DIR`` and ``srm security create-enclave DIR NAME`` build the
keystore layout ROS 2's ``sros2`` builds (which is not on PyPI), with the ``cryptography``
package:

* ``public/identity_ca.cert.pem``, ``public/permissions_ca.cert.pem`` and their keys in
  ``private/`` (two CAs, EC P-256, self-signed);
* ``enclaves/governance.xml`` and ``governance.p7s`` (S/MIME, signed by the permissions CA):
  the domain, no unauthenticated participants, discovery, liveliness and data encrypted;
* per enclave ``enclaves/<NAME>/``: ``key.pem``, ``cert.pem`` (CN=NAME, signed by the
  identity CA), ``permissions.xml`` and ``permissions.p7s`` (signed by the permissions CA),
  and copies of the two CA certificates and the governance, as rmw reads them.

Permissions are per role (:data:`ROLES`): only the acquisition / replay role may publish
the stand topics; a ``viewer`` enclave may only subscribe.

``--security DIR`` (``SRM_SECURITY``) sets ``ROS_SECURITY_KEYSTORE``,
``ROS_SECURITY_ENABLE=true`` and ``ROS_SECURITY_STRATEGY=Enforce``;
:func:`configure_security` first checks the enclave of the process
(``ROS_SECURITY_ENCLAVE_OVERRIDE``): files present, certificates valid today and issued by
the keystore's CAs, the key matching the certificate, the keystore made for this
``ROS_DOMAIN_ID``, the permissions covering every topic of the role; then that the Fast DDS
library in use has the security plugins. Any failure is one line naming the file: a graph
never runs silently without security. This module does not import rclpy.
"""

from __future__ import annotations

import datetime as dt
import fnmatch
import os
import re
import sys
from collections.abc import Mapping, MutableMapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

from srm_stand.errors import SecurityError

__all__ = [
    'ENCLAVE_FILES',
    'ROLES',
    'Role',
    'configure_security',
    'create_enclave',
    'create_keystore',
    'fastdds_has_security',
    'main',
    'node_enclave',
    'validate_enclave',
]

#: Files rmw_fastrtps reads from an enclave directory (rmw_dds_common get_security_files).
ENCLAVE_FILES = (
    'identity_ca.cert.pem',
    'cert.pem',
    'key.pem',
    'permissions_ca.cert.pem',
    'governance.p7s',
    'permissions.p7s',
)
DEFAULT_DAYS = 3650
#: Topics every node uses (ROS 2 internals): DDS names (rt/ topics, rq/ rr/ services).
_COMMON_PUB = ('ros_discovery_info', 'rt/rosout', 'rt/parameter_events', 'rq/*', 'rr/*')
_COMMON_SUB = ('ros_discovery_info', 'rt/parameter_events', 'rq/*', 'rr/*')


@dataclass(frozen=True)
class Role:
    """What an enclave may publish and subscribe to (ROS topic names or globs)."""

    description: str
    publish: tuple[str, ...]
    subscribe: tuple[str, ...]
    #: topics the node of this role actually uses: checked against the permissions at start-up
    uses_publish: tuple[str, ...] = ()
    uses_subscribe: tuple[str, ...] = ()


_STAND = ('/stand/*', '/clock')
ROLES: dict[str, Role] = {
    'acquisition': Role(
        'acquisition / replay: the only role that may publish the stand topics',
        _STAND,
        (),
        ('/stand/pressure/block', '/stand/pressure', '/stand/firing', '/clock'),
        (),
    ),
    'analysis': Role(
        'live analysis: reads the stand topics, publishes /analysis/* and /diagnostics',
        ('/analysis/*', '/diagnostics'),
        _STAND,
        ('/analysis/status', '/analysis/spectrum'),
        ('/stand/pressure/block',),
    ),
    'flight': Role(
        'trajectory: reads the stand and analysis topics, publishes /flight/*',
        ('/flight/*',),
        (*_STAND, '/analysis/*'),
        ('/flight/summary',),
        ('/stand/thrust/block',),
    ),
    'recorder': Role(
        'recorder: reads every topic, publishes none of the graph topics',
        (),
        ('*',),
        (),
        ('/stand/pressure/block',),
    ),
    'viewer': Role(
        'viewer (Foxglove bridge, a control-room screen): reads every topic, publishes none',
        (),
        ('*',),
        (),
        ('/stand/pressure/block',),
    ),
}
#: enclave of each launcher node (``/srm/<node>``) and its role
NODE_ROLES = {
    'replay': 'acquisition',
    'acquire': 'acquisition',
    'analysis': 'analysis',
    'flight': 'flight',
    'recorder': 'recorder',
    'foxglove': 'viewer',
    'discovery_server': 'viewer',
}


def node_enclave(node: str) -> str:
    """The enclave the launcher gives a node: ``/srm/<node>``."""
    return f'/srm/{node}'


def _dds_topics(ros_topics: Sequence[str]) -> list[str]:
    """ROS topic globs -> DDS topic expressions (``/stand/*`` -> ``rt/stand/*``)."""
    return ['*' if t == '*' else 'rt' + t for t in ros_topics]


# ---------------------------------------------------------------------------------------------
# creating a keystore
# ---------------------------------------------------------------------------------------------


def _crypto() -> object:
    try:
        import cryptography  # noqa: F401
    except ImportError:
        raise SecurityError(
            'the cryptography package is missing (pinned in requirements.lock; run tools/bootstrap.sh)'
        ) from None
    from cryptography import x509

    return x509


def _now() -> dt.datetime:
    return dt.datetime.now(dt.UTC).replace(microsecond=0)


def _new_key() -> object:
    from cryptography.hazmat.primitives.asymmetric import ec

    return ec.generate_private_key(ec.SECP256R1())


def _write_key(path: Path, key: object) -> None:
    from cryptography.hazmat.primitives import serialization

    data = key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,  # type: ignore[attr-defined]
        serialization.NoEncryption(),
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, 'wb') as fh:
        fh.write(data)


def _write_cert(path: Path, cert: object) -> None:
    from cryptography.hazmat.primitives import serialization

    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))  # type: ignore[attr-defined]


def _certificate(
    subject_cn: str,
    key: object,
    issuer: tuple[object, object] | None,
    days: int,
    not_before: dt.datetime | None = None,
) -> object:
    """A certificate for ``key``; ``issuer`` = (cert, key) or None for a self-signed CA."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.x509.oid import NameOID

    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, subject_cn)])
    start = not_before or _now() - dt.timedelta(minutes=5)
    builder = (
        x509.CertificateBuilder()
        .subject_name(name)
        .public_key(key.public_key())  # type: ignore[attr-defined]
        .serial_number(x509.random_serial_number())
        .not_valid_before(start)
        .not_valid_after(start + dt.timedelta(days=days))
    )
    if issuer is None:
        builder = builder.issuer_name(name).add_extension(
            x509.BasicConstraints(ca=True, path_length=1), critical=True
        )
        signer = key
    else:
        ca_cert, signer = issuer
        builder = builder.issuer_name(ca_cert.subject).add_extension(  # type: ignore[attr-defined]
            x509.BasicConstraints(ca=False, path_length=None), critical=True
        )
    return builder.sign(signer, hashes.SHA256())  # type: ignore[arg-type]


def _sign_smime(cert: object, key: object, data: bytes) -> bytes:
    """S/MIME (PKCS#7 detached, text) signature of ``data``, as sros2 writes the .p7s files."""
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.serialization import pkcs7

    builder = pkcs7.PKCS7SignatureBuilder().set_data(data).add_signer(cert, key, hashes.SHA256())  # type: ignore[arg-type]
    return builder.sign(
        serialization.Encoding.SMIME, [pkcs7.PKCS7Options.Text, pkcs7.PKCS7Options.DetachedSignature]
    )


def _load_cert(path: Path) -> object:
    from cryptography import x509

    try:
        return x509.load_pem_x509_certificate(path.read_bytes())
    except FileNotFoundError:
        raise SecurityError(f'{path}: missing') from None
    except ValueError as exc:
        raise SecurityError(f'{path}: not a PEM certificate ({exc})') from None


def _load_key(path: Path) -> object:
    from cryptography.hazmat.primitives import serialization

    try:
        return serialization.load_pem_private_key(path.read_bytes(), password=None)
    except FileNotFoundError:
        raise SecurityError(f'{path}: missing') from None
    except (ValueError, TypeError) as exc:
        raise SecurityError(f'{path}: not an unencrypted PEM private key ({exc})') from None


def _governance_xml(domain: int) -> str:
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains>
        <id>{domain}</id>
      </domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>SIGN</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
          <data_protection_kind>ENCRYPT</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
"""


def _permissions_xml(enclave: str, role: Role, domain: int, start: dt.datetime, end: dt.datetime) -> str:
    def topics(names: Sequence[str]) -> str:
        return ''.join(f'\n              <topic>{t}</topic>' for t in names)

    fmt = '%Y-%m-%dT%H:%M:%S'
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="{enclave}">
      <subject_name>CN={enclave}</subject_name>
      <validity>
        <not_before>{start.strftime(fmt)}</not_before>
        <not_after>{end.strftime(fmt)}</not_after>
      </validity>
      <allow_rule>
        <domains>
          <id>{domain}</id>
        </domains>
        <publish>
          <topics>{topics([*_COMMON_PUB, *_dds_topics(role.publish)])}
          </topics>
        </publish>
        <subscribe>
          <topics>{topics([*_COMMON_SUB, *_dds_topics(role.subscribe)])}
          </topics>
        </subscribe>
      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
"""


def create_keystore(root: Path, *, domain: int, days: int = DEFAULT_DAYS) -> Path:
    """Create the identity and permissions CAs and the signed governance in a new ``root``.

    Raises
    ------
    SecurityError
        ``root`` exists and is not empty, or the domain is outside 0..232.
    """
    _crypto()
    if not 0 <= domain <= 232:
        raise SecurityError(f'--domain {domain}: outside 0..232')
    if root.exists() and any(root.iterdir()):
        raise SecurityError(f'{root}: exists and is not empty (a keystore is created once)')
    for ca in ('identity_ca', 'permissions_ca'):
        key = _new_key()
        cert = _certificate(f'srm-stand {ca.replace("_", " ")}', key, None, days)
        _write_key(root / 'private' / f'{ca}.key.pem', key)
        _write_cert(root / 'public' / f'{ca}.cert.pem', cert)
    perm_cert = _load_cert(root / 'public' / 'permissions_ca.cert.pem')
    perm_key = _load_key(root / 'private' / 'permissions_ca.key.pem')
    gov = _governance_xml(domain).encode()
    (root / 'enclaves').mkdir(parents=True, exist_ok=True)
    (root / 'enclaves' / 'governance.xml').write_bytes(gov)
    (root / 'enclaves' / 'governance.p7s').write_bytes(_sign_smime(perm_cert, perm_key, gov))
    return root


_ENCLAVE_RE = re.compile(r'^(/[A-Za-z_][A-Za-z0-9_]*)+$')


def create_enclave(
    root: Path,
    name: str,
    *,
    role: str | None = None,
    days: int = DEFAULT_DAYS,
    not_before: dt.datetime | None = None,
) -> Path:
    """Create (or replace) enclave ``name`` (e.g. ``/srm/replay``) with the permissions of ``role``.

    The role defaults to :data:`NODE_ROLES` of the enclave's last name component.
    """
    _crypto()
    if not _ENCLAVE_RE.match(name):
        raise SecurityError(f'enclave {name!r}: expected an absolute name like /srm/replay')
    if role is None:
        role = NODE_ROLES.get(name.rsplit('/', 1)[-1])
        if role is None:
            raise SecurityError(f'enclave {name}: no default role; give --role ({", ".join(ROLES)})')
    if role not in ROLES:
        raise SecurityError(f'--role {role!r}: expected one of {", ".join(ROLES)}')
    gov_path = root / 'enclaves' / 'governance.xml'
    if not gov_path.is_file():
        raise SecurityError(
            f'{root}: not a keystore (no enclaves/governance.xml; srm security create-keystore)'
        )
    domain = _governance_domains(gov_path)[0]
    id_cert = _load_cert(root / 'public' / 'identity_ca.cert.pem')
    id_key = _load_key(root / 'private' / 'identity_ca.key.pem')
    perm_cert = _load_cert(root / 'public' / 'permissions_ca.cert.pem')
    perm_key = _load_key(root / 'private' / 'permissions_ca.key.pem')
    folder = root / 'enclaves' / name.lstrip('/')
    folder.mkdir(parents=True, exist_ok=True)
    key = _new_key()
    start = not_before or _now() - dt.timedelta(minutes=5)
    cert = _certificate(name, key, (id_cert, id_key), days, not_before=start)
    _write_key(folder / 'key.pem', key)
    _write_cert(folder / 'cert.pem', cert)
    perms = _permissions_xml(name, ROLES[role], domain, start, start + dt.timedelta(days=days)).encode()
    (folder / 'permissions.xml').write_bytes(perms)
    (folder / 'permissions.p7s').write_bytes(_sign_smime(perm_cert, perm_key, perms))
    for src, dst in (
        ('public/identity_ca.cert.pem', 'identity_ca.cert.pem'),
        ('public/permissions_ca.cert.pem', 'permissions_ca.cert.pem'),
        ('enclaves/governance.p7s', 'governance.p7s'),
    ):
        (folder / dst).write_bytes((root / src).read_bytes())
    return folder


# ---------------------------------------------------------------------------------------------
# checking an enclave at start-up
# ---------------------------------------------------------------------------------------------


def _xml(path: Path) -> ElementTree.Element:
    try:
        return ElementTree.parse(path).getroot()
    except FileNotFoundError:
        raise SecurityError(f'{path}: missing') from None
    except ElementTree.ParseError as exc:
        raise SecurityError(f'{path}: not valid XML ({exc})') from None


def _ids(node: ElementTree.Element) -> set[int]:
    out: set[int] = set()
    for dom in node.iter('domains'):
        for i in dom.iter('id'):
            out.add(int((i.text or '').strip()))
        for r in dom.iter('id_range'):
            lo, hi = int(r.findtext('min') or 0), int(r.findtext('max') or 232)
            out.update(range(lo, hi + 1))
    return out


def _governance_domains(path: Path) -> list[int]:
    ids = sorted(_ids(_xml(path)))
    if not ids:
        raise SecurityError(f'{path}: no domain')
    return ids


def _der(data: bytes, pos: int = 0) -> tuple[int, int, int]:
    """(tag, start of the value, end of the value) of the DER element at ``pos``."""
    tag = data[pos]
    length = data[pos + 1]
    pos += 2
    if length & 0x80:
        n = length & 0x7F
        length = int.from_bytes(data[pos:pos + n], 'big')
        pos += n
    return tag, pos, pos + length


def _der_children(data: bytes, start: int, end: int) -> list[tuple[int, int, int, int]]:
    """(tag, element start, value start, value end) of the elements in ``data[start:end]``."""
    out = []
    pos = start
    while pos < end:
        tag, vstart, vend = _der(data, pos)
        out.append((tag, pos, vstart, vend))
        pos = vend
    return out


_OID_MESSAGE_DIGEST = bytes.fromhex('2a864886f70d010904')  # 1.2.840.113549.1.9.4


def _smime_parts(p7s: Path) -> tuple[bytes, bytes]:
    """(signed bytes exactly as in the file, DER PKCS#7 signature) of an S/MIME multipart/signed."""
    import base64

    try:
        raw = p7s.read_bytes()
    except FileNotFoundError:
        raise SecurityError(f'{p7s}: missing') from None
    m = re.search(rb'boundary="([^"]+)"', raw)
    if m is None:
        raise SecurityError(f'{p7s}: not an S/MIME signed file')
    delim = b'--' + m.group(1)
    pieces = raw.split(delim)
    if len(pieces) < 4:
        raise SecurityError(f'{p7s}: not an S/MIME signed file (parts missing)')
    signed = pieces[1][2:-2] if pieces[1].startswith(b'\r\n') else pieces[1][1:-1]  # CRLF after/before delims
    sig_part = pieces[2]
    body = sig_part.split(b'\r\n\r\n', 1)[-1] if b'\r\n\r\n' in sig_part else sig_part.split(b'\n\n', 1)[-1]
    try:
        der = base64.b64decode(b''.join(body.split()), validate=True)
    except ValueError:
        raise SecurityError(f'{p7s}: the signature part is not base64') from None
    return signed, der


def _verify_smime(p7s: Path, ca_path: Path) -> bytes:
    """Verify the S/MIME signature of ``p7s`` against the CA certificate; returns the signed text.

    PKCS#7 SignedData (RFC 2315 / RFC 5652 sec. 5): the signer's messageDigest attribute must
    be the SHA-256 of the signed MIME part, and the signature over the DER SET of signed
    attributes must verify with the CA's public key (the signer is the permissions CA itself,
    as sros2 signs).
    """
    import hashlib

    from cryptography.exceptions import InvalidSignature
    from cryptography.hazmat.primitives import hashes
    from cryptography.hazmat.primitives.asymmetric import ec, padding, rsa

    signed, der = _smime_parts(p7s)
    ca = _load_cert(ca_path)
    bad = SecurityError(f'{p7s}: signature does not verify with {ca_path} (altered, or signed by another CA)')
    try:
        _, v0, v1 = _der(der)  # ContentInfo
        kids = _der_children(der, v0, v1)
        e0 = kids[1][2]  # [0] EXPLICIT content
        _, sd0, sd1 = _der(der, e0)  # SignedData
        sd = _der_children(der, sd0, sd1)
        signer_infos = sd[-1]
        infos = _der_children(der, signer_infos[2], signer_infos[3])
        si = _der_children(der, infos[0][2], infos[0][3])
        attrs = next(c for c in si if c[0] == 0xA0)
        signature = der[si[-1][2]:si[-1][3]]
        digest = None
        for _, _, a0, a1 in _der_children(der, attrs[2], attrs[3]):
            attr = _der_children(der, a0, a1)
            if der[attr[0][2]:attr[0][3]] == _OID_MESSAGE_DIGEST:
                values = _der_children(der, attr[1][2], attr[1][3])
                digest = der[values[0][2]:values[0][3]]
        attrs_der = b'\x31' + der[attrs[1] + 1:attrs[3]]  # [0] IMPLICIT -> SET OF, as signed
    except (IndexError, StopIteration, ValueError):
        raise SecurityError(f'{p7s}: the signature is not PKCS#7 SignedData') from None
    if digest != hashlib.sha256(signed).digest():
        raise bad
    key = ca.public_key()  # type: ignore[attr-defined]
    try:
        if isinstance(key, ec.EllipticCurvePublicKey):
            key.verify(signature, attrs_der, ec.ECDSA(hashes.SHA256()))
        elif isinstance(key, rsa.RSAPublicKey):
            key.verify(signature, attrs_der, padding.PKCS1v15(), hashes.SHA256())
        else:
            raise bad
    except InvalidSignature:
        raise bad from None
    text = signed.split(b'\r\n\r\n', 1)[-1]  # after the part's Content-Type header
    return text.replace(b'\r\n', b'\n')


def _check_cert(path: Path, ca_path: Path, now: dt.datetime) -> object:
    from cryptography.exceptions import InvalidSignature

    cert = _load_cert(path)
    ca = _load_cert(ca_path)
    if cert.not_valid_after_utc < now:  # type: ignore[attr-defined]
        raise SecurityError(
            f'{path}: certificate expired on {cert.not_valid_after_utc:%Y-%m-%d %H:%M} UTC '  # type: ignore[attr-defined]
            '(srm security create-enclave again)'
        )
    if cert.not_valid_before_utc > now:  # type: ignore[attr-defined]
        raise SecurityError(
            f'{path}: certificate not valid before {cert.not_valid_before_utc:%Y-%m-%d %H:%M} UTC'
        )  # type: ignore[attr-defined]
    try:
        cert.verify_directly_issued_by(ca)  # type: ignore[attr-defined]
    except (ValueError, TypeError, InvalidSignature):
        raise SecurityError(f'{path}: not issued by the CA in {ca_path}') from None
    return cert


def validate_enclave(
    keystore: Path, enclave: str, *, domain: int, role: str | None = None, now: dt.datetime | None = None
) -> Path:
    """Check one enclave of ``keystore`` for ``domain``; returns its directory.

    Raises
    ------
    SecurityError
        One line naming the file: missing, expired or foreign certificate, key that does not
        match, governance or permissions for another domain or expired, or a topic the role
        uses that the permissions do not allow.
    """
    _crypto()
    now = now or _now()
    if not keystore.is_dir():
        raise SecurityError(f'keystore {keystore}: not a directory (srm security create-keystore {keystore})')
    folder = keystore / 'enclaves' / enclave.lstrip('/')
    if not folder.is_dir():
        raise SecurityError(f'{folder}: no such enclave (srm security create-enclave {keystore} {enclave})')
    for name in ENCLAVE_FILES:
        if not (folder / name).is_file():
            raise SecurityError(f'{folder / name}: missing')
    cert = _check_cert(folder / 'cert.pem', folder / 'identity_ca.cert.pem', now)
    key = _load_key(folder / 'key.pem')
    from cryptography.hazmat.primitives import serialization

    pub = serialization.Encoding.PEM, serialization.PublicFormat.SubjectPublicKeyInfo
    if cert.public_key().public_bytes(*pub) != key.public_key().public_bytes(*pub):  # type: ignore[attr-defined]
        raise SecurityError(f'{folder / "key.pem"}: does not belong to {folder / "cert.pem"}')
    for name in ('governance', 'permissions'):
        # the signed copy is what DDS reads: its signature, then its content
        signed = _verify_smime(folder / f'{name}.p7s', folder / 'permissions_ca.cert.pem')
        try:
            root = ElementTree.fromstring(signed)
        except ElementTree.ParseError:
            raise SecurityError(f'{folder / f"{name}.p7s"}: the signed content is not XML') from None
        ids = _ids(root)
        if domain not in ids:
            where = folder / f'{name}.p7s'
            raise SecurityError(
                f'{where}: made for ROS domain {",".join(map(str, sorted(ids)))}, '
                f'not ROS_DOMAIN_ID={domain} (create the keystore with --domain {domain})'
            )
        if name == 'permissions':
            _check_permissions(folder / 'permissions.p7s', root, enclave, cert, role=role, now=now)
    return folder


def _check_permissions(
    path: Path, root: ElementTree.Element, enclave: str, cert: object, *, role: str | None, now: dt.datetime
) -> None:
    subject = cert.subject.rfc4514_string()  # type: ignore[attr-defined]
    grants = [g for g in root.iter('grant') if (g.findtext('subject_name') or '').strip() == subject]
    if not grants:
        raise SecurityError(f'{path}: no grant for {subject}')
    grant = grants[0]
    validity = grant.find('validity')
    if validity is not None:
        end = dt.datetime.fromisoformat((validity.findtext('not_after') or '').strip()).replace(tzinfo=dt.UTC)
        if end < now:
            raise SecurityError(f'{path}: grant {enclave} expired on {end:%Y-%m-%d %H:%M} UTC')
    if role is None:
        return
    spec = ROLES[role]
    rules = grant.findall('allow_rule')

    def allowed(kind: str, ros_topic: str) -> bool:
        dds = 'rt' + ros_topic
        return any(
            fnmatch.fnmatchcase(dds, (t.text or '').strip())
            for r in rules
            for section in r.findall(kind)
            for t in section.iter('topic')
        )

    for kind, topics in (('publish', spec.uses_publish), ('subscribe', spec.uses_subscribe)):
        for topic in topics:
            if not allowed(kind, topic):
                raise SecurityError(f'{path}: does not allow enclave {enclave} to {kind} {topic}')


def _fastdds_libraries() -> list[Path]:
    dirs = [Path(p) for p in os.environ.get('LD_LIBRARY_PATH', '').split(':') if p]
    dirs.append(Path(sys.prefix) / 'lib')
    out = []
    for d in dirs:
        out += sorted(d.glob('libfastrtps.so.*')) + sorted(d.glob('libfastdds.so.*'))
    return [p for p in out if p.is_file()]


def fastdds_has_security() -> tuple[bool, str]:
    """Whether the Fast DDS library this process loads has the DDS Security plugins.

    A build with ``-DSECURITY=ON`` contains the built-in plugin names (``builtin.PKI-DH``,
    ``builtin.Access-Permissions``, ``builtin.AES-GCM-GMAC``); one without does not.
    Returns (answer, library path or reason).
    """
    libs = _fastdds_libraries()
    if not libs:
        return False, 'no libfastrtps found (LD_LIBRARY_PATH, sys.prefix/lib)'
    lib = libs[0]
    data = lib.read_bytes()
    return all(n in data for n in (b'builtin.PKI-DH', b'builtin.Access-Permissions')), str(lib)


def configure_security(env: MutableMapping[str, str]) -> Path:
    """Check ``SRM_SECURITY``'s keystore for this process's enclave and set the ROS variables.

    Raises
    ------
    SecurityError
        Any check of :func:`validate_enclave` fails, no enclave is set, or the Fast DDS
        library has no security plugins (a graph must never run unprotected by mistake).
    """
    keystore = Path(env['SRM_SECURITY']).expanduser().resolve()
    enclave = env.get('ROS_SECURITY_ENCLAVE_OVERRIDE', '').strip()
    if not enclave:
        raise SecurityError(
            f'--security {keystore}: no enclave for this node (set '
            'ROS_SECURITY_ENCLAVE_OVERRIDE=/srm/<node>; srm run sets it per node)'
        )
    role = env.get('SRM_SECURITY_ROLE') or NODE_ROLES.get(enclave.rsplit('/', 1)[-1])
    if env.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') != 'rmw_fastrtps_cpp':
        raise SecurityError(
            f'--security: only rmw_fastrtps_cpp is supported, not {env["RMW_IMPLEMENTATION"]}'
        )
    try:
        domain = int(env.get('ROS_DOMAIN_ID', '0') or 0)
    except ValueError:
        raise SecurityError(f'ROS_DOMAIN_ID {env.get("ROS_DOMAIN_ID")!r}: not a number') from None
    validate_enclave(keystore, enclave, domain=domain, role=role)
    ok, lib = fastdds_has_security()
    if not ok:
        raise SecurityError(
            f'--security {keystore}: this Fast DDS ({lib}) was built without the DDS Security '
            'plugins (no builtin.PKI-DH): refusing to start unprotected (docs/network.md)'
        )
    env['ROS_SECURITY_KEYSTORE'] = str(keystore)
    env['ROS_SECURITY_ENABLE'] = 'true'
    env['ROS_SECURITY_STRATEGY'] = 'Enforce'
    return keystore


def security_env(keystore: Path, node: str, base: Mapping[str, str]) -> dict[str, str]:
    """Per-node environment the launcher gives with ``--security DIR``."""
    del base
    return {'SRM_SECURITY': str(keystore), 'ROS_SECURITY_ENCLAVE_OVERRIDE': node_enclave(node)}


# ---------------------------------------------------------------------------------------------
# srm security
# ---------------------------------------------------------------------------------------------


def main(argv: Sequence[str] | None = None) -> int:
    """``srm security create-keystore DIR`` / ``create-enclave DIR NAME`` / ``check DIR NAME``."""
    import argparse

    parser = argparse.ArgumentParser(
        prog='srm security',
        description='DDS Security keystore for --network lab --security DIR (docs/network.md).',
    )
    sub = parser.add_subparsers(dest='cmd', required=True)
    ks = sub.add_parser('create-keystore', help='identity CA, permissions CA and signed governance')
    ks.add_argument('dir')
    ks.add_argument('--domain', type=int, default=None, help='ROS domain id (default ROS_DOMAIN_ID or 0)')
    ks.add_argument(
        '--days', type=int, default=DEFAULT_DAYS, help=f'CA validity, days (default {DEFAULT_DAYS})'
    )
    en = sub.add_parser('create-enclave', help='key, certificate and signed permissions of one enclave')
    en.add_argument('dir')
    en.add_argument('name', help='e.g. /srm/replay (the launcher uses /srm/<node>)')
    en.add_argument(
        '--role',
        choices=sorted(ROLES),
        help='permissions (default from the name: '
        + ', '.join(f'{k}={v}' for k, v in NODE_ROLES.items())
        + ')',
    )
    en.add_argument('--days', type=int, default=365, help='certificate validity, days (default 365)')
    ck = sub.add_parser('check', help='the start-up checks of one enclave')
    ck.add_argument('dir')
    ck.add_argument('name')
    ck.add_argument('--domain', type=int, default=None)
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    prog = f'srm security {args.cmd}'
    try:
        root = Path(args.dir)
        domain = (
            args.domain
            if getattr(args, 'domain', None) is not None
            else int(os.environ.get('ROS_DOMAIN_ID') or 0)
        )
        if args.cmd == 'create-keystore':
            create_keystore(root, domain=domain, days=args.days)
            print(
                f'keystore {root} for ROS domain {domain}; '
                f'next: srm security create-enclave {root} /srm/<node>'
            )
        elif args.cmd == 'create-enclave':
            folder = create_enclave(root, args.name, role=args.role, days=args.days)
            print(f'enclave {args.name}: {folder}')
        else:
            folder = validate_enclave(
                root, args.name, domain=domain, role=NODE_ROLES.get(args.name.rsplit('/', 1)[-1])
            )
            ok, lib = fastdds_has_security()
            print(f'enclave {args.name}: {folder}: valid for ROS domain {domain}')
            print(f'Fast DDS security plugins: {"yes" if ok else "NO"} ({lib})')
            return 0 if ok else 1
    except SecurityError as exc:
        print(f'{prog}: error: {exc}', file=sys.stderr)
        return 2
    return 0
