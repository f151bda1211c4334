"""srm_stand.network: local mode (every DDS socket on loopback), lab-mode settings, socket table."""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
import time
from pathlib import Path
from xml.etree import ElementTree

import pytest
from ros_util import SrmProcess

from srm_stand import network
from srm_stand.errors import NetworkError
from srm_stand.network import NetworkConfig, config_from_env, configure_environment, parse_discovery_server

REPO = Path(__file__).resolve().parents[2]
NS = '{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}'


# ---------------------------------------------------------------------------------------------
# settings
# ---------------------------------------------------------------------------------------------


def test_parse_discovery_server() -> None:
    assert parse_discovery_server('10.203.0.1:11811') == ('10.203.0.1', 11811)
    assert parse_discovery_server(' 127.0.0.1:14520 ') == ('127.0.0.1', 14520)
    assert parse_discovery_server('127.0.0.1') == ('127.0.0.1', 11811)
    assert parse_discovery_server('localhost:9000') == ('127.0.0.1', 9000)


@pytest.mark.parametrize(('text', 'match'), [
    ('', r"discovery server '': expected HOST:PORT"),
    ('10.0.0.1:0', r"discovery server '10.0.0.1:0': port 0 outside 1..65535"),
    ('10.0.0.1:70000', r'port 70000 outside 1..65535'),
    ('10.0.0.1:abc', r"port 'abc' is not a number"),
    (':11811', r"discovery server ':11811': no host"),
    ('a;b', r'expected HOST:PORT \(one server\)'),
    ('no-such-host.invalid:11811', r"discovery server 'no-such-host.invalid': not an IPv4 address"),
])
def test_parse_discovery_server_bad(text: str, match: str) -> None:
    with pytest.raises(NetworkError, match=match):
        parse_discovery_server(text)


def test_config_from_env() -> None:
    assert config_from_env({}) == NetworkConfig('local')
    cfg = config_from_env({'SRM_NETWORK': 'lab', 'SRM_DISCOVERY_SERVER': '127.0.0.1:11900'})
    assert cfg == NetworkConfig('lab', ('127.0.0.1', 11900))
    with pytest.raises(NetworkError, match=r"network mode 'wan': expected one of local, lab"):
        config_from_env({'SRM_NETWORK': 'wan'})
    with pytest.raises(NetworkError, match=r'network mode lab needs a discovery server .*SRM_DISCOVERY_'):
        config_from_env({'SRM_NETWORK': 'lab'})
    with pytest.raises(NetworkError, match=r'SRM_DISCOVERY_SERVER is set but SRM_NETWORK is not lab'):
        config_from_env({'SRM_DISCOVERY_SERVER': '127.0.0.1:1'})
    with pytest.raises(NetworkError, match=r"SRM_NETWORK_INTERFACE 'eth9': not an IPv4 address"):
        config_from_env({'SRM_NETWORK': 'lab', 'SRM_DISCOVERY_SERVER': '127.0.0.1:1',
                         'SRM_NETWORK_INTERFACE': 'eth9'})


def test_local_profile_keeps_loopback_and_replay_timing() -> None:
    """The shipped profile: only SHM + UDPv4 allowed on 127.0.0.1, and the replay's 5 ms heartbeat."""
    root = ElementTree.parse(network.local_profile_path()).getroot()
    kinds = {d.findtext(f'{NS}transport_id'): d for d in root.iter(f'{NS}transport_descriptor')}
    assert {d.findtext(f'{NS}type') for d in kinds.values()} == {'SHM', 'UDPv4'}
    udp = next(d for d in kinds.values() if d.findtext(f'{NS}type') == 'UDPv4')
    assert [a.text for a in udp.iter(f'{NS}address')] == ['127.0.0.1']
    part = root.find(f'{NS}participant')
    assert part is not None and part.get('is_default_profile') == 'true'
    assert part.findtext(f'{NS}rtps/{NS}useBuiltinTransports') == 'false'
    assert sorted(t.text for t in part.iter(f'{NS}transport_id')) == sorted(kinds)
    for tag in ('metatrafficUnicastLocatorList', 'initialPeersList'):
        addrs = [a.text for a in part.iter(f'{NS}{tag}') for a in a.iter(f'{NS}address')]
        assert addrs == ['127.0.0.1'], tag
    hb = root.find(f'{NS}data_writer/{NS}times/{NS}heartbeatPeriod')
    assert hb is not None and (hb.findtext(f'{NS}sec'), hb.findtext(f'{NS}nanosec')) == ('0', '5000000')


def test_configure_local_and_lab(tmp_path: Path) -> None:
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_DISCOVERY_SERVER': 'x'}
    configure_environment(NetworkConfig(), env)
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(network.local_profile_path())
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'
    assert 'ROS_DISCOVERY_SERVER' not in env
    # a profile of the user's own is kept, and rmw's LOCALHOST range then limits discovery
    own = tmp_path / 'mine.xml'
    env = {'FASTRTPS_DEFAULT_PROFILES_FILE': str(own)}
    configure_environment(NetworkConfig(), env)
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(own)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    # lab mode: discovery-server client, UDP on the interface that routes to the server
    env = dict(env)
    configure_environment(NetworkConfig('lab', ('127.0.0.1', 11900)), env)
    assert env['ROS_DISCOVERY_SERVER'] == '127.0.0.1:11900'
    assert env['ROS_SUPER_CLIENT'] == 'TRUE'
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'
    lab = Path(env['FASTRTPS_DEFAULT_PROFILES_FILE'])
    root = ElementTree.parse(lab).getroot()
    assert [a.text for a in root.iter(f'{NS}address')] == ['127.0.0.1']
    assert root.find(f'{NS}data_writer/{NS}times/{NS}heartbeatPeriod') is not None
    # back to local: the lab profile is ours, so it is replaced
    configure_environment(NetworkConfig(), env)
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(network.local_profile_path())
    assert 'ROS_SUPER_CLIENT' not in env


def test_process_sockets_sees_real_sockets() -> None:
    """The /proc socket table, checked against sockets this test binds itself."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as lo, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as anyaddr, \
            socket.socket(socket.AF_INET6, socket.SOCK_STREAM) as tcp6:
        lo.bind(('127.0.0.1', 0))
        anyaddr.bind(('0.0.0.0', 0))
        tcp6.bind(('::1', 0))
        tcp6.listen()
        mine = network.process_sockets([os.getpid()])[os.getpid()]
        found = {(e.protocol, e.address, e.port): e for e in mine}
        a = found[('udp', '127.0.0.1', lo.getsockname()[1])]
        b = found[('udp', '0.0.0.0', anyaddr.getsockname()[1])]
        c = found[('tcp6', '::1', tcp6.getsockname()[1])]
    assert a.loopback and a.state == 'UDP'
    assert not b.loopback
    assert c.loopback and c.state == 'LISTEN'
    with pytest.raises(NetworkError, match=r'/proc/999999999/fd: cannot list'):
        network.process_sockets([999_999_999])


# ---------------------------------------------------------------------------------------------
# the real graph in the default mode: no socket beyond loopback
# ---------------------------------------------------------------------------------------------


def _user_shell_env() -> dict[str, str]:
    """A user's shell that knows nothing of the project's profile: rmw's LOCALHOST range and no
    FASTRTPS_DEFAULT_PROFILES_FILE (what ``tools/env.sh`` exported before this mode existed).
    The launcher and the nodes must bring the local mode themselves."""
    env = os.environ.copy()
    env.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)
    env.pop('SRM_NETWORK', None)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    return env


@pytest.mark.ros
def test_default_graph_listens_on_loopback_only(tmp_path: Path) -> None:
    """`srm run --foxglove` (every node, looping replay): each node's UDP/TCP sockets, read from
    /proc/net/{udp,udp6,tcp,tcp6} through /proc/PID/fd, are bound to loopback only."""
    bag = REPO / 'bags' / 'sprm01_288K_nominal'
    if not bag.exists():
        pytest.skip(f'{bag} not generated')
    extra = os.environ.get('SRM_TEST_NETWORK_RUN_ARGS', '').split()  # e.g. --no-analysis while debugging
    run = SrmProcess('run', '--bag', str(bag), '--record', str(tmp_path / 'rec'), '--foxglove',
                     '--foxglove-port', '0', *extra, '--', '-p', 'loop:=true', env=_user_shell_env())
    seen: dict[str, set[network.SocketEntry]] = {}
    try:
        t_end = time.monotonic() + 90
        while time.monotonic() < t_end and run.proc.poll() is None and len(run.pids()) < 5 - len(extra):
            time.sleep(0.2)
        pids = run.pids()
        assert len(pids) >= 5 - len(extra), '\n'.join(run.lines)

        def dds_up(pid: int) -> bool:
            try:
                return any(e.protocol.startswith('udp') for e in network.process_sockets([pid])[pid])
            except NetworkError:
                return True  # exited: reported below
        while time.monotonic() < t_end and not all(dds_up(p) for p in pids.values()):
            time.sleep(0.5)  # a loaded machine takes a while to start rclpy in five processes
        time.sleep(2.0)  # discovery done, blocks flowing
        for _ in range(3):
            for name, pid in pids.items():
                try:
                    entries = network.process_sockets([pid])[pid]
                except NetworkError:  # exited: the launcher stops the graph, asserted below
                    continue
                seen.setdefault(name, set()).update(entries)
            time.sleep(0.5)
    finally:
        run.stop()  # exit code = the launcher's accounting of a looping replay cut by Ctrl-C: not checked
    for name, entries in seen.items():
        udp = [e for e in entries if e.protocol.startswith('udp')]
        assert udp, f'{name} has no UDP socket: the check would not see DDS'
        outside = sorted(f'{e.protocol} {e.address}:{e.port} {e.state}' for e in entries if not e.loopback)
        assert not outside, f'{name} has sockets beyond loopback: {outside}'
    if not extra:  # every node was alive and sampled
        assert set(seen) >= {'srm_stand.replay_node', 'srm_stand.recorder_node', 'srm_analysis.analysis_node',
                             'srm_flight.flight_node', 'srm_stand.foxglove_bridge_node'}


# ---------------------------------------------------------------------------------------------
# the discovery server: srm discovery-server and the start-up probe
# ---------------------------------------------------------------------------------------------


def _srm(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', 'srm_stand.cli', *args], check=False, capture_output=True,
                          text=True, timeout=30)


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(('127.0.0.1', 0))
        return int(s.getsockname()[1])


def test_discovery_server_probe_and_command() -> None:
    """`srm discovery-server` runs the wheel's fast-discovery-server; the probe gets its answer,
    and reports a port where nothing listens in one line."""
    port = _free_udp_port()
    with pytest.raises(NetworkError, match=rf'discovery server 127.0.0.1:{port}: nothing listens there '
                       rf'\(start it with srm discovery-server --listen 127.0.0.1 --port {port}\)'):
        network.check_discovery_server('127.0.0.1', port)
    proc = subprocess.Popen([sys.executable, '-m', 'srm_stand.cli', 'discovery-server', '--port', str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert proc.stdout is not None
        first = proc.stdout.readline()
        assert f'listening on 127.0.0.1:{port}' in first
        t_end = time.monotonic() + 10
        while True:  # the server binds its port shortly after the banner
            try:
                assert network.check_discovery_server('127.0.0.1', port, timeout=1.0) < 1.0
                break
            except NetworkError:
                if time.monotonic() > t_end:
                    raise
                time.sleep(0.2)
        # a second server on the same address and port: one line, exit 2
        again = _srm('discovery-server', '--port', str(port))
        assert again.returncode == 2
        assert again.stderr.strip() == (f'srm discovery-server: error: --listen 127.0.0.1:{port}: '
                                        'cannot bind (Address already in use)')
    finally:
        proc.send_signal(2)
        assert proc.wait(timeout=10) == 0


def test_discovery_server_bad_listen() -> None:
    res = _srm('discovery-server', '--listen', 'nowhere.invalid')
    assert res.returncode == 2
    assert res.stderr.strip() == ("srm discovery-server: error: --listen 'nowhere.invalid': "
                                  'not an IPv4 address or a known host name')


@pytest.mark.ros
def test_node_refuses_unreachable_discovery_server(tmp_path: Path) -> None:
    """A node started alone in lab mode with no server there: one line naming the address, a
    non-zero exit, before it joins DDS (no recording is created)."""
    port = _free_udp_port()
    env = dict(os.environ, SRM_NETWORK='lab', SRM_DISCOVERY_SERVER=f'127.0.0.1:{port}')
    res = subprocess.run([sys.executable, '-m', 'srm_stand.recorder_node', '--ros-args', '-p',
                          f'output:={tmp_path / "rec"}', '-p', 'all_topics:=true'],
                         check=False, capture_output=True, text=True, env=env, timeout=60)
    assert res.returncode != 0, res.stdout + res.stderr
    assert res.stderr.strip().splitlines()[-1].endswith(
        f': discovery server 127.0.0.1:{port}: nothing listens there '
        f'(start it with srm discovery-server --listen 127.0.0.1 --port {port})')
    assert not (tmp_path / 'rec').exists()


# ---------------------------------------------------------------------------------------------
# --tls: profile, settings, TLS probe of a real discovery server
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope='module')
def tls_keystores(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    from srm_stand import security

    root = tmp_path_factory.mktemp('tls')
    domain = int(os.environ.get('ROS_DOMAIN_ID', '0'))
    out = []
    for name in ('ks', 'foreign'):
        ks = root / name
        security.create_keystore(ks, domain=domain)
        for enclave in ('/srm/replay', network.SERVER_ENCLAVE):
            security.create_enclave(ks, enclave)
        out.append(ks)
    return out[0], out[1]


def test_tls_settings_and_profile(tls_keystores: tuple[Path, Path]) -> None:
    ks, _ = tls_keystores
    with pytest.raises(NetworkError, match=r'--tls is only used with --network lab'):
        config_from_env({'SRM_TLS': str(ks)})
    with pytest.raises(NetworkError, match=r'--tls .*: no enclave for this node \(set SRM_ENCLAVE='):
        config_from_env({'SRM_NETWORK': 'lab', 'SRM_DISCOVERY_SERVER': '127.0.0.1:1', 'SRM_TLS': str(ks)})
    env = {'SRM_NETWORK': 'lab', 'SRM_DISCOVERY_SERVER': '127.0.0.1:11900', 'SRM_TLS': str(ks),
           'SRM_ENCLAVE': '/srm/replay', 'ROS_DISCOVERY_SERVER': 'stale'}
    configure_environment(config_from_env(env), env)
    assert 'ROS_DISCOVERY_SERVER' not in env and 'ROS_SUPER_CLIENT' not in env  # the profile says it
    root = ElementTree.parse(env['FASTRTPS_DEFAULT_PROFILES_FILE']).getroot()
    tcp = next(d for d in root.iter(f'{NS}transport_descriptor') if d.findtext(f'{NS}type') == 'TCPv4')
    assert [a.text for a in tcp.iter(f'{NS}address')] == ['127.0.0.1']
    tls = tcp.find(f'{NS}tls')
    assert tls is not None
    assert tls.findtext(f'{NS}cert_chain_file') == str(ks / 'enclaves' / 'srm' / 'replay' / 'cert.pem')
    assert {v.text for v in tls.iter(f'{NS}verify')} == {'VERIFY_PEER', 'VERIFY_FAIL_IF_NO_PEER_CERT'}
    assert root.findtext(f'.//{NS}discoveryProtocol') == 'SUPER_CLIENT'
    assert not [d for d in root.iter(f'{NS}transport_descriptor') if d.findtext(f'{NS}type') == 'UDPv4']


def test_tls_probe_of_a_real_server(tls_keystores: tuple[Path, Path]) -> None:
    """`srm discovery-server --tls`: the handshake probe passes with the keystore's enclave and
    names the problem with a certificate of another keystore or with nothing listening."""
    ks, foreign = tls_keystores
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(('127.0.0.1', 0))
        port = int(s.getsockname()[1])
    with pytest.raises(NetworkError, match=rf'server 127.0.0.1:{port} \(TLS\): nothing listens there'):
        network.check_discovery_server_tls('127.0.0.1', port, ks, '/srm/replay')
    proc = subprocess.Popen([sys.executable, '-m', 'srm_stand.cli', 'discovery-server', '--port', str(port),
                             '--tls', str(ks)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert proc.stdout is not None
        assert '(TCP + TLS)' in proc.stdout.readline()
        t_end = time.monotonic() + 15
        while True:
            try:
                network.check_discovery_server_tls('127.0.0.1', port, ks, '/srm/replay')
                break
            except NetworkError:
                if time.monotonic() > t_end:
                    raise
                time.sleep(0.3)
        with pytest.raises(NetworkError, match=rf'server 127.0.0.1:{port} \(TLS\): its certificate is '
                           r'not from the identity CA of .*foreign'):
            network.check_discovery_server_tls('127.0.0.1', port, foreign, '/srm/replay')
    finally:
        proc.send_signal(2)
        assert proc.wait(timeout=15) == 0
    res = _srm('discovery-server', '--port', str(port), '--tls', str(ks / 'nowhere'))
    assert res.returncode == 2
    assert re.search(r'error: keystore .*nowhere: not a directory', res.stderr.strip())


# ---------------------------------------------------------------------------------------------
# start-up barrier: a node's report says what it will subscribe to and which probes it heard
# ---------------------------------------------------------------------------------------------


@pytest.mark.ros
def test_recorder_reports_pending_topics_and_the_probes_it_heard(tmp_path: Path) -> None:
    """A recorder with a named topic that has no publisher yet reports it with 0 matched
    publishers (the barrier waits for it), and lists a node once that node's data-path probe
    (``/_srm/probe``) reached it: both by real DDS, the recorder in a process of its own."""
    import json

    import rclpy
    from rclpy.context import Context
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from ros_util import start_node
    from std_msgs.msg import String

    from srm_stand import topics

    topic = f'/tprobe{os.getpid()}/stand/pressure/block'
    rec = start_node('srm_stand.recorder_node', '-r', '__node:=recorder_probe', '-p', f'topics:=[{topic}]',
                     '-p', f'output:={tmp_path / "bag"}', log_dir=tmp_path)
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node('probe_tester', context=context)
    reports: list[dict] = []
    node.create_subscription(String, topics.READY.name, lambda m: reports.append(json.loads(m.data)),
                             QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                                        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    probe = node.create_publisher(String, topics.PROBE.name, QoSProfile(
        depth=10, reliability=ReliabilityPolicy.RELIABLE))
    ex = rclpy.executors.SingleThreadedExecutor(context=context)
    ex.add_node(node)

    def mine() -> list[dict]:
        return [r for r in reports if r['node'] == 'recorder_probe']

    try:
        t_end = time.monotonic() + 30
        while time.monotonic() < t_end and not mine():
            ex.spin_once(timeout_sec=0.05)
        assert mine(), rec.log()
        assert mine()[0]['subs'] == {topic: 0}
        assert mine()[0]['heard'] == []
        while time.monotonic() < t_end and not any('probe_tester' in r['heard'] for r in mine()):
            probe.publish(String(data='probe_tester'))
            ex.spin_once(timeout_sec=0.05)
        assert any(r['heard'] == ['probe_tester'] for r in mine()), (mine()[-1], rec.log())
    finally:
        ex.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        rc = rec.stop()
    assert rc == 0, rec.log()
