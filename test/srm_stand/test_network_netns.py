"""Lab mode across two Linux network namespaces joined by a veth pair (10.203.0.0/24, inside the
namespaces only): the graph split over two "hosts" delivers every block of a shipped firing.

Each namespace gets its own /dev/shm (a private mount namespace), so nothing crosses by shared
memory: the blocks travel over UDP on the veth pair, found through the discovery server.
Skipped when network namespaces cannot be created (not root, no ``ip``, a container without
CAP_NET_ADMIN).
"""

from __future__ import annotations

import math
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from srm_stand import bag_io, network

pytestmark = [pytest.mark.ros, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[2]
BAG = REPO / 'bags' / 'sprm01_288K_nominal'
ADDR_A, ADDR_B = '10.203.0.1', '10.203.0.2'


def _ip(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(['ip', *args], check=False, capture_output=True, text=True, timeout=10)


class Lab:
    """Hosts ``srmH<i><tag>`` (10.203.0.<i>/24) on one Ethernet segment: a bridge in a namespace
    ``srmL<tag>`` of its own, one veth pair per host. Addresses exist inside the namespaces only."""

    def __init__(self, n_hosts: int) -> None:
        self.tag = str(os.getpid())[-5:]
        self.lan = f'srmL{self.tag}'
        self.hosts = [f'srmH{i}{self.tag}' for i in range(1, n_hosts + 1)]
        self.addrs = [f'10.203.0.{i}' for i in range(1, n_hosts + 1)]
        self.created: list[str] = []

    def up(self) -> None:
        for ns in (self.lan, *self.hosts):
            res = _ip('netns', 'add', ns)
            if res.returncode != 0:
                pytest.skip(f'ip netns not permitted here: {res.stderr.strip()}')
            self.created.append(ns)
        br = f'br{self.tag}'
        steps = [('-n', self.lan, 'link', 'add', br, 'type', 'bridge'),
                 ('-n', self.lan, 'link', 'set', br, 'up')]
        for i, (ns, addr) in enumerate(zip(self.hosts, self.addrs, strict=True), start=1):
            h, port = f'h{i}{self.tag}', f'l{i}{self.tag}'
            steps += [('link', 'add', h, 'type', 'veth', 'peer', 'name', port),
                      ('link', 'set', h, 'netns', ns), ('link', 'set', port, 'netns', self.lan),
                      ('-n', self.lan, 'link', 'set', port, 'master', br),
                      ('-n', self.lan, 'link', 'set', port, 'up'),
                      ('-n', ns, 'addr', 'add', f'{addr}/24', 'dev', h),
                      ('-n', ns, 'link', 'set', 'lo', 'up'), ('-n', ns, 'link', 'set', h, 'up')]
        for step in steps:
            res = _ip(*step)
            if res.returncode != 0:
                pytest.skip(f'ip {" ".join(step)}: {res.stderr.strip()}')

    def down(self) -> None:
        for ns in self.created:  # deleting a namespace removes its veth ends and the bridge
            _ip('netns', 'del', ns)


@pytest.fixture
def lab3() -> Iterator[Lab]:
    """Three hosts: the stand (A), the control room (B) and an intruder (C)."""
    if shutil.which('ip') is None or shutil.which('unshare') is None:
        pytest.skip('ip (iproute2) or unshare not installed')
    lab = Lab(3)
    try:
        lab.up()
        yield lab
    finally:
        lab.down()


@pytest.fixture
def namespaces(lab3: Lab) -> tuple[str, str]:
    return lab3.hosts[0], lab3.hosts[1]


def _in_ns(ns: str, args: list[str], log: Path, env: dict[str, str]) -> subprocess.Popen[bytes]:
    """``args`` inside namespace ``ns``, with the /dev/shm of that "host" (a folder of its own,
    bind-mounted in a private mount namespace; exec chain: the pid is the program's)."""
    shm = log.parent / f'shm_{ns}'
    shm.mkdir(exist_ok=True)
    cmd = 'mount --bind "$0" /dev/shm && exec "$@"'
    return subprocess.Popen(['ip', 'netns', 'exec', ns, 'unshare', '-m', '--propagation', 'private',
                             'sh', '-c', cmd, str(shm), *args], stdout=log.open('wb'),
                            stderr=subprocess.STDOUT, env=env)


def _discovery_server(ns: str, addr: str, log: Path, env: dict[str, str],
                      tls: Path | None = None) -> subprocess.Popen[bytes]:
    """``srm discovery-server --listen ADDR [--tls KS]`` inside namespace ``ns``."""
    extra = ['--tls', str(tls)] if tls is not None else []
    return _in_ns(ns, [sys.executable, '-m', 'srm_stand.cli', 'discovery-server', '--listen', addr, *extra],
                  log, env)


def _stop(procs: list[subprocess.Popen[bytes]], server: subprocess.Popen[bytes] | None = None) -> None:
    """SIGINT to every process still running (SIGKILL after 20 s), then to the discovery server."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
    if server is not None:
        server.send_signal(signal.SIGINT)
        server.wait(timeout=10)


def _counts(path: Path) -> dict[str, int]:
    reader = bag_io.open_reader(path)
    try:
        return {c.topic: c.msgcount for c in reader.connections}
    finally:
        reader.close()


def test_graph_split_over_two_namespaces(namespaces: tuple[str, str], tmp_path: Path) -> None:
    """Discovery server + replay + a recorder in A, a second recorder in B: both record every block
    of the bag (the counts of the bag itself), and every node's sockets are on its lab address."""
    if not BAG.exists():
        pytest.skip(f'{BAG} not generated')
    a, b = namespaces
    env = dict(os.environ, SRM_NETWORK='lab', SRM_DISCOVERY_SERVER=f'{ADDR_A}:11811')
    py = sys.executable
    topics = '[/stand/pressure/block,/stand/thrust/block,/stand/firing]'
    server = _discovery_server(a, ADDR_A, tmp_path / 'ds.log', env)
    procs = []
    try:
        time.sleep(1.0)
        rec = [py, '-m', 'srm_stand.recorder_node', '--ros-args', '-p', f'topics:={topics}', '-p']
        rec_a = _in_ns(a, [*rec, f'output:={tmp_path / "rec_a"}'], tmp_path / 'rec_a.log', env)
        rec_b = _in_ns(b, [*rec, f'output:={tmp_path / "rec_b"}'], tmp_path / 'rec_b.log', env)
        procs += [rec_a, rec_b]
        replay = _in_ns(a, [py, '-m', 'srm_stand.replay_node', '--ros-args', '-p', f'bag:={BAG}',
                            '-p', 'rate:=0.0', '-p', 'wait_for_subscribers:=2', '-p', 'wait_timeout:=60.0'],
                        tmp_path / 'replay.log', env)
        procs.append(replay)
        time.sleep(4.0)
        sockets = {p.pid: network.process_sockets([p.pid])[p.pid] for p in (rec_a, rec_b)
                   if p.poll() is None}
        assert replay.wait(timeout=90) == 0, (tmp_path / 'replay.log').read_text()
        time.sleep(1.0)
    finally:
        _stop(procs, server)
    expected = _counts(BAG)
    for name in ('rec_a', 'rec_b'):
        got = _counts(tmp_path / name)
        log = (tmp_path / f'{name}.log').read_text()[-2000:]
        assert got == expected, f'{name}: {got} != {expected}\n{log}'
    for pid, entries in sockets.items():
        udp = {e.address for e in entries if e.protocol.startswith('udp')}
        assert udp and udp <= {ADDR_A, ADDR_B}, (pid, udp)


#: A participant that is not part of the graph: plain rclpy, no srm settings. It subscribes to
#: the pressure blocks and publishes forged ones (sensor 'intruder') for SECONDS s, then prints
#: how many blocks it received.
INTRUDER = '''
import array, sys, time
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from srm_interfaces.msg import SampleBlock
rclpy.init()
node = rclpy.create_node('intruder')
qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
got = []
node.create_subscription(SampleBlock, '/stand/pressure/block', lambda m: got.append(m.sensor_id), qos)
pub = node.create_publisher(SampleBlock, '/stand/pressure/block', qos)
end = time.monotonic() + float(sys.argv[1])
k = 0
while time.monotonic() < end:
    m = SampleBlock()
    m.sensor_id, m.quantity, m.unit, m.sample_rate, m.first_index = 'intruder', 'pressure', 'Pa', 20000.0, k
    m.samples = array.array('d', [6.6e6] * 200)
    pub.publish(m)
    k += 1
    rclpy.spin_once(node, timeout_sec=0.02)
print('received', sum(1 for s in got if s != 'intruder'), 'published', k, flush=True)
'''


def _intruder_result(log: Path) -> str:
    """The intruder's 'received N published M' line (Fast DDS may log errors after it, e.g. the
    refused TLS handshakes of the intruder with a foreign certificate)."""
    text = log.read_text(errors='replace')
    found = re.findall(r'^received \d+ published \d+$', text, flags=re.M)
    assert found, f'{log}: the intruder printed no result:\n{text[-2000:]}'
    return found[-1]


def _intruder_env(server: str | None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(('SRM_', 'ROS_DISCOVERY', 'ROS_SUPER', 'FASTRTPS_', 'ROS_SECURITY'))}
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'  # ROS 2's default: multicast discovery on the LAN
    if server:
        env['ROS_DISCOVERY_SERVER'] = server
    return env


def _run_with_intruder(lab: Lab, tmp_path: Path, server_known: bool) -> tuple[dict[str, int], str]:
    """Stand A (server, replay, recorder), control room B (recorder), intruder C; returns
    (B's recorded counts, the intruder's last line)."""
    (a, b, c), (addr_a, _, _) = lab.hosts, lab.addrs
    env = dict(os.environ, SRM_NETWORK='lab', SRM_DISCOVERY_SERVER=f'{addr_a}:11811')
    py = sys.executable
    server = _discovery_server(a, addr_a, tmp_path / 'ds.log', env)
    procs = []
    try:
        time.sleep(1.0)
        rec = [py, '-m', 'srm_stand.recorder_node', '--ros-args', '-p', 'topics:=[/stand/pressure/block]',
               '-p']
        rec_b = _in_ns(b, [*rec, f'output:={tmp_path / "rec_b"}'], tmp_path / 'rec_b.log', env)
        intruder = _in_ns(c, [py, '-c', INTRUDER, '14'], tmp_path / 'intruder.log',
                          _intruder_env(f'{addr_a}:11811' if server_known else None))
        procs += [rec_b, intruder]
        time.sleep(3.0)
        replay = _in_ns(a, [py, '-m', 'srm_stand.replay_node', '--ros-args', '-p', f'bag:={BAG}',
                            '-p', 'rate:=1.0', '-p', 'wait_for_subscribers:=1', '-p', 'wait_timeout:=60.0',
                            '-p', 'wait_topics:=[/stand/pressure/block]'], tmp_path / 'replay.log', env)
        procs.append(replay)
        assert replay.wait(timeout=90) == 0, (tmp_path / 'replay.log').read_text()
        assert intruder.poll() is None, 'the intruder ended before the replay: the test proves nothing'
        assert intruder.wait(timeout=60) == 0, (tmp_path / 'intruder.log').read_text()
        time.sleep(1.0)
    finally:
        _stop(procs, server)
    last = _intruder_result(tmp_path / 'intruder.log')
    return _counts(tmp_path / 'rec_b'), last


def test_intruder_without_the_server_sees_and_injects_nothing(lab3: Lab, tmp_path: Path) -> None:
    """A default-configured ROS 2 participant on the same segment (multicast discovery) neither
    receives a block nor gets a forged one recorded: the lab graph has no multicast and talks
    only to the peers the discovery server names."""
    if not BAG.exists():
        pytest.skip(f'{BAG} not generated')
    counts, last = _run_with_intruder(lab3, tmp_path, server_known=False)
    received, published = (int(x) for x in re.findall(r'\d+', last))
    assert published > 100  # it did try
    assert received == 0, last
    assert counts['/stand/pressure/block'] == _counts(BAG)['/stand/pressure/block']


def test_intruder_that_knows_the_server_joins_without_dds_security(lab3: Lab, tmp_path: Path) -> None:
    """The known limit (docs/network.md): without DDS Security (the wheels' Fast DDS has no
    plugins) a participant that knows the discovery server's address joins the graph, reads
    the blocks and gets forged ones recorded. When a Fast DDS with the plugins is installed,
    `--security` must be used and this test is skipped."""
    from srm_stand.security import fastdds_has_security

    if fastdds_has_security()[0]:
        pytest.skip('this Fast DDS has the security plugins: the graph is run with --security')
    if not BAG.exists():
        pytest.skip(f'{BAG} not generated')
    counts, last = _run_with_intruder(lab3, tmp_path, server_known=True)
    received, _ = (int(x) for x in re.findall(r'\d+', last))
    assert received > 0, last
    assert counts['/stand/pressure/block'] > _counts(BAG)['/stand/pressure/block']


#: topics whose counts do not depend on timing at rate 0 (the clock, replay status, rosout and
#: parameter events do)
_DETERMINISTIC = ('/stand/pressure/block', '/stand/thrust/block', '/stand/pressure', '/stand/thrust',
                  '/stand/firing', '/analysis/status', '/analysis/events', '/analysis/spectrum',
                  '/flight/summary')


class _Launcher:
    """``srm run ...`` (optionally inside a namespace); output kept in a log file."""

    def __init__(self, ns: str | None, args: list[str], log: Path, env: dict[str, str]) -> None:
        cmd = [sys.executable, '-m', 'srm_stand.cli', 'run', *args]
        self.log = log
        self.proc = (subprocess.Popen(cmd, stdout=log.open('wb'), stderr=subprocess.STDOUT, env=env)
                     if ns is None else _in_ns(ns, cmd, log, env))

    def wait_for(self, text: str, timeout: float) -> None:
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            if text in self.log.read_text(errors='replace'):
                return
            if self.proc.poll() is not None:
                break
            time.sleep(0.2)
        raise AssertionError(f'no {text!r} in {self.log}:\n' + self.log.read_text(errors='replace')[-3000:])

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        return self.proc.wait()


def _summary(path: Path) -> dict[str, object]:
    from rclpy.serialization import deserialize_message

    cls = bag_io.message_class('srm_interfaces/msg/FlightSummary')
    reader = bag_io.open_reader(path)
    try:
        raws = [raw for _, _, raw in bag_io.iter_raw(reader, ['/flight/summary'])]
    finally:
        reader.close()
    assert raws, f'{path}: no /flight/summary'
    msg = deserialize_message(raws[-1], cls)
    # NaN (no reference trajectory) compares unequal to itself: compare it as text
    values = {f: getattr(msg, f) for f in msg.get_fields_and_field_types() if f != 'header'}
    return {f: 'nan' if isinstance(v, float) and math.isnan(v) else v for f, v in values.items()}


#: A defect over Fast DDS 2.14's TCP + TLS transport, not understood yet: one node of the graph
#: (the stand's recorder twice, the control room's flight once) is not discovered within the
#: start-up barrier's 30 s ("start-up barrier: not ready after 30 s: recorder not up"). It hit
#: the first attempt of one of the three TLS graph tests in 3 of 4 full CI runs on 2026-12-24
#: (parallel tests). Here it hit 1 of 97 runs of these tests alone: idle, under two or six busy
#: loops plus disk writes, two test files in parallel, the whole suite. Fast DDS logs no
#: warning about it. The product says so in one line and exits 1. Every test that runs a TLS
#: graph runs it again, at most twice, on exactly that failure; it fails on any other failure
#: and on a third one.
TLS_DISCOVERY_RETRY = pytest.mark.flaky(reruns=2, only_rerun=[r'start-up barrier: not ready after \d+ s'])


@pytest.mark.parametrize('tls', [False, pytest.param(True, marks=TLS_DISCOVERY_RETRY)], ids=['udp', 'tls'])
def test_full_graph_split_matches_one_host(lab3: Lab, tmp_path: Path, tls: bool) -> None:
    """Replay + recorder on the stand host, analysis + flight in the control room: the same
    recorded counts and the same flight summary as the whole graph on one host (local mode);
    over UDP, and over TCP + TLS (``--tls``)."""
    if not BAG.exists():
        pytest.skip(f'{BAG} not generated')
    (a, b, _), (addr_a, _, _) = lab3.hosts, lab3.addrs
    base = ['--bag', str(BAG), '--rate', '0']
    # one host, default local mode
    one = _Launcher(None, [*base, '--record', str(tmp_path / 'one')], tmp_path / 'one.log', dict(os.environ))
    try:
        one.wait_for('replay finished', 180)
        one.wait_for('impact: range', 120)  # the summary is flown from the whole thrust record
        time.sleep(2.0)
    finally:
        one.stop()
    # split over two namespaces through the discovery server in A
    env = dict(os.environ)
    lab = ['--network', 'lab', '--discovery-server', f'{addr_a}:11811']
    ks = None
    if tls:
        ks = _keystore(tmp_path / 'ks', [f'/srm/{n}' for n in ('replay', 'recorder', 'analysis', 'flight',
                                                               'discovery_server')])
        lab += ['--tls', str(ks)]
    server = _discovery_server(a, addr_a, tmp_path / 'ds.log', env, tls=ks)
    control = stand = None
    try:
        time.sleep(1.0)
        control = _Launcher(b, [*lab, '--no-replay', '--no-record'], tmp_path / 'control.log', env)
        stand = _Launcher(a, [*lab, *base, '--no-analysis', '--no-flight',
                              '--record', str(tmp_path / 'split'),
                              # the barrier also waits for the control room's readiness reports
                              '--', '-p', 'graph_wait_nodes:=[recorder,analysis_node,flight]'],
                          tmp_path / 'stand.log', env)
        stand.wait_for('replay finished', 180)
        control.wait_for('impact: range', 120)  # then the summary travels to the stand's recorder
        time.sleep(2.0)
    finally:
        for launcher in (stand, control):
            if launcher is not None:
                launcher.stop()
        _stop([], server)
    if tls:
        assert 'TCP + TLS' in (tmp_path / 'ds.log').read_text()
    c_one, c_split = _counts(tmp_path / 'one'), _counts(tmp_path / 'split')
    for topic in _DETERMINISTIC:
        assert c_split.get(topic) == c_one.get(topic), (topic, c_split.get(topic), c_one.get(topic))
    assert c_one['/stand/pressure/block'] == _counts(BAG)['/stand/pressure/block']
    assert c_one.get('/flight/summary'), 'the one-host run has no /flight/summary (a flight node problem)'
    assert _summary(tmp_path / 'split') == _summary(tmp_path / 'one')


# ---------------------------------------------------------------------------------------------
# lab mode with mutual TLS (--tls): what the wheels can do instead of DDS Security
# ---------------------------------------------------------------------------------------------


def _keystore(path: Path, enclaves: list[str]) -> Path:
    from srm_stand import security

    security.create_keystore(path, domain=int(os.environ['ROS_DOMAIN_ID']))
    for name in enclaves:
        security.create_enclave(path, name)
    return path


def _sensors(path: Path) -> set[str]:
    """sensor_id of every /stand/pressure/block message of a bag."""
    from rclpy.serialization import deserialize_message

    cls = bag_io.message_class('srm_interfaces/msg/SampleBlock')
    reader = bag_io.open_reader(path)
    try:
        return {deserialize_message(raw, cls).sensor_id
                for _, _, raw in bag_io.iter_raw(reader, ['/stand/pressure/block'])}
    finally:
        reader.close()


def _tls_run(lab: Lab, tmp_path: Path, *, intruders: bool) -> tuple[int, dict[str, str]]:
    """Stand A: TLS discovery server + ``srm run --tls`` (replay + recorder); control room B: a
    recorder (``recorder_ctl``); with ``intruders``, three on host C that know the server's
    address (a plain lab-mode client, a Fast DDS client over TCP without TLS, one with a
    certificate of another keystore), each publishing forged blocks and subscribing.
    Returns (blocks recorded on B, each intruder's last line)."""
    (a, b, c), (addr_a, _, addr_c) = lab.hosts, lab.addrs
    ks = _keystore(tmp_path / 'ks', ['/srm/replay', '/srm/recorder', '/srm/discovery_server'])
    foreign = _keystore(tmp_path / 'foreign', ['/srm/recorder'])
    server = f'{addr_a}:11811'
    env = dict(os.environ, SRM_NETWORK='lab', SRM_DISCOVERY_SERVER=server, SRM_TLS=str(ks))
    py = sys.executable
    ds = _discovery_server(a, addr_a, tmp_path / 'ds.log', env, tls=ks)
    # intruder profiles, written the way the nodes' are, then disarmed
    good = network.tls_profile_xml(addr_c, (addr_a, 11811), ks, '/srm/recorder')
    no_tls = tmp_path / 'no_tls.xml'
    no_tls.write_text(re.sub(r'<tls>.*?</tls>', '', good, flags=re.S))
    other = tmp_path / 'other_ca.xml'
    other.write_text(network.tls_profile_xml(addr_c, (addr_a, 11811), foreign, '/srm/recorder'))
    profile_env = {**_intruder_env(None), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT'}
    who = {'udp_client': _intruder_env(server),
           'tcp_no_tls': {**profile_env, 'FASTRTPS_DEFAULT_PROFILES_FILE': str(no_tls)},
           'other_ca': {**profile_env, 'FASTRTPS_DEFAULT_PROFILES_FILE': str(other)}} if intruders else {}
    procs: list[subprocess.Popen[bytes]] = []
    stand = None
    try:
        time.sleep(1.5)
        # node names are unique in the graph: the stand's barrier checks 'recorder' by name
        rec_b = _in_ns(b, [py, '-m', 'srm_stand.recorder_node', '--ros-args', '-r', '__node:=recorder_ctl',
                           '-p', 'topics:=[/stand/pressure/block]', '-p', f'output:={tmp_path / "rec_b"}'],
                       tmp_path / 'rec_b.log', {**env, 'SRM_ENCLAVE': '/srm/recorder'})
        procs.append(rec_b)
        for name, ienv in who.items():
            procs.append(_in_ns(c, [py, '-c', INTRUDER, '20'], tmp_path / f'{name}.log', ienv))
        time.sleep(3.0)
        args = ['--network', 'lab', '--discovery-server', server, '--tls', str(ks), '--bag', str(BAG),
                '--rate', '1', '--no-analysis', '--no-flight', '--record', str(tmp_path / 'rec_a'),
                '--', '-p', 'graph_wait_nodes:=[recorder,recorder_ctl]']  # and the control room's
        stand = _Launcher(a, args, tmp_path / 'stand.log', env)
        stand.wait_for('replay finished', 120)
        assert all(p.poll() is None for p in procs[1:]), 'an intruder ended before the replay did'
        for p in procs[1:]:
            assert p.wait(timeout=60) == 0
        time.sleep(1.0)
    finally:
        if stand is not None:
            stand.stop()
        _stop(procs, ds)
    assert 'TCP + TLS' in (tmp_path / 'ds.log').read_text()
    assert _counts(tmp_path / 'rec_a')['/stand/pressure/block'] == _counts(BAG)['/stand/pressure/block']
    lines = {name: _intruder_result(tmp_path / f'{name}.log') for name in who}
    return _counts(tmp_path / 'rec_b').get('/stand/pressure/block', 0), lines


@TLS_DISCOVERY_RETRY
def test_tls_graph_over_two_hosts(lab3: Lab, tmp_path: Path) -> None:
    """`--network lab --tls KS` (TCP + TLS, certificates of the keystore): the control room's
    recorder gets every block of the stand's replay. (It used to miss the first ones: its
    subscription came after the barrier, which now waits for the topics a recorder is going to
    subscribe to, and for the replay's data-path probe to reach every subscriber.)"""
    if not BAG.exists():
        pytest.skip(f'{BAG} not generated')
    got, _ = _tls_run(lab3, tmp_path, intruders=False)
    assert got == _counts(BAG)['/stand/pressure/block']


@TLS_DISCOVERY_RETRY
def test_tls_intruders_receive_and_inject_nothing(lab3: Lab, tmp_path: Path) -> None:
    """With `--tls`, three intruders that know the server's address (no TLS over UDP, TCP
    without TLS, a certificate of another keystore) receive no block, and none of their forged
    blocks is recorded: the control room holds at most the bag's blocks, all of them real."""
    if not BAG.exists():
        pytest.skip(f'{BAG} not generated')
    got, lines = _tls_run(lab3, tmp_path, intruders=True)
    assert 0 < got <= _counts(BAG)['/stand/pressure/block']
    assert _sensors(tmp_path / 'rec_b') == _sensors(BAG)  # not one 'intruder' block
    for name, last in lines.items():
        received, published = (int(x) for x in re.findall(r'\d+', last))
        assert published > 100 and received == 0, (name, last)
