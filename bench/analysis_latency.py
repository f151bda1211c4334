"""Live latency: block publication to status reception, across processes over DDS; and the
detection delay of instability zones with their refined edges.

Run: ``python bench/analysis_latency.py [--seconds 20] [--sample-rate 20000]`` (in the env).
Starts the real ``srm_analysis.analysis_node`` in a child process, publishes 10 ms
SampleBlocks of pressure at live pace from this process (reliable, depth 100), and for
every ``/analysis/status`` of a frame takes the time from publishing the block that
completed the frame (the block holding the frame's last sample) to receiving the status
here. This is an upper bound of "block arrival to status publication": it includes both
DDS hops. The signal holds a 260 Hz zone (logistic growth at 150 /s to 8 % p2p/mean, 0.5 s
hold, decay at 80 /s) every 2 s: the events close during the run, so the refinement at
close (srm_analysis.envelope) is inside the measured latencies. Detection delay = wall time
the first non-STABLE status of a zone arrives - wall time the sample where the zone's
envelope crosses 2 % was published; edge error = refined event start/end - true crossing.
Writes the ``analysis_latency`` section of docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import array
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine_line, update_section

FS = 20000.0
ZONE_EVERY, ZONE_START, HOLD, GROWTH, DECAY, LIMIT, A0 = 2.0, 0.6, 0.5, 150.0, 80.0, 0.08, 0.002


def envelope(t: np.ndarray) -> np.ndarray:
    """p2p/mean of the zones at record times ``t``: logistic growth, hold, exponential decay."""
    tau = np.mod(t, ZONE_EVERY) - ZONE_START
    c = LIMIT / A0 - 1.0
    grow = LIMIT / (1.0 + c * np.exp(-GROWTH * np.clip(tau, 0.0, HOLD)))
    return np.where(tau < 0, 0.0, grow * np.exp(-DECAY * np.maximum(tau - HOLD, 0.0)))


def crossings(thr: float, seconds: float) -> list[tuple[float, float]]:
    """True (start, end) where the zones' envelope crosses ``thr``."""
    t = np.arange(0.0, seconds, 1e-5)
    above = envelope(t) >= thr
    d = np.diff(above.astype(np.int8))
    starts, ends = t[1:][d == 1], t[1:][d == -1]
    return list(zip(starts, ends, strict=False))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--seconds', type=float, default=20.0)
    parser.add_argument('--sample-rate', type=float, default=FS, help='Hz (default 20000)')
    args = parser.parse_args(argv)
    fs = args.sample_rate
    from srm_analysis.pipeline import AnalysisConfig

    rated, _ = AnalysisConfig().for_rate(fs)
    N, HOP = rated.window_length, rated.hop
    BLOCK = round(0.01 * fs)
    os.environ.setdefault('ROS_DOMAIN_ID', str(60 + os.getpid() % 30))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from srm_interfaces.msg import FiringInfo, InstabilityEvent, InstabilityStatus, SampleBlock

    node_proc = subprocess.Popen(
        [
            sys.executable,
            '-m',
            'srm_analysis.analysis_node',
            '--ros-args',
            '-p',
            'idle_timeout:=0.0',
            '-p',
            'reference:=none',
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.STDOUT,
    )
    rclpy.init()
    node = rclpy.create_node('analysis_latency_bench')
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(SampleBlock, '/stand/pressure/block', qos)
    # /stand/firing first, latched, as the replay and the acquisition node publish it: without
    # it the node holds the first blocks for up to firing_wait (0.5 s) waiting for the firing,
    # and the first statuses come that much late
    latched = QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
    )
    firing_pub = node.create_publisher(FiringInfo, '/stand/firing', latched)
    firing_pub.publish(FiringInfo(description='analysis_latency bench (no motor)'))
    received: list[tuple[float, int]] = []

    def on_status(msg: InstabilityStatus) -> None:
        received.append((time.perf_counter(), int(msg.frame_index), msg.time))

    node.create_subscription(InstabilityStatus, '/analysis/status', on_status, qos)
    events: list[tuple[float, float, float]] = []  # start, end, detect_start
    flagged: list[tuple[float, float]] = []  # (wall time received, record time) of level rises
    last_level = [0]

    def on_status_level(msg: InstabilityStatus) -> None:
        if msg.frame_index >= 0:
            if msg.level > 0 and last_level[0] == 0:
                flagged.append((time.perf_counter(), msg.time))
            last_level[0] = msg.level

    def on_event(msg: InstabilityEvent) -> None:
        events.append((msg.start, msg.end, msg.detect_start))

    node.create_subscription(InstabilityStatus, '/analysis/status', on_status_level, qos)
    events_qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(InstabilityEvent, '/analysis/events', on_event, events_qos)
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline and (
        pub.get_subscription_count() == 0
        or firing_pub.get_subscription_count() == 0
        or node.count_publishers('/analysis/status') == 0
    ):
        rclpy.spin_once(node, timeout_sec=0.05)
    rclpy.spin_once(node, timeout_sec=1.0)
    rng = np.random.default_rng(0)
    n_blocks = round(args.seconds * fs / BLOCK)
    sent = np.zeros(n_blocks)
    t = np.arange(BLOCK) / fs
    period = BLOCK / fs
    start = time.perf_counter() + 0.1
    for k in range(n_blocks):
        due = start + k * period
        while True:
            now = time.perf_counter()
            if now >= due:
                break
            rclpy.spin_once(node, timeout_sec=due - now)
        tk = t + k * period
        x = 1e7 * (1.0 + 0.5 * envelope(tk) * np.sin(2 * np.pi * 260.0 * tk)) + 2e4 * rng.standard_normal(
            BLOCK
        )
        m = SampleBlock()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(round(k * period * 1e9), 1_000_000_000)
        m.sensor_id, m.quantity, m.unit = 'p_head', 'pressure', 'Pa'
        m.sample_rate = fs
        m.first_index = k * BLOCK
        m.samples = array.array('d', x.tobytes())
        sent[k] = time.perf_counter()
        pub.publish(m)
    end = time.perf_counter() + 2.0
    while time.perf_counter() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    node_proc.send_signal(signal.SIGINT)
    try:
        node_proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        node_proc.kill()
    node.destroy_node()
    rclpy.shutdown()

    lat = []
    for t_recv, frame, t_frame in received:
        if frame < 0:
            continue
        last_sample = round(t_frame * fs) + N // 2 - 1
        k = last_sample // BLOCK
        if 0 <= k < n_blocks and sent[k] > 0:
            lat.append(t_recv - sent[k])
    lat_ms = np.array(lat) * 1e3
    expected = (n_blocks * BLOCK - N) // HOP + 1
    med, p99, mx = np.median(lat_ms), np.percentile(lat_ms, 99), lat_ms.max()
    truth = [c for c in crossings(0.05, args.seconds) if c[1] < args.seconds - 0.3]
    truth2 = [c for c in crossings(0.02, args.seconds) if c[1] < args.seconds - 0.3]
    delays, e_start, e_end = [], [], []
    for (s2, _e2), (s5, e5) in zip(truth2, truth, strict=False):
        k = round(s2 * fs) // BLOCK
        first = [w for w, tr in flagged if tr >= s2 - 0.3 and w >= sent[k]]
        if first and sent[k] > 0:
            delays.append((first[0] - sent[k]) * 1e3)
        match = [ev for ev in events if abs(ev[0] - s5) < 0.2]
        if match:
            e_start.append((match[0][0] - s5) * 1e3)
            e_end.append((match[0][1] - e5) * 1e3)
    delays_a = np.array(delays) if delays else np.array([np.nan])
    es = np.abs(np.array(e_start)) if e_start else np.array([np.nan])
    ee = np.abs(np.array(e_end)) if e_end else np.array([np.nan])
    body = '\n'.join(
        [
            '## Live analysis latency (`bench/analysis_latency.py`)',
            '',
            machine_line(),
            f'Command: `python bench/analysis_latency.py --seconds {args.seconds:g} --sample-rate {fs:g}`',
            f'Load average during the run: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores '
            '(shared machine).',
            '',
            f'{fs / 1e3:g} kHz pressure in 10 ms SampleBlocks published at live pace for {args.seconds:g} s '
            'from the bench process, a 260 Hz zone (growth 150 /s to 8 % p2p/mean, 0.5 s hold, decay 80 /s) '
            'every 2 s; '
            f'`srm_analysis.analysis_node` in its own process (defaults: window 0.2048 s = {N} samples, hop '
            f'0.0512 s = {HOP}, spectra published too); latency = status received by the bench - publication '
            'of the block that completed the frame (both DDS hops included; the frames that close an event '
            'include its refinement).',
            '',
            '| statuses | median, ms | p99, ms | max, ms |',
            '|---|---|---|---|',
            f'| {len(lat_ms)} of {expected} | {med:.2f} | {p99:.2f} | {mx:.2f} |',
            '',
            f'Targets: median < 5 ms **{"met" if med < 5 else "NOT met"}**, p99 < 20 ms '
            f'**{"met" if p99 < 20 else "NOT met"}**.',
            '',
            f'Detection delay (first non-STABLE status received - publication of the sample where the '
            f'envelope crosses 2 %), {len(delays)} zones: median {np.nanmedian(delays_a):.0f} ms, max '
            f'{np.nanmax(delays_a):.0f} ms. Refined edges of the {len(e_start)} events (published at close) '
            f'against the 5 % crossings: start within {np.nanmax(es):.1f} ms, end within '
            f'{np.nanmax(ee):.1f} ms '
            f'(target max(10 ms, one period)).',
        ]
    )
    update_section('analysis_latency' if fs == FS else f'analysis_latency_{fs / 1e3:g}k', body)
    print(body)
    return 0


if __name__ == '__main__':
    sys.exit(main())
