"""Live-acquisition targets of issue 12: TCP into the graph, ingest into the recorder, UDP loss.

Run: ``python bench/daq.py`` (in the env; the graph part lasts ``--duration`` s, default 600 =
the issue's 10 minutes). Writes the ``daq`` section of docs/benchmarks.md.

1. **Graph**: 8 pressure channels x 100 kHz float32 streamed at live pace over TCP loopback
   (``srm_stand.daq.DaqSender``, 10 ms frames) into ``srm run --source`` with the analysis
   node (every channel) and the recorder. Zero loss = the acquisition node's counters (every
   sample received, no gap, no lost frame) and the recorder's message count = blocks
   published. Block arrival to verdict: for each ``/analysis/status`` (received by a probe
   in this process) the block that completed its frame (the one holding sample
   ``centre + L - 1``, ``L`` = half the analysis window: the frame's last sample); latency =
   status receipt - the time the DAQ sent that block's last sample (the whole chain: socket,
   acquisition node, DDS, analysis), and separately - the time the acquisition node published
   it (its ``timing_file``). Memory: RSS of every node process every 5 s.
2. **Ingest alone**: 16 channels x R float32 into ``srm run --source --no-analysis
   --no-flight`` (acquisition + recorder), R = 200 kHz, then higher until a run loses a
   sample or the sender cannot keep live pace; the largest clean R is the maximum
   sustained rate.
3. **UDP**: 8 x 100 kHz over UDP with 1 % of the DATA frames deliberately not sent; the
   counted lost frames and samples must equal the dropped ones (plus any the kernel
   dropped, ``/proc/net/snmp`` RcvbufErrors, reported separately).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import random
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import cpu_speed_ms, machine_line, update_section

from srm_stand.daq import ChannelSpec, DaqSender

os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(101, 200)))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
ROOT = Path(__file__).resolve().parents[1]


def _port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def _signal(n_ch: int, fs: float, seconds: float = 1.0) -> np.ndarray:
    """A periodic second of chamber pressure: 5 MPa, a 260 Hz mode, noise (float32)."""
    rng = np.random.default_rng(1)
    t = np.arange(round(fs * seconds)) / fs
    base = 5e6 + 2e5 * np.sin(2 * np.pi * 260 * t)
    return np.column_stack([base + rng.normal(0, 2e4, t.size) for _ in range(n_ch)]).astype(np.float32)


class Graph:
    """``srm run --source`` in a child process."""

    def __init__(
        self, port: int, out: Path, args: list[str], params: dict[str, object],
        analysis: dict[str, object] | None = None,
    ) -> None:
        out.mkdir(parents=True, exist_ok=True)
        pfile = out / 'params.yaml'
        text = 'acquire_node:\n  ros__parameters:\n' + ''.join(
            f'    {k}: {json.dumps(v)}\n' for k, v in params.items())
        if analysis:
            text += 'analysis_node:\n  ros__parameters:\n' + ''.join(
                f'    {k}: {json.dumps(v)}\n' for k, v in analysis.items())
        pfile.write_text(text)
        self.log = (out / 'graph.log').open('w')
        self.proc = subprocess.Popen(
            [
                sys.executable,
                '-m',
                'srm_stand.cli',
                'run',
                '--source',
                f'tcp://127.0.0.1:{port}',
                '--record',
                str(out / 'rec'),
                '--params-file',
                str(pfile),
                *args,
            ],
            stdout=self.log,
            stderr=subprocess.STDOUT,
            cwd=ROOT,
        )
        self.path = out / 'graph.log'

    def wait_ready(self, timeout: float = 120.0) -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if 'acquiring from' in self.path.read_text():
                return
            if self.proc.poll() is not None:
                break
            time.sleep(0.2)
        raise RuntimeError('graph did not start:\n' + self.path.read_text()[-3000:])

    def _nodes(self) -> dict[str, object]:
        """Node name -> its psutil process (``node_boot MODULE`` children of the launcher)."""
        import psutil

        out = {}
        try:
            for child in psutil.Process(self.proc.pid).children(recursive=True):
                cmd = child.cmdline()
                module = next((c for c in cmd if c.endswith('_node') and '.' in c), '')
                for name in ('acquire_node', 'analysis_node', 'recorder_node'):
                    if module.endswith(name):
                        out[name] = child
        except psutil.Error:
            pass
        return out

    def _per_node(self, get: Callable[[Any], float]) -> dict[str, float]:
        import psutil

        out = {}
        for name, proc in self._nodes().items():
            with contextlib.suppress(psutil.Error):
                out[name] = get(proc)
        return out

    def rss(self) -> dict[str, float]:
        """Resident memory of each node process, MB."""
        return self._per_node(lambda proc: proc.memory_info().rss / 1e6)

    def cpu(self) -> dict[str, float]:
        """CPU time (user + system, all threads) of each node process so far, s."""
        return self._per_node(lambda proc: sum(proc.cpu_times()[:2]))

    def stop(self) -> int:
        self.proc.send_signal(signal.SIGINT)
        try:
            return self.proc.wait(timeout=120)
        finally:
            self.log.close()


def _send(
    url: str,
    n_ch: int,
    fs: float,
    seconds: float,
    *,
    frame: float = 0.01,
    drop: set[int] | None = None,
    samples: np.ndarray | None = None,
) -> dict[str, float]:
    """Stream at live pace; returns sent counts and the sender's lag behind the schedule."""
    chans = [ChannelSpec(f'p_{k}', 'pressure', 'Pa', fs, dtype='float32') for k in range(n_ch)]
    data = _signal(n_ch, fs) if samples is None else samples
    n = round(frame * fs)
    frames = round(seconds / frame)
    tx = DaqSender(url, chans, motor='sprm01', propellant='dbp01', grain_temperature=288.0, scenario='bench')
    t0_ns = time.time_ns()
    start = time.monotonic()
    max_lag = 0.0
    # when each frame was handed to the socket (time.time_ns()): the frame's arrival
    done_ns = np.zeros(frames, dtype=np.int64)
    for k in range(frames):
        due = start + (k + 1) * frame
        lag = time.monotonic() - due
        if lag < 0:
            time.sleep(-lag)
        max_lag = max(max_lag, lag)
        lo = (k * n) % len(data)
        block = (
            data[lo : lo + n]
            if lo + n <= len(data)
            else np.concatenate([data[lo:], data[: lo + n - len(data)]])
        )
        tx.send(block, daq_time_ns=t0_ns + round(k * n / fs * 1e9), transmit=not (drop and k in drop))
        done_ns[k] = time.time_ns()
    end_lag = time.monotonic() - (start + frames * frame)
    tx.close()
    return {
        'frames': frames,
        'samples': frames * n,
        't0_ns': t0_ns,
        'max_lag_s': max_lag,
        'end_lag_s': end_lag,
        'wall_s': time.monotonic() - start,
        'start': start,
        'frame_samples': n,
        'done_ns': done_ns,
    }


def _wait_recorded(rec: Path, want: int, timeout: float = 180.0) -> None:
    """Wait until the recording holds ``want`` blocks or its count stopped growing for 5 s."""
    import yaml

    last, since, end = -1, time.monotonic(), time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            info = yaml.safe_load((rec / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
            n = sum(
                t['message_count']
                for t in info['topics_with_message_count']
                if t['topic_metadata']['name'].endswith('/block')
            )
        except (OSError, KeyError, TypeError, yaml.YAMLError):
            n = -1
        if n >= want:
            return
        if n != last:
            last, since = n, time.monotonic()
        elif time.monotonic() - since > 5.0:
            return
        time.sleep(0.5)


def _recorded_blocks(rec: Path) -> int:
    from srm_stand.bag_io import open_reader

    reader = open_reader(rec)
    try:
        return sum(c.msgcount for c in reader.connections if c.topic.endswith('/block'))
    finally:
        reader.close()


class Probe:
    """/analysis/status receipt times, in this process."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        from srm_interfaces.msg import InstabilityStatus

        rclpy.init()
        self.node = rclpy.create_node('daq_bench_probe')
        #: sensor, stamp, frame, receipt in the callback, reception by DDS (both time.time_ns())
        self.rows: list[tuple[str, int, int, int, int]] = []
        self.node.create_subscription(
            InstabilityStatus,
            '/analysis/status',
            self._cb,
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
        )
        self.ex = SingleThreadedExecutor()
        self.ex.add_node(self.node)
        self._stop = threading.Event()
        self.t = threading.Thread(target=self._spin, daemon=True)
        self.t.start()

    def _cb(self, m, info) -> None:
        # DDS's reception time in this process, besides the callback's: the callback also waits
        # for this process's sender thread (the GIL) and executor, which are not the graph's
        self.rows.append(
            (m.sensor_id, m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, m.frame_index, time.time_ns(),
             int(info.get('received_timestamp') or 0))
        )

    def wait_statuses(self, want: int, stall: float = 15.0, timeout: float = 900.0) -> None:
        """Until ``want`` frame statuses arrived, or none for ``stall`` s, or ``timeout`` s."""
        end, last, since = time.monotonic() + timeout, -1, time.monotonic()
        while time.monotonic() < end:
            n = sum(1 for r in self.rows if r[2] >= 0)
            if n >= want:
                return
            if n != last:
                last, since = n, time.monotonic()
            elif time.monotonic() - since > stall:
                return
            time.sleep(0.2)

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.ex.spin_once(timeout_sec=0.1)

    def close(self) -> None:
        import rclpy

        self._stop.set()
        self.t.join(timeout=5)
        self.node.destroy_node()
        rclpy.try_shutdown()


def _frames_expected(samples: int, fs: float) -> int:
    """STFT frames of one channel of ``samples`` samples (default analysis settings)."""
    from srm_analysis.pipeline import AnalysisConfig

    cfg = AnalysisConfig().for_rate(fs)[0]
    return max(0, (samples - cfg.window_length) // cfg.hop + 1)


def _lookahead(fs: float) -> int:
    """Samples from a frame's centre to its last sample, inclusive (default analysis settings)."""
    from srm_analysis.pipeline import AnalysisConfig

    n = AnalysisConfig().for_rate(fs)[0].window_length
    return n - n // 2


def _latency(
    rows: list[tuple[str, int, int, int, int]], timing: dict[str, np.ndarray], t0_ns: int, fs: float,
    block_n: int, *, done_ns: np.ndarray | None = None, frame_n: int = 0,
) -> dict[str, float]:
    """Block-arrival to verdict-receipt latencies, s (see the module docstring).

    The frame of a status centred at sample ``c`` ends at sample ``c + L - 1`` (``L`` =
    :func:`_lookahead`); the block holding that sample completed the frame, and the latency
    is the status's reception by DDS in the probe minus the time the DAQ sent that block's last
    sample (second column: minus the time the acquisition node published it; third: the
    probe's Python callback instead of the DDS reception). With ``done_ns`` (when the sender
    handed each ``frame_n``-sample frame to the socket), a fourth: minus the time the frame
    holding the block's last sample was actually sent. The schedule (first column) counts the
    sender's own lateness too: it is a thread of this process, on the graph's 2 cores, not a
    DAQ box.
    """
    look = _lookahead(fs)
    lat, early = [], []
    for sensor, stamp, frame, recv_cb, recv_dds in rows:
        recv = recv_dds or recv_cb
        if frame < 0 or f'{sensor}.index' not in timing:
            continue
        idx, ns = timing[f'{sensor}.index'], timing[f'{sensor}.ns']
        centre = round((stamp - t0_ns) * fs / 1e9)
        need = centre + look - 1
        j = int(np.searchsorted(idx, need, side='right')) - 1
        if j < 0 or need >= idx[j] + block_n:
            continue  # not a block of this run (e.g. the final partial block)
        due = t0_ns + (int(idx[j]) + block_n) * 1e9 / fs  # its last sample left the DAQ
        sent = due
        if done_ns is not None and frame_n:
            sent = int(done_ns[min(len(done_ns) - 1, (int(idx[j]) + block_n - 1) // frame_n)])
        lat.append(((recv - due) / 1e9, (recv - ns[j]) / 1e9, (recv_cb - due) / 1e9, (recv - sent) / 1e9))
        early.append(recv < ns[j])  # a verdict before its block was published: attribution wrong
    if not lat:
        return {'n': 0}
    a = np.array(lat)
    return {
        'n': len(a),
        'lookahead_samples': look,
        'before_publication': int(np.sum(early)),
        'p50_s': float(np.percentile(a[:, 0], 50)),
        'p99_s': float(np.percentile(a[:, 0], 99)),
        'max_s': float(a[:, 0].max()),
        'pub_p50_s': float(np.percentile(a[:, 1], 50)),
        'pub_p99_s': float(np.percentile(a[:, 1], 99)),
        'callback_p50_s': float(np.percentile(a[:, 2], 50)),
        'callback_p99_s': float(np.percentile(a[:, 2], 99)),
        'callback_max_s': float(a[:, 2].max()),
        'sent_p50_s': float(np.percentile(a[:, 3], 50)),
        'sent_p99_s': float(np.percentile(a[:, 3], 99)),
        'sent_max_s': float(a[:, 3].max()),
        'dds_reception': bool(all(r[4] for r in rows)),
    }


def graph_run(
    seconds: float, out: Path, block: float = 0.01, frame: float = 0.01,
    analysis: dict[str, object] | None = None,
) -> dict[str, object]:
    fs, n_ch = 100e3, 8
    port = _port()
    timing_file = out / 'timing.npz'
    g = Graph(
        port,
        out,
        ['--no-flight'],
        {
            'timing_file': str(timing_file),
            'stats_file': str(out / 'acq.json'),
            'idle_timeout': 30.0,
            'block_duration': block,
        },
        analysis,
    )
    probe = None
    rss: list[tuple[float, dict[str, float]]] = []
    try:
        g.wait_ready()
        probe = Probe()
        time.sleep(2.0)
        stop = threading.Event()

        def sample() -> None:
            t0 = time.monotonic()
            while not stop.wait(5.0):
                rss.append((time.monotonic() - t0, g.rss()))

        threading.Thread(target=sample, daemon=True).start()
        cpu0 = g.cpu()
        sent = _send(f'tcp://127.0.0.1:{port}', n_ch, fs, seconds, frame=frame)
        # a graph behind live pace finishes its backlog before it is stopped (and measured)
        probe.wait_statuses(n_ch * _frames_expected(sent['samples'], fs))
        _wait_recorded(out / 'rec', sent['samples'] * n_ch // round(block * fs))
        drained_s = time.monotonic() - (sent['start'] + sent['wall_s'])
        cpu1 = g.cpu()
        time.sleep(3.0)
        stop.set()
    finally:
        if probe is not None:
            probe.close()
        rc = g.stop()
    acq = json.loads((out / 'acq.json').read_text())
    timing = dict(np.load(timing_file))
    done_ns = sent.pop('done_ns')
    lat = _latency(probe.rows if probe else [], timing, sent['t0_ns'], fs, round(block * fs), done_ns=done_ns,
                   frame_n=sent['frame_samples'])
    # the sender's lateness: frame handed to the socket - when its last sample was due
    due_ns = sent['t0_ns'] + (np.arange(len(done_ns)) + 1) * sent['frame_samples'] * 1e9 / fs
    late = (done_ns - due_ns) / 1e9
    sent['late_p50_s'], sent['late_p99_s'] = float(np.percentile(late, 50)), float(np.percentile(late, 99))
    if probe:  # the raw receipts, for a look at the latency against time
        np.savez(out / 'statuses.npz', sensor=np.array([r[0] for r in probe.rows]),
                 receipt=np.array([r[1:] for r in probe.rows], dtype=np.int64).reshape(-1, 4))
    # the acquisition node's own share: last sample of a block due at the sender -> block published
    own = (
        np.concatenate(
            [
                timing[f'{k[:-6]}.ns'] - (sent['t0_ns'] + (timing[k] + round(block * fs)) * 1e9 / fs)
                for k in timing
                if k.endswith('.index')
            ]
        )
        / 1e9
    )
    lat['acquire_p50_s'], lat['acquire_p99_s'] = float(np.percentile(own, 50)), float(np.percentile(own, 99))
    mem = {}
    if len(rss) >= 4:
        q = max(1, len(rss) // 4)
        for name in rss[-1][1]:
            first = np.mean([r[name] for _, r in rss[q : 2 * q] if name in r])
            last = np.mean([r[name] for _, r in rss[-q:] if name in r])
            mem[name] = (first, last)
    return {
        'rc': rc,
        'sent': sent,
        'acq': acq,
        'recorded_blocks': _recorded_blocks(out / 'rec'),
        'latency': lat,
        'memory': mem,
        # CPU time per second of stream, per node (1.0 = one core busy all along)
        'cpu': {k: (cpu1[k] - cpu0[k]) / sent['wall_s'] for k in cpu1 if k in cpu0},
        'statuses': sum(1 for row in probe.rows if row[2] >= 0) if probe else 0,
        'statuses_expected': n_ch * _frames_expected(sent['samples'], fs),
        'drained_s': drained_s,
    }


def ingest_run(rate: float, n_ch: int, seconds: float, out: Path, block: float) -> dict[str, object]:
    port = _port()
    g = Graph(
        port,
        out,
        ['--no-analysis', '--no-flight'],
        {'stats_file': str(out / 'acq.json'), 'block_duration': block, 'idle_timeout': 30.0},
    )
    try:
        g.wait_ready()
        time.sleep(1.0)
        sent = _send(f'tcp://127.0.0.1:{port}', n_ch, rate, seconds, frame=0.02)
        sent.pop('done_ns')
        _wait_recorded(out / 'rec', sent['samples'] * n_ch // round(block * rate))
        time.sleep(1.0)
    finally:
        rc = g.stop()
    acq = json.loads((out / 'acq.json').read_text())
    rec = _recorded_blocks(out / 'rec')
    clean = (
        acq['samples'] == sent['samples'] * n_ch
        and acq['samples_missing'] == 0
        and rec == acq['blocks']
        and sent['end_lag_s'] < 0.5
    )
    return {'rate': rate, 'rc': rc, 'sent': sent, 'acq': acq, 'recorded_blocks': rec, 'clean': clean}


def _rcvbuf_errors() -> int:
    for line in Path('/proc/net/snmp').read_text().splitlines():
        if line.startswith('Udp:') and 'RcvbufErrors' not in line:
            heads = next(
                ln
                for ln in Path('/proc/net/snmp').read_text().splitlines()
                if ln.startswith('Udp:') and 'RcvbufErrors' in ln
            ).split()
            return int(line.split()[heads.index('RcvbufErrors')])
    return 0


def udp_run(seconds: float) -> dict[str, object]:
    from srm_stand.daq.acquisition import Acquisition

    class Count:
        def __init__(self) -> None:
            self.samples = 0

        def record_start(self, rs) -> None: ...

        def block(self, b) -> None:
            self.samples += len(b.samples)

        def gap(self, g) -> None: ...

        def notice(self, n) -> None: ...

    fs, n_ch, frame = 100e3, 8, 0.01
    frames = round(seconds / frame)
    rng = random.Random(12)
    drop = set(rng.sample(range(1, frames - 1), frames // 100))
    sink = Count()
    acq = Acquisition('udp://127.0.0.1:0', sink)
    acq.start()
    before = _rcvbuf_errors()
    sent = _send(acq.url, n_ch, fs, seconds, drop=drop)
    sent.pop('done_ns')
    time.sleep(1.0)
    acq.wait_idle(10.0)
    acq.stop()
    kernel = _rcvbuf_errors() - before
    s = acq.stats()
    return {
        'frames': frames,
        'dropped': len(drop),
        'kernel_drops': kernel,
        'frames_lost': s['frames_lost'],
        'samples_missing': s['samples_missing'],
        'samples': s['samples'],
        'expected_missing': len(drop) * 1000 * n_ch,
        'sent': sent,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--duration', type=float, default=600.0, help='graph run, s (default 600 = 10 min)')
    ap.add_argument(
        '--graph-block', type=float, default=0.01, help='block (and frame) length of the graph run, s'
    )
    ap.add_argument('--ingest-seconds', type=float, default=20.0)
    ap.add_argument('--ingest-block', type=float, default=0.05, help='block_duration of the ingest runs, s')
    ap.add_argument('--udp-seconds', type=float, default=20.0)
    ap.add_argument('--skip', action='append', default=[], choices=('graph', 'ingest', 'udp'))
    ap.add_argument(
        '--analysis-param', action='append', default=[], metavar='NAME=YAML',
        help='an analysis_node parameter for the graph run (repeatable)',
    )
    ap.add_argument('--note', default='', help='a sentence about the machine load, put into the doc')
    ap.add_argument(
        '--no-doc', action='store_true', help='print the figures only (docs/benchmarks.md untouched)'
    )
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix='daq-bench-'))
    lines = ['## Live acquisition (`bench/daq.py`, issue 12)', '', machine_line()]
    if args.note:
        lines += ['', args.note]
    lines += [
        '',
        f'Command: `python bench/daq.py --duration {args.duration:g} --graph-block {args.graph_block:g} '
        f'--ingest-seconds {args.ingest_seconds:g} --udp-seconds {args.udp_seconds:g}'
        + ''.join(f' --analysis-param {a}' for a in args.analysis_param) + '`.',
        '',
    ]
    result: dict[str, object] = {}
    if 'graph' not in args.skip:
        analysis = {k: yaml.safe_load(v) for k, v in (a.split('=', 1) for a in args.analysis_param)}
        speed_before = cpu_speed_ms()
        r = graph_run(args.duration, tmp / 'graph', block=args.graph_block, frame=args.graph_block,
                      analysis=analysis)
        r['cpu_speed_ms'] = (speed_before, cpu_speed_ms())
        result['graph'] = r
        a, lat, s = r['acq'], r['latency'], r['sent']
        zero = a['samples'] == s['samples'] * 8 and a['samples_missing'] == 0 and a['frames_lost'] == 0
        lines += [
            '**8 channels x 100 kHz float32, TCP loopback, analysis on all 8 + recorder** '
            f'({args.graph_block * 1e3:g} ms blocks, {args.duration:g} s'
            f'{" — shorter than the 10 min target" if args.duration < 600 else ""}):',
            '',
            'Speed of the machine (`bench/_report.py` `cpu_speed_ms`: CPU time of a fixed loop and 200 '
            f'FFTs, median of 5): {r["cpu_speed_ms"][0]:.0f} ms before the run, {r["cpu_speed_ms"][1]:.0f} '
            'ms after. It is a rough indicator only: on the AMD EPYC VM of 2026-12-24 it read 46-175 ms, '
            "and the graph's CPU times for the same work differed by up to 2x between runs (and within "
            'one run, when the host slowed down).',
            '',
            '| quantity | value | target |',
            '|---|---|---|',
            f'| samples sent / received by the acquisition node | {s["samples"] * 8} / {a["samples"]} | '
            'equal |',
            f'| gaps, samples missing, frames lost | {a["gaps"]}, {a["samples_missing"]}, {a["frames_lost"]} '
            f'| 0 {"(met)" if zero else "(NOT met)"} |',
            f'| blocks published / recorded | {a["blocks"]} / {r["recorded_blocks"]} | equal |',
            f'| sender lag behind live pace: max, at the end | {s["max_lag_s"] * 1e3:.1f} ms, '
            f'{s["end_lag_s"] * 1e3:.1f} ms | small |',
        ]
        if 'acquire_p99_s' in lat:
            lines.append(
                f'| of which the acquisition node (block due at the sender -> published): p50, p99 | '
                f'{lat["acquire_p50_s"] * 1e3:.1f}, {lat["acquire_p99_s"] * 1e3:.1f} ms | |'
            )
        if lat.get('n'):
            lines.append(
                f'| block published by the acquisition node to verdict: p50, p99 | '
                f'{lat["pub_p50_s"] * 1e3:.1f}, {lat["pub_p99_s"] * 1e3:.1f} ms | |'
            )
            where = 'received by DDS in the probe' if lat['dds_reception'] else "the probe's callback"
            lines.append(
                f'| block arrival (its last sample sent by the DAQ) to verdict {where}, {lat["n"]} '
                'statuses: p50, p99, max | '
                f'{lat["p50_s"] * 1e3:.1f}, {lat["p99_s"] * 1e3:.1f}, {lat["max_s"] * 1e3:.1f} ms | '
                f'p99 < 20 ms {"(met)" if lat["p99_s"] < 0.02 else "(NOT met)"} |'
            )
            lines.append(
                '| the same from the block\'s actual send (the sender is a thread of this process '
                'on the same 2 cores: late by p50 / p99 '
                f'{s["late_p50_s"] * 1e3:.1f} / {s["late_p99_s"] * 1e3:.1f} ms): p50, p99, max | '
                f'{lat["sent_p50_s"] * 1e3:.1f}, {lat["sent_p99_s"] * 1e3:.1f}, '
                f'{lat["sent_max_s"] * 1e3:.1f} ms | |'
            )
            lines.append(
                "| the same to the probe's Python callback (in the sender's process): p50, p99, max | "
                f'{lat["callback_p50_s"] * 1e3:.1f}, {lat["callback_p99_s"] * 1e3:.1f}, '
                f'{lat["callback_max_s"] * 1e3:.1f} ms | |'
            )
        else:
            lines.append(
                '| block arrival to verdict | no /analysis/status received | p99 < 20 ms (NOT measured) |'
            )
        lines.append(
            f'| frame statuses received / expected; backlog finished after the stream | '
            f'{r["statuses"]} / {r["statuses_expected"]}; {r["drained_s"]:.1f} s | equal; ~0 s |'
        )
        for name, share in sorted(r['cpu'].items()):
            lines.append(f'| CPU time of {name} per second of stream (incl. its backlog) | {share:.2f} s | |')
        for name, (first, last) in r['memory'].items():
            lines.append(f'| RSS {name}: 2nd quarter -> last quarter | {first:.0f} -> {last:.0f} MB | flat |')
        lines += [
            '',
            'Latency attribution: a status of the frame centred at sample c is the verdict of the block '
            f'holding sample c + {lat.get("lookahead_samples", 0)} - 1 (the frame\'s last sample); '
            f'statuses received before that block was published (would mean a wrong attribution): '
            f'{lat.get("before_publication", 0)}. Launcher exit code {r["rc"]}.',
            '',
        ]
    if 'ingest' not in args.skip:
        runs = []
        for rate in (200e3, 400e3, 600e3, 800e3, 1e6, 1.5e6):
            rr = ingest_run(rate, 16, args.ingest_seconds, tmp / f'ingest_{int(rate)}', args.ingest_block)
            runs.append(rr)
            if not rr['clean']:
                break
        result['ingest'] = runs
        best = max((x['rate'] for x in runs if x['clean']), default=0)
        lines += [
            f'**Ingest alone** (acquisition + recorder, 16 channels float32, {args.ingest_seconds:g} s per '
            f'rate, {args.ingest_block * 1e3:g} ms blocks, 20 ms frames):',
            '',
            '| rate per channel | samples sent / received | missing | blocks published / recorded '
            '| sender lag at end | clean |',
            '|---|---|---|---|---|---|',
        ]
        for x in runs:
            a, s = x['acq'], x['sent']
            lines.append(
                f'| {x["rate"] / 1e3:g} kHz ({16 * x["rate"] * 4 / 1e6:.1f} MB/s) | {s["samples"] * 16} / '
                f'{a["samples"]} | {a["samples_missing"]} | {a["blocks"]} / {x["recorded_blocks"]} | '
                f'{s["end_lag_s"] * 1e3:.0f} ms | {"yes" if x["clean"] else "no"} |'
            )
        lines += [
            '',
            f'Maximum sustained rate: **16 x {best / 1e3:g} kHz** '
            f'({"target 16 x 200 kHz met" if best >= 200e3 else "target 16 x 200 kHz NOT met"}).',
            '',
        ]
    if 'udp' not in args.skip:
        u = udp_run(args.udp_seconds)
        result['udp'] = u
        exact = (
            u['frames_lost'] == u['dropped'] + u['kernel_drops']
            and u['samples_missing'] == (u['dropped'] + u['kernel_drops']) * 8000
        )
        lines += [
            f'**UDP, 8 x 100 kHz, {args.udp_seconds:g} s, {u["dropped"]} of {u["frames"]} DATA frames '
            'deliberately not sent**: counted lost frames '
            f'{u["frames_lost"]} (kernel receive-buffer drops {u["kernel_drops"]}), samples missing '
            f'{u["samples_missing"]} (expected {u["expected_missing"]} + 8000 per kernel drop): '
            f'{"counted exactly" if exact else "NOT exact"}.',
            '',
        ]
    (tmp / 'result.json').write_text(json.dumps(result, indent=1, default=str))
    if not args.no_doc:
        update_section('daq', '\n'.join(lines))
    print('\n'.join(lines))
    print(f'raw results: {tmp / "result.json"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
