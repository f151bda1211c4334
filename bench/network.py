"""Block-to-verdict latency across two network namespaces (lab mode) versus one host (local mode).

Run as root: ``python bench/network.py [--seconds 20]`` (in the env). Creates two network
namespaces joined by a veth pair (10.203.0.1 and 10.203.0.2, inside the namespaces only; each
with its own /dev/shm, so nothing crosses by shared memory), starts ``srm discovery-server``
and the bench driver in A and the real ``srm_analysis.analysis_node`` in B; the driver
publishes 10 ms SampleBlocks of 20 kHz pressure at live pace and, for every
``/analysis/status``, takes the time from publishing the block that completed the frame to
receiving the verdict (both DDS hops, over UDP on the veth pair; then again over TCP + TLS,
``--tls`` with a fresh keystore). The same is then measured on one host in the default local
mode. Writes the ``network`` section of docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import array
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_line, update_section

from srm_stand import network, security

FS = 20000.0
BLOCK = 200
N = 4096
ADDR_A, ADDR_B = '10.203.0.1', '10.203.0.2'


def driver(seconds: float) -> int:
    """Inside the bench's namespace: publish blocks, time the statuses; prints JSON latencies (s)."""
    from srm_stand.network import configure_process

    configure_process()
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from srm_interfaces.msg import FiringInfo, InstabilityStatus, SampleBlock

    rclpy.init()
    node = rclpy.create_node('network_latency_bench')
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(SampleBlock, '/stand/pressure/block', qos)
    # as a stand does (replay, acquisition): the analysis node waits up to firing_wait for it
    firing_pub = node.create_publisher(FiringInfo, '/stand/firing', QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    firing = FiringInfo()
    firing.motor, firing.scenario = 'sprm01', 'bench_network'
    firing_pub.publish(firing)
    received: list[tuple[float, int, float]] = []

    def on_status(m: InstabilityStatus) -> None:
        received.append((time.perf_counter(), int(m.frame_index), m.time))

    node.create_subscription(InstabilityStatus, '/analysis/status', on_status, qos)
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline and (pub.get_subscription_count() == 0
                                           or node.count_publishers('/analysis/status') == 0):
        rclpy.spin_once(node, timeout_sec=0.05)
    rclpy.spin_once(node, timeout_sec=1.0)
    rng = np.random.default_rng(0)
    n_blocks = round(seconds * FS / BLOCK)
    sent = np.zeros(n_blocks)
    t = np.arange(BLOCK) / FS
    period = BLOCK / FS
    start = time.perf_counter() + 0.1
    for k in range(n_blocks):
        due = start + k * period
        while (now := time.perf_counter()) < due:
            rclpy.spin_once(node, timeout_sec=due - now)
        x = 1e7 + 2e5 * np.sin(2 * np.pi * 260.0 * (t + k * period)) + 2e4 * rng.standard_normal(BLOCK)
        m = SampleBlock()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(round(k * period * 1e9), 1_000_000_000)
        m.sensor_id, m.quantity, m.unit = 'p_head', 'pressure', 'Pa'
        m.sample_rate = FS
        m.first_index = k * BLOCK
        m.samples = array.array('d', x.tobytes())
        sent[k] = time.perf_counter()
        pub.publish(m)
    end = time.perf_counter() + 2.0
    while time.perf_counter() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_node()
    rclpy.shutdown()
    lat = []
    for t_recv, frame, t_frame in received:
        if frame < 0:
            continue
        k = (round(t_frame * FS) + N // 2 - 1) // BLOCK  # the block holding the frame's last sample
        if 0 <= k < n_blocks and sent[k] > 0:
            lat.append(t_recv - sent[k])
    print(json.dumps({'latency_s': lat, 'expected': (n_blocks * BLOCK - N) // 1024 + 1}))
    if os.environ.get('SRM_BENCH_NETWORK_TRACE'):
        print('trace', ' '.join(f'{x * 1e3:.1f}' for x in lat), file=sys.stderr)
    return 0


def _ip(*args: str) -> None:
    subprocess.run(['ip', *args], check=True, capture_output=True, timeout=10)


def _in_ns(ns: str | None, args: list[str], shm: Path | None, env: dict[str, str], **kw: object,
           ) -> subprocess.Popen[str]:
    if ns is None:
        return subprocess.Popen(args, env=env, text=True, **kw)  # type: ignore[call-overload]
    shm.mkdir(exist_ok=True)  # type: ignore[union-attr]
    cmd = ['ip', 'netns', 'exec', ns, 'unshare', '-m', '--propagation', 'private', 'sh', '-c',
           'mount --bind "$0" /dev/shm && exec "$@"', str(shm), *args]
    return subprocess.Popen(cmd, env=env, text=True, **kw)  # type: ignore[call-overload]


def measure(seconds: float, ns_a: str | None, ns_b: str | None, work: Path, env: dict[str, str]) -> dict:
    """Latencies of one graph; with ``SRM_TLS`` in ``env`` the bench driver presents the enclave
    ``/srm/replay`` and the analysis node ``/srm/analysis``."""
    py = sys.executable
    env_a, env_b = dict(env), dict(env)
    if env.get('SRM_TLS'):
        env_a['SRM_ENCLAVE'], env_b['SRM_ENCLAVE'] = '/srm/replay', '/srm/analysis'
    analysis = _in_ns(ns_b, [py, '-m', 'srm_analysis.analysis_node', '--ros-args', '-p', 'idle_timeout:=0.0',
                             '-p', 'reference:=none'], work / f'shm_{ns_b}', env_b,
                      stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    try:
        bench = _in_ns(ns_a, [py, __file__, '--driver', '--seconds', str(seconds)], work / f'shm_{ns_a}',
                       env_a, stdout=subprocess.PIPE)
        out, _ = bench.communicate(timeout=seconds + 120)
    finally:
        analysis.send_signal(signal.SIGINT)
        try:
            analysis.wait(timeout=15)
        except subprocess.TimeoutExpired:
            analysis.kill()
    return json.loads(out.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    """Run the three graphs and write the ``network`` section."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--seconds', type=float, default=20.0)
    parser.add_argument('--driver', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.driver:
        return driver(args.seconds)
    import tempfile

    os.environ.setdefault('ROS_DOMAIN_ID', str(60 + os.getpid() % 30))
    tag = str(os.getpid())[-6:]
    a, b = f'srmbA{tag}', f'srmbB{tag}'
    results = {}
    with tempfile.TemporaryDirectory(prefix='srm-bench-net-') as tmp:
        work = Path(tmp)
        try:
            _ip('netns', 'add', a)
            _ip('netns', 'add', b)
            _ip('link', 'add', f'ba{tag}', 'type', 'veth', 'peer', 'name', f'bb{tag}')
            _ip('link', 'set', f'ba{tag}', 'netns', a)
            _ip('link', 'set', f'bb{tag}', 'netns', b)
            for ns, dev, addr in ((a, f'ba{tag}', ADDR_A), (b, f'bb{tag}', ADDR_B)):
                _ip('-n', ns, 'addr', 'add', f'{addr}/24', 'dev', dev)
                _ip('-n', ns, 'link', 'set', 'lo', 'up')
                _ip('-n', ns, 'link', 'set', dev, 'up')
            lab_env = dict(os.environ, SRM_NETWORK='lab', SRM_DISCOVERY_SERVER=f'{ADDR_A}:11811')
            ks = work / 'ks'
            security.create_keystore(ks, domain=int(os.environ['ROS_DOMAIN_ID']))
            for enclave in ('/srm/replay', '/srm/analysis', network.SERVER_ENCLAVE):
                security.create_enclave(ks, enclave)
            for name, env, extra in (('lab: two namespaces over veth (UDP)', lab_env, []),
                                     ('lab --tls: two namespaces over veth (TCP + TLS)',
                                      {**lab_env, 'SRM_TLS': str(ks)}, ['--tls', str(ks)])):
                server = _in_ns(a, [sys.executable, '-m', 'srm_stand.cli', 'discovery-server', '--listen',
                                    ADDR_A, *extra], work / f'shm_{a}', env, stdout=subprocess.DEVNULL)
                try:
                    time.sleep(1.0)
                    results[name] = measure(args.seconds, a, b, work, env)
                finally:
                    server.send_signal(signal.SIGINT)
                    server.wait(timeout=10)
        finally:
            subprocess.run(['ip', 'netns', 'del', a], check=False, capture_output=True)
            subprocess.run(['ip', 'netns', 'del', b], check=False, capture_output=True)
        local_env = {k: v for k, v in os.environ.items()
                     if k not in ('SRM_NETWORK', 'SRM_DISCOVERY_SERVER', 'SRM_TLS')}
        results['local: one host (SHM + loopback)'] = measure(args.seconds, None, None, work, local_env)
    rows = []
    for name, res in results.items():
        ms = np.array(res['latency_s']) * 1e3
        rows.append(f'| {name} | {len(ms)} of {res["expected"]} | {np.median(ms):.2f} | '
                    f'{np.percentile(ms, 99):.2f} | {ms.max():.2f} |')
    load = os.getloadavg()[0]
    body = '\n'.join([
        '## Block-to-verdict latency across the network (`bench/network.py`)', '',
        machine_line() + f' Load average at the end {load:.1f} (2 cores shared by several engineers).',
        f'Command: `sudo -E python bench/network.py --seconds {args.seconds:g}`', '',
        f'20 kHz pressure in 10 ms SampleBlocks published at live pace for {args.seconds:g} s by the bench '
        'process; `srm_analysis.analysis_node` (defaults) in another process; latency = `/analysis/status` '
        'received by the bench - publication of the block that completed the frame (both DDS hops). '
        'Lab: bench + `srm discovery-server` in namespace A, analysis in namespace B, veth pair, each '
        'namespace with its own /dev/shm; `--tls`: the same over TCP + TLS with the certificates of a '
        'fresh keystore (enclaves /srm/replay, /srm/analysis). Local: both on this host in the '
        'default mode. Statuses: verdicts received of those the blocks make. The bench publishes '
        '`/stand/firing` first, as a stand does (the analysis node holds blocks up to `firing_wait` '
        'for it).', '',
        '| graph | statuses | median, ms | p99, ms | max, ms |', '|---|---|---|---|---|', *rows, '',
        'The medians compare the transports; p99 and max follow the CPU load of the run (other '
        'processes pre-empt the publisher, the analysis or the receiver), not the network mode.'])
    update_section('network', body)
    print(body)
    return 0


if __name__ == '__main__':
    sys.exit(main())
