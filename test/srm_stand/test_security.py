"""srm_stand.security: sros2-layout keystore, signed governance/permissions, start-up checks."""

from __future__ import annotations

import datetime as dt
import os
import re
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from srm_stand import security
from srm_stand.errors import SecurityError

DOMAIN = 42


@pytest.fixture(scope='module')
def keystore(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp('ks') / 'keystore'
    security.create_keystore(root, domain=DOMAIN)
    for node in ('replay', 'analysis', 'foxglove'):
        security.create_enclave(root, security.node_enclave(node))
    return root


def test_layout_is_what_rmw_reads(keystore: Path) -> None:
    for node in ('replay', 'analysis', 'foxglove'):
        folder = keystore / 'enclaves' / 'srm' / node
        assert sorted(p.name for p in folder.iterdir()) == sorted(
            [*security.ENCLAVE_FILES, 'permissions.xml']
        )
    assert (keystore / 'private' / 'identity_ca.key.pem').stat().st_mode & 0o077 == 0
    assert (keystore / 'enclaves' / 'governance.xml').is_file()


@pytest.mark.skipif(shutil.which('openssl') is None, reason='openssl command not installed')
def _openssl_verify(ca: Path, cert: Path) -> subprocess.CompletedProcess[str]:
    """``openssl verify -CAfile CA CERT``."""
    return subprocess.run(['openssl', 'verify', '-CAfile', str(ca), str(cert)], check=False,
                          capture_output=True, text=True)


def test_signatures_verify_with_openssl(keystore: Path) -> None:
    """An independent check: OpenSSL verifies the S/MIME files and the certificate chain."""
    folder = keystore / 'enclaves' / 'srm' / 'replay'
    for p7s in (folder / 'permissions.p7s', folder / 'governance.p7s'):
        res = subprocess.run(
            [
                'openssl',
                'smime',
                '-verify',
                '-text',
                '-in',
                str(p7s),
                '-CAfile',
                str(keystore / 'public' / 'permissions_ca.cert.pem'),
            ],
            check=False,
            capture_output=True,
        )
        assert res.returncode == 0, res.stderr
        plain = (
            folder / 'permissions.xml'
            if p7s.name == 'permissions.p7s'
            else keystore / 'enclaves' / 'governance.xml'
        )
        assert res.stdout.replace(b'\r\n', b'\n') == plain.read_bytes()
    res = _openssl_verify(keystore / 'public' / 'identity_ca.cert.pem', folder / 'cert.pem')
    assert res.returncode == 0 and res.stdout.strip().endswith('OK')
    # the permissions CA did not issue node certificates
    res = _openssl_verify(keystore / 'public' / 'permissions_ca.cert.pem', folder / 'cert.pem')
    assert res.returncode != 0


def test_permissions_per_role(keystore: Path) -> None:
    text = (keystore / 'enclaves' / 'srm' / 'replay' / 'permissions.xml').read_text()
    pub = text.split('<publish>')[1].split('</publish>')[0]
    assert '<topic>rt/stand/*</topic>' in pub
    viewer = (keystore / 'enclaves' / 'srm' / 'foxglove' / 'permissions.xml').read_text()
    assert 'rt/stand' not in viewer.split('<publish>')[1].split('</publish>')[0]
    assert '<topic>*</topic>' in viewer.split('<subscribe>')[1].split('</subscribe>')[0]
    analysis = (keystore / 'enclaves' / 'srm' / 'analysis' / 'permissions.xml').read_text()
    assert 'rt/stand' not in analysis.split('<publish>')[1].split('</publish>')[0]
    assert f'<id>{DOMAIN}</id>' in analysis and '<default>DENY</default>' in analysis


def test_valid_enclave_passes(keystore: Path) -> None:
    for node, role in (('replay', 'acquisition'), ('analysis', 'analysis'), ('foxglove', 'viewer')):
        assert security.validate_enclave(keystore, f'/srm/{node}', domain=DOMAIN, role=role).is_dir()


def _copy(keystore: Path, tmp_path: Path) -> Path:
    dst = tmp_path / 'ks'
    shutil.copytree(keystore, dst)
    return dst


def test_bad_keystores(keystore: Path, tmp_path: Path) -> None:
    ks = _copy(keystore, tmp_path)
    folder = ks / 'enclaves' / 'srm' / 'replay'
    with pytest.raises(
        SecurityError,
        match=r'governance.p7s: made for ROS domain 42, not ROS_DOMAIN_ID=7 '
        r'\(create the keystore with --domain 7\)',
    ):
        security.validate_enclave(ks, '/srm/replay', domain=7)
    with pytest.raises(
        SecurityError, match=r'enclaves/srm/flight: no such enclave \(srm security create-enclave'
    ):
        security.validate_enclave(ks, '/srm/flight', domain=DOMAIN)
    # a viewer enclave given to the analysis node: it may not publish /analysis/status
    security.create_enclave(ks, '/srm/analysis', role='viewer')
    with pytest.raises(
        SecurityError,
        match=r'analysis/permissions.p7s: does not allow enclave /srm/analysis to '
        r'publish /analysis/status',
    ):
        security.validate_enclave(ks, '/srm/analysis', domain=DOMAIN, role='analysis')
    # expired certificate
    security.create_enclave(ks, '/srm/flight', days=1, not_before=dt.datetime(2020, 1, 1, tzinfo=dt.UTC))
    with pytest.raises(SecurityError, match=r'flight/cert.pem: certificate expired on 2020-01-02 00:00 UTC'):
        security.validate_enclave(ks, '/srm/flight', domain=DOMAIN)
    # a key of another enclave
    shutil.copy(ks / 'enclaves' / 'srm' / 'foxglove' / 'key.pem', folder / 'key.pem')
    with pytest.raises(SecurityError, match=r'replay/key.pem: does not belong to .*replay/cert.pem'):
        security.validate_enclave(ks, '/srm/replay', domain=DOMAIN)
    # a certificate from another keystore
    other = tmp_path / 'other'
    security.create_keystore(other, domain=DOMAIN)
    security.create_enclave(other, '/srm/replay')
    for name in ('cert.pem', 'key.pem'):
        shutil.copy(other / 'enclaves' / 'srm' / 'replay' / name, folder / name)
    with pytest.raises(
        SecurityError, match=r'replay/cert.pem: not issued by the CA in .*identity_ca.cert.pem'
    ):
        security.validate_enclave(ks, '/srm/replay', domain=DOMAIN)
    (folder / 'cert.pem').unlink()
    with pytest.raises(SecurityError, match=r'replay/cert.pem: missing'):
        security.validate_enclave(ks, '/srm/replay', domain=DOMAIN)
    with pytest.raises(SecurityError, match=r'keystore .*nowhere: not a directory'):
        security.validate_enclave(tmp_path / 'nowhere', '/srm/replay', domain=DOMAIN)


def test_create_errors(keystore: Path, tmp_path: Path) -> None:
    with pytest.raises(SecurityError, match=r'keystore: exists and is not empty'):
        security.create_keystore(keystore, domain=DOMAIN)
    with pytest.raises(SecurityError, match=r"enclave 'srm/x': expected an absolute name"):
        security.create_enclave(keystore, 'srm/x')
    with pytest.raises(SecurityError, match=r'enclave /lab/screen: no default role; give --role'):
        security.create_enclave(keystore, '/lab/screen')
    with pytest.raises(SecurityError, match=r'not a keystore \(no enclaves/governance.xml'):
        security.create_enclave(tmp_path, '/srm/replay')


def test_cli(tmp_path: Path) -> None:
    ks = tmp_path / 'cli_ks'
    env = dict(os.environ, ROS_DOMAIN_ID='9')

    def srm(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, '-m', 'srm_stand.cli', 'security', *args],
            check=False,
            capture_output=True,
            text=True,
            env=env,
            timeout=60,
        )

    res = srm('create-keystore', str(ks))
    assert res.returncode == 0 and 'for ROS domain 9' in res.stdout
    assert srm('create-enclave', str(ks), '/lab/screen', '--role', 'viewer').returncode == 0
    res = srm('check', str(ks), '/lab/screen')
    assert 'valid for ROS domain 9' in res.stdout
    has, _ = security.fastdds_has_security()
    assert res.returncode == (0 if has else 1)
    res = srm('check', str(ks), '/lab/screen', '--domain', '3')
    assert res.returncode == 2
    assert res.stderr.strip().startswith('srm security check: error: ')
    assert res.stderr.strip().endswith('not ROS_DOMAIN_ID=3 (create the keystore with --domain 3)')


# ---------------------------------------------------------------------------------------------
# the Fast DDS of the wheels, and what a node does with --security
# ---------------------------------------------------------------------------------------------


def test_wheels_fastdds_has_no_security_plugins() -> None:
    """What was found (docs/network.md): the Jazzy wheels' Fast DDS 2.14 is built with SECURITY=OFF."""
    has, lib = security.fastdds_has_security()
    header = Path(sys.prefix) / 'include' / 'fastrtps' / 'config.h'
    if not header.is_file():
        pytest.skip(f'{header} not installed: cannot cross-check')
    built_with = '#define HAVE_SECURITY 1' in header.read_text()
    assert has == built_with, lib


@pytest.mark.ros
def test_node_refuses_to_start_unprotected(keystore: Path, tmp_path: Path) -> None:
    """A node with --security on a Fast DDS without the plugins stops in one line before it joins
    DDS, and rmw itself (checks bypassed) refuses to create the node: never unprotected."""
    has, _ = security.fastdds_has_security()
    if has:
        pytest.skip('this Fast DDS has the security plugins')
    env = dict(
        os.environ,
        SRM_SECURITY=str(keystore),
        ROS_SECURITY_ENCLAVE_OVERRIDE='/srm/replay',
        ROS_DOMAIN_ID=str(DOMAIN),
    )
    bag = Path(__file__).resolve().parents[2] / 'bags' / 'sprm01_288K_nominal'
    res = subprocess.run(
        [sys.executable, '-m', 'srm_stand.replay_node', '--ros-args', '-p', f'bag:={bag}'],
        check=False,
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert res.returncode != 0
    last = res.stderr.strip().splitlines()[-1]
    assert (
        'was built without the DDS Security plugins (no builtin.PKI-DH): refusing to start unprotected'
        in last
    )
    # the wrong domain is named before that
    env['ROS_DOMAIN_ID'] = '43'
    res = subprocess.run(
        [sys.executable, '-m', 'srm_stand.replay_node', '--ros-args', '-p', f'bag:={bag}'],
        check=False,
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert res.returncode != 0 and 'not ROS_DOMAIN_ID=43' in res.stderr.strip().splitlines()[-1]
    # rmw's own behaviour with the ROS variables set directly
    code = (
        'import rclpy\nrclpy.init()\ntry:\n    rclpy.create_node("intruder")\n    print("CREATED")\n'
        'except Exception as exc:\n    print("REFUSED", str(exc).splitlines()[0])\n'
    )
    env2 = dict(
        os.environ,
        ROS_SECURITY_KEYSTORE=str(keystore),
        ROS_SECURITY_ENABLE='true',
        ROS_SECURITY_STRATEGY='Enforce',
        ROS_SECURITY_ENCLAVE_OVERRIDE='/srm/replay',
        ROS_DOMAIN_ID=str(DOMAIN),
    )
    res = subprocess.run(
        [sys.executable, '-c', code], check=False, capture_output=True, text=True, env=env2, timeout=60
    )
    assert (
        "REFUSED error creating node: This Fast DDS version doesn't have the security libraries" in res.stdout
    )


def _srm_run(*args: str, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    bag = Path(__file__).resolve().parents[2] / 'bags' / 'sprm01_288K_nominal'
    return subprocess.run([sys.executable, '-m', 'srm_stand.cli', 'run', '--bag', str(bag), '--no-record',
                           *args], check=False, capture_output=True, text=True, env=env, timeout=120)


def test_srm_run_checks_before_any_node_starts(keystore: Path, tmp_path: Path) -> None:
    """srm run --security / --network lab with bad input: one line naming the file or address,
    exit 2, and not a single node started."""
    env = dict(os.environ, ROS_DOMAIN_ID='43')
    res = _srm_run('--security', str(keystore), env=env)
    assert res.returncode == 2 and 'started' not in res.stdout
    assert res.stderr.strip().startswith('srm run: error: ') and len(res.stderr.strip().splitlines()) == 1
    assert res.stderr.strip().endswith('not ROS_DOMAIN_ID=43 (create the keystore with --domain 43)')
    # the keystore lacks the flight and recorder enclaves
    env['ROS_DOMAIN_ID'] = str(DOMAIN)
    res = _srm_run('--security', str(keystore), '--no-analysis', env=env)
    assert res.returncode == 2 and 'started' not in res.stdout
    assert re.fullmatch(r'srm run: error: .*enclaves/srm/flight: no such enclave '
                        r'\(srm security create-enclave .* /srm/flight\)', res.stderr.strip())
    # a complete keystore: refused for the missing plugins (or accepted where they exist)
    if not security.fastdds_has_security()[0]:
        res = _srm_run('--security', str(keystore), '--no-analysis', '--no-flight', env=env)
        assert res.returncode == 2 and 'started' not in res.stdout
        assert res.stderr.strip().endswith('refusing to start unprotected (docs/network.md)')
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(('127.0.0.1', 0))
        port = s.getsockname()[1]
    res = _srm_run('--network', 'lab', '--discovery-server', f'127.0.0.1:{port}', env=env)
    assert res.returncode == 2 and 'started' not in res.stdout
    assert res.stderr.strip() == (f'srm run: error: discovery server 127.0.0.1:{port}: nothing listens there '
                                  f'(start it with srm discovery-server --listen 127.0.0.1 --port {port})')


def test_tampered_or_foreign_signatures(keystore: Path, tmp_path: Path) -> None:
    """The S/MIME signatures are verified: an edited permissions file, or one signed by another
    keystore's permissions CA, is refused."""
    ks = _copy(keystore, tmp_path)
    folder = ks / 'enclaves' / 'srm' / 'analysis'
    p7s = folder / 'permissions.p7s'
    original = p7s.read_bytes()
    p7s.write_bytes(original.replace(b'<topic>rt/analysis/*</topic>', b'<topic>rt/stand/*</topic>'))
    with pytest.raises(SecurityError, match=r'analysis/permissions.p7s: signature does not verify with '
                       r'.*permissions_ca.cert.pem \(altered, or signed by another CA\)'):
        security.validate_enclave(ks, '/srm/analysis', domain=DOMAIN)
    other = tmp_path / 'other'
    security.create_keystore(other, domain=DOMAIN)
    security.create_enclave(other, '/srm/analysis')
    shutil.copy(other / 'enclaves' / 'srm' / 'analysis' / 'permissions.p7s', p7s)
    with pytest.raises(SecurityError, match=r'analysis/permissions.p7s: signature does not verify'):
        security.validate_enclave(ks, '/srm/analysis', domain=DOMAIN)
    shutil.copy(other / 'enclaves' / 'governance.p7s', folder / 'governance.p7s')
    p7s.write_bytes(original)
    with pytest.raises(SecurityError, match=r'analysis/governance.p7s: signature does not verify'):
        security.validate_enclave(ks, '/srm/analysis', domain=DOMAIN)
    (folder / 'governance.p7s').write_text('not S/MIME\n')
    with pytest.raises(SecurityError, match=r'analysis/governance.p7s: not an S/MIME signed file'):
        security.validate_enclave(ks, '/srm/analysis', domain=DOMAIN)


def test_ros_security_variables_alone_are_checked_as_security(keystore: Path, tmp_path: Path) -> None:
    """ROS 2's own ROS_SECURITY_ENABLE=true (no --security, strategy Permissive, with which rcl
    would run a node unprotected when the enclave is missing) goes through the --security
    checks: one line naming the keystore or enclave, never a node that runs without security."""
    from srm_stand import network

    env = {'ROS_SECURITY_ENABLE': 'true', 'ROS_SECURITY_STRATEGY': 'Permissive'}
    with pytest.raises(SecurityError, match=r'ROS_SECURITY_ENABLE=true but ROS_SECURITY_KEYSTORE is not set: '
                       r'refusing to start unprotected'):
        network.adopt_ros_security(dict(env))
    adopted = {**env, 'ROS_SECURITY_KEYSTORE': str(keystore)}
    network.adopt_ros_security(adopted)
    assert adopted['SRM_SECURITY'] == str(keystore)
    untouched = {'ROS_SECURITY_ENABLE': 'false', 'ROS_SECURITY_KEYSTORE': str(keystore)}
    network.adopt_ros_security(untouched)
    assert 'SRM_SECURITY' not in untouched
    # a node started alone: the enclave it names is not in the keystore
    bag = Path(__file__).resolve().parents[2] / 'bags' / 'sprm01_288K_nominal'
    node_env = dict(os.environ, **env, ROS_SECURITY_KEYSTORE=str(keystore), ROS_DOMAIN_ID=str(DOMAIN),
                    ROS_SECURITY_ENCLAVE_OVERRIDE='/srm/recorder')
    node_env.pop('SRM_SECURITY', None)
    res = subprocess.run([sys.executable, '-m', 'srm_stand.replay_node', '--ros-args', '-p', f'bag:={bag}'],
                         check=False, capture_output=True, text=True, env=node_env, timeout=60)
    assert res.returncode != 0
    assert re.search(r'enclaves/srm/recorder: no such enclave \(srm security create-enclave',
                     res.stderr.strip().splitlines()[-1]), res.stderr
    # srm run: checked before any node starts
    run_env = {k: v for k, v in node_env.items() if k != 'ROS_SECURITY_ENCLAVE_OVERRIDE'}
    res = _srm_run('--no-analysis', env=run_env)
    assert res.returncode == 2 and 'started' not in res.stdout
    assert re.fullmatch(r'srm run: error: .*enclaves/srm/(flight|recorder): no such enclave '
                        r'\(srm security create-enclave .*\)', res.stderr.strip()), res.stderr


def test_certificate_not_yet_valid_and_grant_expired(keystore: Path, tmp_path: Path) -> None:
    """A certificate whose validity has not begun, and a current certificate whose signed
    permissions carry a grant that has ended: one line naming the file each."""
    ks = _copy(keystore, tmp_path)
    with pytest.raises(SecurityError, match=r'replay/cert.pem: certificate not valid before 20\d\d-'):
        security.validate_enclave(ks, '/srm/replay', domain=DOMAIN,
                                  now=dt.datetime(2001, 1, 1, tzinfo=dt.UTC))
    # the permissions of an enclave made in 2020 for one day, next to a current certificate
    security.create_enclave(ks, '/srm/flight', days=1, not_before=dt.datetime(2020, 1, 1, tzinfo=dt.UTC))
    old = (ks / 'enclaves' / 'srm' / 'flight' / 'permissions.p7s').read_bytes()
    security.create_enclave(ks, '/srm/flight')
    (ks / 'enclaves' / 'srm' / 'flight' / 'permissions.p7s').write_bytes(old)
    with pytest.raises(SecurityError,
                       match=r'flight/permissions.p7s: grant /srm/flight expired on 2020-01-02'):
        security.validate_enclave(ks, '/srm/flight', domain=DOMAIN)
