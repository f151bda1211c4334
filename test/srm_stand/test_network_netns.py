"""Lab mode across two Linux network namespaces joined by a veth pair (10.203.0.0/24, inside the
namespaces only): the graph split over two "hosts" delivers every block of a shipped firing.

Each namespace gets its own /dev/shm (a private mount namespace), so nothing crosses by shared
memory: the blocks travel over UDP on the veth pair, found through the discovery server.
Skipped when network namespaces cannot be created (not root, no ``ip``, a container without
CAP_NET_ADMIN).
"""

from __future__ import annotations

import os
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


@pytest.fixture
def namespaces() -> Iterator[tuple[str, str]]:
    """Two namespaces ``srmA<pid>``/``srmB<pid>`` joined by a veth pair; removed afterwards."""
    if shutil.which('ip') is None or shutil.which('unshare') is None:
        pytest.skip('ip (iproute2) or unshare not installed')
    tag = str(os.getpid())[-6:]
    a, b = f'srmA{tag}', f'srmB{tag}'
    res = _ip('netns', 'add', a)
    if res.returncode != 0:
        pytest.skip(f'ip netns not permitted here: {res.stderr.strip()}')
    try:
        _ip('netns', 'add', b)
        steps = [('link', 'add', f'va{tag}', 'type', 'veth', 'peer', 'name', f'vb{tag}'),
                 ('link', 'set', f'va{tag}', 'netns', a), ('link', 'set', f'vb{tag}', 'netns', b),
                 ('-n', a, 'addr', 'add', f'{ADDR_A}/24', 'dev', f'va{tag}'),
                 ('-n', b, 'addr', 'add', f'{ADDR_B}/24', 'dev', f'vb{tag}'),
                 ('-n', a, 'link', 'set', 'lo', 'up'), ('-n', b, 'link', 'set', 'lo', 'up'),
                 ('-n', a, 'link', 'set', f'va{tag}', 'up'), ('-n', b, 'link', 'set', f'vb{tag}', 'up')]
        for step in steps:
            res = _ip(*step)
            if res.returncode != 0:
                pytest.skip(f'ip {" ".join(step)}: {res.stderr.strip()}')
        yield a, b
    finally:
        _ip('netns', 'del', a)
        _ip('netns', 'del', b)


def _in_ns(ns: str, args: list[str], log: Path, env: dict[str, str]) -> subprocess.Popen[bytes]:
    """``args`` inside namespace ``ns``, with the /dev/shm of that "host" (a folder of its own,
    bind-mounted in a private mount namespace; exec chain: the pid is the program's)."""
    shm = log.parent / f'shm_{ns}'
    shm.mkdir(exist_ok=True)
    cmd = 'mount --bind "$0" /dev/shm && exec "$@"'
    return subprocess.Popen(['ip', 'netns', 'exec', ns, 'unshare', '-m', '--propagation', 'private',
                             'sh', '-c', cmd, str(shm), *args], stdout=log.open('wb'),
                            stderr=subprocess.STDOUT, env=env)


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
    server = _in_ns(a, [py, '-m', 'srm_stand.cli', 'discovery-server', '--listen', ADDR_A],
                    tmp_path / 'ds.log', env)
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
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
        server.send_signal(signal.SIGINT)
        server.wait(timeout=10)
    expected = _counts(BAG)
    for name in ('rec_a', 'rec_b'):
        got = _counts(tmp_path / name)
        log = (tmp_path / f'{name}.log').read_text()[-2000:]
        assert got == expected, f'{name}: {got} != {expected}\n{log}'
    for pid, entries in sockets.items():
        udp = {e.address for e in entries if e.protocol.startswith('udp')}
        assert udp and udp <= {ADDR_A, ADDR_B}, (pid, udp)
