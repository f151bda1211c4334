"""srm acquire / srm run --source over real sockets and real DDS.

* a daq-sim stream of each shipped firing through ``srm run --source`` gives the same
  analysis events and flight summary as ``srm run --bag`` replaying the bag;
* a triggered session of three back-to-back firings gives three bags, three summaries and
  three reports with the right pre-trigger content, and a deliberately lost frame is a
  counted gap in ``/diagnostics``, in the bag, in the summary and in the exit code.
"""

from __future__ import annotations

import json
import math
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ros_util import SrmProcess

from srm_stand.bag_io import iter_raw, open_reader, read_channels, typestore

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]
BAGS = ('sprm01_288K_nominal', 'sprm01_313K_hf', 'sprm01_233K_violent', 'sprm01_233K_lf_two_zones')


#: ``srm ...`` in a child process (from the repository), its output collected line by line
Proc = SrmProcess


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def _messages(bag: Path, topic: str) -> list[Any]:
    ts = typestore()
    reader = open_reader(bag)
    try:
        return [ts.deserialize_cdr(raw, c.msgtype) for c, _, raw in iter_raw(reader, [topic])]
    finally:
        reader.close()


def _fields(msg: Any) -> dict[str, Any]:
    out = {}
    for name in msg.__dataclass_fields__:
        if name in ('header', '__msgtype__'):
            continue
        v = getattr(msg, name)
        out[name] = (v.sec, v.nanosec) if hasattr(v, 'nanosec') else v
    return out


def _same(a: dict[str, Any], b: dict[str, Any], rel: float = 1e-5) -> bool:
    """Field by field: ints and strings exactly, floats to ``rel`` (the analysis merges the blocks
    it finds queued into one piece: live pace, as fast as possible and offline cut the same
    samples differently, so filter states round differently in the last digits; 1e-5 of an
    event time of 0.5 s is 5 us, a tenth of a sample at 20 kHz)."""
    for k, va in a.items():
        vb = b[k]
        if isinstance(va, np.ndarray):
            if not np.array_equal(va, vb, equal_nan=True):
                return False
        elif isinstance(va, float):
            if not (va == vb or (math.isnan(va) and math.isnan(vb)) or math.isclose(va, vb, rel_tol=rel)):
                return False
        elif va != vb:
            return False
    return True


def _run_graph(tmp: Path, name: str, *, live: bool) -> tuple[Path, int, str]:
    record = tmp / ('live' if live else 'replay') / name
    if live:
        port = _free_port()
        run = Proc('run', '--source', f'tcp://127.0.0.1:{port}', '--record', str(record))
        try:
            run.wait_line('acquiring from tcp://127.0.0.1:', 90)
            sim = subprocess.run(
                [
                    sys.executable,
                    '-m',
                    'srm_stand.cli',
                    'daq-sim',
                    name,
                    '--to',
                    f'tcp://127.0.0.1:{port}',
                    '--rate',
                    '1',  # live pace, as a DAQ streams (the flight node watches for a silent thrust)
                ],
                capture_output=True,
                text=True,
                timeout=120,
                cwd=ROOT,
                check=False,
            )
            assert sim.returncode == 0, sim.stderr
            run.wait_line('ended (BYE)', 60)
            time.sleep(3.0)  # analysis closes its events after idle_timeout (1 s); flight summary
        finally:
            rc = run.stop()
    else:
        run = Proc('run', '--bag', name, '--rate', '0', '--record', str(record))
        try:
            run.wait_line('replay finished', 120)
            time.sleep(3.0)
        finally:
            rc = run.stop()
    return record, rc, run.text


def _offline_events(bag: Path) -> list[dict[str, Any]]:
    """The events ``srm analyze`` finds in the bag (the analysis code on the complete record)."""
    from srm_analysis.cli import analyze_bag

    found: list[dict[str, Any]] = []

    def walk(o: Any) -> None:
        if isinstance(o, dict):
            for k, v in o.items():
                if k == 'events' and isinstance(v, list):
                    found.extend(v)
                else:
                    walk(v)
        elif isinstance(o, list):
            for x in o:
                walk(x)

    walk(analyze_bag(bag))
    return found


EVENT_KEYS = (
    'sensor_id',
    'event_id',
    'level',
    'start',
    'end',
    'peak_amplitude_ratio',
    'peak_frequency',
    'peak_time',
    'peak_to_peak',
    'max_dc_shift',
    'nearest_mode',
    'flags',
    'frames',
    'close_reason',
)


@pytest.mark.slow
@pytest.mark.parametrize('name', BAGS)
def test_daq_sim_through_srm_run_source_equals_replay(tmp_path: Path, name: str) -> None:
    replay, rc_replay, text_replay = _run_graph(tmp_path, name, live=False)
    live, rc_live, text_live = _run_graph(tmp_path, name, live=True)
    # the live graph ends as the replayed one does (0, or the same problems reported: e.g. a flight
    # that the data leaves INCOMPLETE); both lines are in the output
    assert rc_live == rc_replay, text_live
    problems = sorted(
        ln.split('error: ', 1)[1] for ln in text_replay.splitlines() if 'srm run: error: ' in ln
    )
    assert problems == sorted(
        ln.split('error: ', 1)[1] for ln in text_live.splitlines() if 'srm run: error: ' in ln
    ), text_live
    ev_l = [_fields(m) for m in _messages(live, '/analysis/events')]
    # the live graph's events are the analysis of the whole bag, field by field
    offline = _offline_events(ROOT / 'bags' / name)
    assert len(ev_l) == len(offline)  # the nominal firing has none
    for a, b in zip(offline, ev_l, strict=True):
        assert _same({k: a[k] for k in EVENT_KEYS}, {k: b[k] for k in EVENT_KEYS}), (a, b)
    # ... and those of the replayed graph
    ev_r = [_fields(m) for m in _messages(replay, '/analysis/events')]
    assert len(ev_l) == len(ev_r)
    for a, b in zip(ev_r, ev_l, strict=True):
        assert _same(a, b), (a, b)
    fs_r = [_fields(m) for m in _messages(replay, '/flight/summary')]
    fs_l = [_fields(m) for m in _messages(live, '/flight/summary')]
    assert len(fs_r) == len(fs_l) == 1
    assert _same(fs_r[0], fs_l[0]), (fs_r[0], fs_l[0])
    # the live graph saw every block, as the replay did
    assert len(_messages(live, '/stand/pressure/block')) == len(_messages(replay, '/stand/pressure/block'))


def test_triggered_session_three_bags_reports_and_a_counted_gap(tmp_path: Path) -> None:
    port = _free_port()
    out = tmp_path / 'campaign'
    acq = Proc(
        'acquire',
        '--source',
        f'tcp://127.0.0.1:{port}',
        '--trigger',
        'p_head>0.5MPa',
        '--pre',
        '0.2',
        '--post',
        '0.3',
        '-o',
        str(out),
        '--test-id',
        'T42',
        '--exit-after-session',
    )
    fs = 20_000.0
    try:
        acq.wait_line('acquiring from', 60)
        # frame 300 (record time 3.00-3.01 s) is inside the second firing: deliberately lost
        sim = subprocess.run(
            [
                sys.executable,
                '-m',
                'srm_stand.cli',
                'daq-sim',
                *BAGS[:3],
                '--to',
                f'tcp://127.0.0.1:{port}',
                '--rate',
                '0',
                '--between',
                '1.0',
                '--drop-frames',
                '300',
            ],
            capture_output=True,
            text=True,
            timeout=120,
            cwd=ROOT,
            check=False,
        )
        assert sim.returncode == 0, sim.stderr
        rc = acq.proc.wait(timeout=180)
    finally:
        rc = acq.stop()
    assert rc == 4, acq.text  # samples were lost: the exit code says the session is incomplete
    assert 'gap: p_head record 0: 200 samples missing at index 60000 (lost frames, 1 frame(s))' in acq.text
    summaries = sorted(out.glob('*_T42.json'))
    assert len(summaries) == 3
    s = [json.loads(p.read_text()) for p in summaries]
    assert [x['complete'] for x in s] == [True, False, True]
    assert s[1]['samples_missing'] == 400 and s[1]['gaps'][0]['index'] == 60000
    nxt = read_channels(ROOT / 'bags' / BAGS[1])['p_head'].samples
    streamed = np.concatenate(
        [
            read_channels(ROOT / 'bags' / BAGS[0])['p_head'].samples,
            np.full(round(fs), np.nanmedian(nxt[:100])),
        ]
    )  # daq-sim's quiet fill
    for x in s:
        bag = Path(x['bag'])
        assert (bag.with_name(bag.name + '_report') / 'report.html').is_file()
        ch = read_channels(bag)['p_head']
        trig = round(x['trigger_time_s'] * fs)
        assert ch.first_index == max(0, trig - round(0.2 * fs))
        assert ch.samples[trig - ch.first_index] > 0.5e6
        assert np.all(ch.samples[: trig - ch.first_index] <= 0.5e6)  # pre-trigger: before the trigger
    first = read_channels(Path(s[0]['bag']))['p_head']
    np.testing.assert_array_equal(first.samples, streamed[: len(first.samples)])
    diags = _messages(Path(s[1]['bag']), '/diagnostics')
    assert len(diags) == 2 and {d.status[0].values[0].value for d in diags} == {'200'}
    assert 'acquired' in acq.text and 'INCOMPLETE' in acq.text


class Listener:
    """A node in the test process collecting what the acquisition node publishes."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        rclpy.init()
        self.node = rclpy.create_node('acquire_test_listener')
        self.ex = SingleThreadedExecutor()
        self.ex.add_node(self.node)
        self.got: dict[str, list[Any]] = {}
        self._stop = False
        self._t = threading.Thread(target=self._spin, daemon=True)
        self._t.start()

    def _spin(self) -> None:
        while not self._stop:
            self.ex.spin_once(timeout_sec=0.05)

    def listen(self, topic: str, msg_type: Any) -> None:
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

        self.got[topic] = []
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_ALL)
        self.node.create_subscription(msg_type, topic, self.got[topic].append, qos)

    def call(self, name: str) -> Any:
        from std_srvs.srv import Trigger

        client = self.node.create_client(Trigger, name)
        assert client.wait_for_service(timeout_sec=20), f'service {name} not available'
        future = client.call_async(Trigger.Request())
        end = time.monotonic() + 10
        while not future.done() and time.monotonic() < end:
            time.sleep(0.01)
        assert future.done(), f'{name} did not answer'
        return future.result()

    def close(self) -> None:
        import rclpy

        self._stop = True
        self._t.join()
        self.node.destroy_node()
        rclpy.try_shutdown()


def test_several_channels_manual_recording_and_gap_diagnostics(tmp_path: Path) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from ros_util import start_node
    from sensor_msgs.msg import FluidPressure

    from srm_interfaces.msg import SampleBlock
    from srm_stand.daq import ChannelSpec, DaqSender

    port = _free_port()
    node = start_node(
        'srm_stand.acquire_node',
        '-p',
        f'source:=tcp://127.0.0.1:{port}',
        '-p',
        f'output:={tmp_path / "manual"}',
        '-p',
        'report:=false',
        '-p',
        'wait_for_subscribers:=1',
        log_dir=tmp_path,
    )
    lis = Listener()
    fs = 10_000.0
    chans = [
        ChannelSpec('p_head', 'pressure', 'Pa', fs, dtype='float32', frame_id='head_end'),
        ChannelSpec('p_aft', 'pressure', 'Pa', fs, dtype='int32', scale=10.0, offset=1e5),
        ChannelSpec('acc_x', 'acceleration', 'm/s^2', fs / 2, dtype='int16', scale=0.01),
    ]
    try:
        for topic, typ in (
            ('/stand/pressure/block', SampleBlock),
            ('/stand/acceleration/block', SampleBlock),
            ('/stand/pressure', FluidPressure),
            ('/diagnostics', DiagnosticArray),
        ):
            lis.listen(topic, typ)
        tx = DaqSender(f'tcp://127.0.0.1:{port}', chans, connect_timeout=60, scenario='T5')

        def frame(k: int, send: bool = True) -> None:
            i = np.arange(k * 100, (k + 1) * 100)
            tx.send({'p_head': 2e6 + i, 'p_aft': i, 'acc_x': np.arange(k * 50, (k + 1) * 50)}, transmit=send)

        for k in range(20):
            frame(k)
        end = time.monotonic() + 30
        while time.monotonic() < end and len(lis.got['/stand/pressure/block']) < 20:
            time.sleep(0.05)
        assert lis.call('/stand/acquire/start').success
        for k in range(20, 40):
            frame(k, send=k != 30)  # frame 30 lost on the way
        time.sleep(1.0)
        stop = lis.call('/stand/acquire/stop')
        assert stop.success and stop.message.startswith('stopped')
        assert not lis.call('/stand/acquire/stop').success
        tx.close()
        end = time.monotonic() + 20
        while time.monotonic() < end and len(lis.got['/stand/acceleration/block']) < 19:
            time.sleep(0.05)
    finally:
        lis.close()
        rc = node.stop()
    assert rc == 4, node.log()  # a frame was lost: the acquisition is incomplete
    blocks = lis.got['/stand/pressure/block']
    p_aft = np.concatenate([b.samples for b in blocks if b.sensor_id == 'p_aft'])
    np.testing.assert_array_equal(p_aft, 10.0 * np.delete(np.arange(4000), np.s_[3000:3100]) + 1e5)
    assert {b.header.frame_id for b in blocks if b.sensor_id == 'p_head'} == {'head_end'}
    acc = lis.got['/stand/acceleration/block']
    assert acc and acc[0].unit == 'm/s^2' and acc[0].sample_rate == fs / 2
    np.testing.assert_allclose(
        np.concatenate([b.samples for b in acc]), 0.01 * np.delete(np.arange(2000), np.s_[1500:1550])
    )
    means = [m.fluid_pressure for m in lis.got['/stand/pressure']]
    assert means and min(means) >= 2e6  # decimated from p_head (the first pressure channel) only
    gaps = [
        s
        for d in lis.got['/diagnostics']
        for s in d.status
        if s.name.startswith('srm_acquire: ') and s.name != 'srm_acquire: source'
    ]
    assert {s.name for s in gaps} == {'srm_acquire: p_head', 'srm_acquire: p_aft', 'srm_acquire: acc_x'}
    assert {s.values[0].value for s in gaps if s.name.endswith('p_head')} == {'100'}
    bags = [p for p in (tmp_path / 'manual').iterdir() if p.is_dir()]
    assert len(bags) == 1
    summary = json.loads(bags[0].with_name(bags[0].name + '.json').read_text())
    assert (
        summary['reason'] == 'manual' and not summary['complete'] and summary['samples_missing'] == 200 + 50
    )
    assert read_channels(bags[0])['p_aft'].gaps == [(3000, 100)]


def test_params_file_holds_every_default_and_loads(tmp_path: Path) -> None:
    import yaml

    from srm_stand.acquire_node import PARAMETERS

    path = ROOT / 'src' / 'srm_stand' / 'config' / 'acquire_node.yaml'
    values = yaml.safe_load(path.read_text())['acquire_node']['ros__parameters']
    assert set(values) == {k for k, (d, _, _) in PARAMETERS.items() if not isinstance(d, list)}
    for name, value in values.items():
        default = PARAMETERS[name][0]
        assert value == default and type(value) is type(default), name
    # the node starts from it (and says so in one line when a value is out of range)
    bad = subprocess.run(
        [
            sys.executable,
            '-m',
            'srm_stand.acquire_node',
            '--ros-args',
            '--params-file',
            str(path),
            '-p',
            'pre:=-1.0',
        ],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert bad.returncode == 2 and bad.stderr.count('\n') == 1 and 'pre' in bad.stderr


@pytest.mark.parametrize(
    ('depth', 'window', 'block', 'expected'),
    [
        (0, -1, 0.01, (3200, 1600)),  # 2 s of 10 ms blocks of 16 channels: 8 x 100 kHz never overwritten
        (0, -1, 0.05, (640, 320)),
        (0, -1, 1.0, (100, 50)),  # never below the topic's own depth
        (0, 32, 0.01, (3200, 32)),
        (500, 0, 0.01, (500, 0)),
    ],
)
def test_block_queue_depth_from_the_block_rate(depth, window, block, expected) -> None:
    from srm_stand.acquire_node import block_queue

    assert block_queue(depth, window, block) == expected


def test_ack_window_not_below_the_depth_is_refused_in_one_line(tmp_path: Path) -> None:
    from srm_stand.acquire_node import block_queue
    from srm_stand.errors import SrmStandError

    with pytest.raises(SrmStandError, match=r"parameter 'ack_window': 100 must be below block_depth \(100\)"):
        block_queue(100, 100, 0.01)
    bad = subprocess.run(
        [sys.executable, '-m', 'srm_stand.acquire_node', '--ros-args', '-p', 'block_depth:=64',
         '-p', 'ack_window:=64', '-p', f'output:={tmp_path}'],
        capture_output=True, text=True, timeout=60, check=False,
    )
    assert bad.returncode != 0 and bad.stderr.count('\n') == 1, bad.stderr
    assert "parameter 'ack_window': 64 must be below block_depth (64)" in bad.stderr


def test_publisher_depths_follow_the_rates() -> None:
    """Blocks 2 s of 16 channels at block_duration deep, the decimated streams 2 s of their rate."""
    import rclpy

    from srm_stand.acquire_node import AcquireNode

    rclpy.init(args=['--ros-args', '-p', 'source:=tcp://127.0.0.1:0', '-p', 'pressure_rate:=2000.0',
                     '-p', 'block_duration:=0.02'])
    try:
        node = AcquireNode()
        depths = {pub.topic_name: pub.qos_profile.depth for pub in node.publishers}
        windows = (node.pubs._window, dict(node.pubs._stream_window))
        node.acq.source.stop()  # never started: only its socket to close
        node.destroy_node()
    finally:
        rclpy.shutdown()
    assert depths['/stand/pressure/block'] == depths['/stand/thrust/block'] == 1600
    assert depths['/stand/pressure'] == 4000 and depths['/stand/thrust'] == 2000
    assert windows == (800, {'/stand/pressure': 2000, '/stand/thrust': 1000})
