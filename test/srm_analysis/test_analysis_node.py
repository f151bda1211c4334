"""The real analysis node over DDS gives the same numbers as ``srm analyze`` on the same bag."""

from __future__ import annotations

import array
import json
import math
import time
from pathlib import Path

import pytest
from analysis_synth import channel
from ros_util import start_node

from srm_analysis.cli import analyze_main, iter_pressure_blocks
from srm_stand.bag_io import FiringInfo, read_firing_info, write_canonical_bag

rclpy = pytest.importorskip('rclpy')

pytestmark = pytest.mark.ros
MODULE = 'srm_analysis.analysis_node'
ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / 'bags' / 'sprm01_233K_lf_two_zones'


class Harness:
    """Test-side publisher of blocks / firing / replay status and collector of the outputs."""

    def __init__(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        from srm_interfaces.msg import FiringInfo as FiringMsg
        from srm_interfaces.msg import (
            InstabilityEvent,
            InstabilityStatus,
            ReplayStatus,
            ResponsePrediction,
            SampleBlock,
        )

        self.ctx = Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node('analysis_test_harness', context=self.ctx)
        rel = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        ev_qos = QoSProfile(
            depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        self.pub_block = self.node.create_publisher(SampleBlock, '/stand/pressure/block', rel)
        self.pub_firing = self.node.create_publisher(FiringMsg, '/stand/firing', latched)
        self.pub_replay = self.node.create_publisher(ReplayStatus, '/stand/replay/status', 10)
        self.events: list = []
        self.statuses: list = []
        self.diagnostics: list = []
        self.responses: list = []
        self.node.create_subscription(ResponsePrediction, '/analysis/response', self.responses.append, rel)
        self.node.create_subscription(InstabilityEvent, '/analysis/events', self.events.append, ev_qos)
        self.node.create_subscription(InstabilityStatus, '/analysis/status', self.statuses.append, rel)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.diagnostics.append, 10)
        self.types = (SampleBlock, FiringMsg, ReplayStatus)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)

    def spin(self, seconds: float, until=None) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)
            if until is not None and until():
                return

    def wait_matched(self, timeout: float = 20.0) -> None:
        self.spin(
            timeout,
            until=lambda: (
                self.pub_block.get_subscription_count() > 0
                and self.pub_firing.get_subscription_count() > 0
                and self.node.count_publishers('/analysis/events') > 0
            ),
        )
        assert self.pub_block.get_subscription_count() > 0, 'analysis node never subscribed'

    def send_firing(self, f: FiringInfo) -> None:
        m = self.types[1]()
        m.motor, m.propellant, m.grain_temperature, m.scenario = (
            f.motor,
            f.propellant,
            f.grain_temperature,
            f.scenario,
        )
        self.pub_firing.publish(m)

    def send_blocks(self, blocks) -> int:
        n = 0
        for b in blocks:
            m = self.types[0]()
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(int(b.stamp_ns), 1_000_000_000)
            m.header.frame_id = b.frame_id
            m.sensor_id, m.quantity, m.unit = b.sensor_id, b.quantity, b.unit
            m.sample_rate = float(b.sample_rate)
            m.first_index = int(b.first_index)
            m.samples = array.array('d', b.samples.tobytes())
            self.pub_block.publish(m)
            n += 1
            self.spin(0.003)  # about 3x the replay rate: the node keeps up, nothing overwritten
        return n

    def finished(self) -> None:
        m = self.types[2]()
        m.state = self.types[2].STATE_FINISHED
        self.pub_replay.publish(m)

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


@pytest.fixture
def harness():
    h = Harness()
    yield h
    h.close()


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    if (SHIPPED / 'metadata.yaml').exists():
        return SHIPPED
    firing = FiringInfo(motor='sprm01', propellant='dbp01', grain_temperature=233.0, scenario='two_zones')
    ch = channel(duration=1.8, p0=7e6, zones=((0.25, 0.45, 48.0, 0.07), (0.6, 0.85, 60.0, 0.1)))
    return write_canonical_bag(tmp_path_factory.mktemp('node') / 'two_zones', [ch], firing=firing)


def _close(a: float, b: float | None) -> bool:
    if b is None:
        return math.isnan(a)
    return a == pytest.approx(b, rel=1e-9, abs=1e-9)


@pytest.mark.parametrize('firing_after', [0, 5], ids=['firing_first', 'firing_after_5_blocks'])
def test_live_node_equals_offline_analysis(harness, bag, tmp_path, firing_after):
    """Also when /stand/firing arrives after the first blocks (DDS does not order two topics):
    the node holds them for it, so the record is analysed whole with the motor's reference."""
    out = tmp_path / 'offline.json'
    assert analyze_main([str(bag), '-o', str(out)]) == 0  # the offline command, its JSON
    expected = json.loads(out.read_text())['sensors']['p_head']
    node = start_node(MODULE, '-p', 'idle_timeout:=0.0', log_dir=tmp_path)
    try:
        harness.wait_matched()
        blocks = list(iter_pressure_blocks(bag))
        sent = harness.send_blocks(blocks[:firing_after])
        harness.send_firing(read_firing_info(bag))
        harness.spin(1.0 if not firing_after else 0.05)
        sent += harness.send_blocks(blocks[firing_after:])
        frames_expected = (sent * 200 - 4096) // 1024 + 1
        harness.spin(
            20.0, until=lambda: len([s for s in harness.statuses if s.frame_index >= 0]) >= frames_expected
        )
        harness.finished()
        harness.spin(
            5.0, until=lambda: len(harness.events) >= len(expected['events']) and harness.diagnostics
        )
    finally:
        assert node.stop() == 0, node.log_path.read_text()
    frames = [s for s in harness.statuses if s.frame_index >= 0]
    assert len(frames) == frames_expected, node.log_path.read_text()
    assert len(harness.events) == len(expected['events']) >= 1, node.log_path.read_text()
    for got, exp in zip(harness.events, expected['events'], strict=True):
        for f in (
            'start',
            'end',
            'peak_amplitude_ratio',
            'peak_frequency',
            'max_dc_shift',
            'max_dc_shift_relative',
            'median_frequency',
            'peak_to_peak',
            'nearest_mode_frequency',
        ):
            assert _close(getattr(got, f), exp[f]), (f, getattr(got, f), exp[f])
        assert (got.level, got.event_id, got.nearest_mode) == (
            exp['level'],
            exp['event_id'],
            exp['nearest_mode'],
        )
    armed = [s for s in frames if s.armed]
    best = max(armed, key=lambda s: s.amplitude_ratio)
    assert _close(best.amplitude_ratio, expected['max_amplitude_ratio'])
    assert _close(best.time, expected['max_amplitude_ratio_time'])
    worst_dc = max(armed, key=lambda s: abs(s.dc_shift_relative))
    assert _close(worst_dc.dc_shift_relative, expected['max_dc_shift_relative'])
    diag = harness.diagnostics[-1].status[0]
    assert 'p_head' in diag.name and diag.message.split()[0] in ('STABLE', 'PERTURBED', 'UNSTABLE')
    _check_responses(harness, frames, read_firing_info(bag))


def _check_responses(harness, frames, firing) -> None:
    """/analysis/response: one per burning hop, equal to the pure model at that hop's status."""
    from srm_analysis.operating_point import predict_at_operating_point
    from srm_analysis.pipeline import AnalysisConfig
    from srm_stand.ballistics import axial_mode_frequencies, load_motor, load_propellant

    burning = [s for s in frames if s.mean_pressure >= 1e6 and math.isfinite(s.dominant_frequency)]
    assert len(harness.responses) == len(burning) > 10
    by_stamp = {(s.header.stamp.sec, s.header.stamp.nanosec): s for s in burning}
    modes = axial_mode_frequencies(load_motor(firing.motor), load_propellant(firing.propellant),
                                   AnalysisConfig().n_modes)
    for r in harness.responses:
        st = by_stamp[(r.header.stamp.sec, r.header.stamp.nanosec)]
        assert r.grain_temperature == firing.grain_temperature and r.propellant
        assert (r.p_mean, r.f_dominant, r.amplitude_ratio) == (
            st.mean_pressure, st.dominant_frequency, st.amplitude_ratio)
        exp = predict_at_operating_point(firing.propellant, T_i=firing.grain_temperature,
                                         p_mean=st.mean_pressure, f_dominant=st.dominant_frequency,
                                         amplitude_ratio=st.amplitude_ratio, mode_frequencies=modes)
        assert r.r_nl_re == pytest.approx(exp.R_nl.real, rel=1e-9)
        assert r.r_lin_im == pytest.approx(exp.R_lin.imag, rel=1e-9)
        assert list(r.mode_frequencies) == pytest.approx(list(modes), rel=1e-6)
        assert len(r.mode_r_nl_re) == len(modes)


def test_open_event_is_published_at_shutdown(harness, tmp_path):
    ch = channel(duration=1.2, zones=((0.5, 1.2, 260.0, 0.06),))
    bag = write_canonical_bag(tmp_path / 'cut', [ch])
    node = start_node(MODULE, '-p', 'idle_timeout:=0.0', '-p', 'reference:=none', log_dir=tmp_path)
    try:
        harness.wait_matched()
        blocks = list(iter_pressure_blocks(bag))[:100]  # 1.0 s: the zone is still open
        harness.send_blocks(blocks)
        harness.spin(10.0, until=lambda: any(s.level == 2 for s in harness.statuses))
        assert not harness.events
    finally:
        code = node.stop()
    harness.spin(5.0, until=lambda: harness.events)
    assert code == 0, node.log_path.read_text()
    assert len(harness.events) == 1, node.log_path.read_text()
    ev = harness.events[0]
    assert ev.close_reason == 'shutdown' and ev.level == 2 and 0.45 < ev.start < 0.6


def test_absurd_parameter_is_one_line_error(tmp_path):
    node = start_node(MODULE, '-p', 'hysteresis:=1.5', log_dir=tmp_path)
    code = node.wait(30.0)
    node.stop()
    assert code != 0
    assert 'hysteresis' in node.log_path.read_text()


def _replay_finished(harness: Harness, blocks: int) -> None:
    m = harness.types[2]()
    m.state = harness.types[2].STATE_FINISHED
    m.topic_names, m.topic_counts = ['/stand/pressure/block'], [blocks]
    harness.pub_replay.publish(m)


def test_gap_and_missing_blocks_make_the_analysis_incomplete(harness, tmp_path):
    """Issue 9: the node checks first_index continuity and the replay's own block count."""
    ch = channel(duration=0.6)
    bag = write_canonical_bag(tmp_path / 'gap', [ch])
    stats = tmp_path / 'analysis.json'
    node = start_node(MODULE, '-p', 'reference:=none', '-p', f'graph_stats_file:={stats}', log_dir=tmp_path)
    try:
        harness.wait_matched()
        blocks = list(iter_pressure_blocks(bag))
        sent = harness.send_blocks(blocks[:20] + blocks[25:50])  # 5 blocks (1000 samples) left out
        _replay_finished(harness, sent + 3)  # and the replay says it published 3 more than we sent
        t_end = time.monotonic() + 20
        while time.monotonic() < t_end and not (stats.exists() and json.loads(stats.read_text())['done']):
            harness.spin(0.1)
    finally:
        code = node.stop()
    assert code == 0, node.log_path.read_text()
    data = json.loads(stats.read_text())
    gap_at = blocks[20].first_index
    assert data['done'] and data['final'] and data['consumed']['/stand/pressure/block'] == sent
    assert data['problems'] == [
        f'p_head: gap of {blocks[25].first_index - gap_at} samples in the pressure blocks at index {gap_at}: '
        'the analysis is INCOMPLETE',
        f'/stand/pressure/block: received {sent} of the {sent + 3} blocks the replay published: '
        'the analysis is INCOMPLETE']
    assert data['results']['complete'] is False
    assert 'the analysis is INCOMPLETE' in node.log_path.read_text()


def test_complete_stream_is_complete(harness, tmp_path):
    ch = channel(duration=0.4)
    bag = write_canonical_bag(tmp_path / 'whole', [ch])
    stats = tmp_path / 'analysis.json'
    node = start_node(MODULE, '-p', 'reference:=none', '-p', f'graph_stats_file:={stats}', log_dir=tmp_path)
    try:
        harness.wait_matched()
        sent = harness.send_blocks(iter_pressure_blocks(bag))
        _replay_finished(harness, sent)
        t_end = time.monotonic() + 20
        while time.monotonic() < t_end and not (stats.exists() and json.loads(stats.read_text())['done']):
            harness.spin(0.1)
    finally:
        assert node.stop() == 0
    data = json.loads(stats.read_text())
    assert data['problems'] == [] and data['results'] == {'blocks': sent, 'complete': True}
    assert data['published']['/analysis/status'] > 0


def _offline_frames(blocks) -> dict[tuple[str, int], tuple[float, float, int]]:
    """(sensor, frame) -> (time, amplitude ratio, level) of the offline Analyzer fed block by block."""
    from srm_analysis.pipeline import Analyzer

    a = Analyzer()
    out = {}
    for b in blocks:
        for st in a.feed(b).statuses:
            if st.frame_index >= 0:
                out[(st.sensor_id, st.frame_index)] = (st.time, st.amplitude_ratio, st.level)
    return out


def test_burst_of_queued_blocks_of_several_sensors(harness, tmp_path):
    """Live: blocks of 4 sensors published in one burst (the node finds them queued and takes
    them in one callback, holding each sensor's samples until they complete its next frame) give
    every frame of the offline analysis, with the same values, and are all counted as taken."""
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    chans = [channel(duration=1.0, seed=k, sensor_id=f'p_{k}', zones=((0.3, 0.8, 200.0 + 40 * k, 0.05),))
             for k in range(4)]
    bag = write_canonical_bag(tmp_path / 'four', chans)
    blocks = list(iter_pressure_blocks(bag))
    assert len({b.sensor_id for b in blocks}) == 4
    expected = _offline_frames(blocks)
    keep_all = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
    harness.pub_block = harness.node.create_publisher(harness.types[0], '/stand/pressure/block', keep_all)
    stats = tmp_path / 'analysis.json'
    node = start_node(MODULE, '-p', 'reference:=none', '-p', 'firing_wait:=0.0',
                      '-p', f'graph_stats_file:={stats}', log_dir=tmp_path)
    try:
        harness.wait_matched()
        harness.spin(0.5, until=lambda: harness.pub_block.get_subscription_count() > 0)
        for b in blocks:  # no spinning in between: one burst
            m = harness.types[0]()
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(int(b.stamp_ns), 1_000_000_000)
            m.sensor_id, m.quantity, m.unit = b.sensor_id, b.quantity, b.unit
            m.sample_rate, m.first_index = float(b.sample_rate), int(b.first_index)
            m.samples = array.array('d', b.samples.tobytes())
            harness.pub_block.publish(m)
        harness.spin(20.0, until=lambda: sum(s.frame_index >= 0 for s in harness.statuses) >= len(expected))
        _replay_finished(harness, len(blocks))
        t_end = time.monotonic() + 20
        while time.monotonic() < t_end and not (stats.exists() and json.loads(stats.read_text())['done']):
            harness.spin(0.1)
    finally:
        assert node.stop() == 0, node.log_path.read_text()
    got = {(s.sensor_id, s.frame_index): (s.time, s.amplitude_ratio, s.level)
           for s in harness.statuses if s.frame_index >= 0}
    assert len(expected) > 4 * 10 and got.keys() == expected.keys()
    for key, (t, ratio, level) in expected.items():
        assert got[key][0] == pytest.approx(t, abs=1e-12) and got[key][2] == level, key
        assert got[key][1] == pytest.approx(ratio, rel=1e-9), key
    data = json.loads(stats.read_text())
    assert data['consumed']['/stand/pressure/block'] == len(blocks) and data['problems'] == []


@pytest.mark.parametrize(('args', 'depth'), [(['hop_duration:=0.0256'], 1250), ([], 625),
                                             (['output_depth:=77'], 77)])
def test_per_hop_outputs_are_deep_enough_for_bursts(args, depth):
    """A reliable keep-last writer overwrites what a busy subscriber has not acknowledged: the
    per-hop topics keep 2 s of hops of 16 sensors by default (625 at the 51.2 ms hop), or
    output_depth; events keep the topic's depth."""
    from srm_analysis.analysis_node import AnalysisNode

    ros_args = ['--ros-args', *[a for arg in args for a in ('-p', arg)]]
    rclpy.init(args=ros_args)
    try:
        node = AnalysisNode()
        got = {pub.topic_name: pub.qos_profile.depth for pub in
               (node.pub_status, node.pub_spectrum, node.pub_mean, node.pub_response, node.pub_event)}
        node.destroy_node()
    finally:
        rclpy.shutdown()
    assert got == {'/analysis/status': depth, '/analysis/spectrum': depth, '/analysis/mean_pressure': depth,
                   '/analysis/response': depth, '/analysis/events': 100}


def test_without_firing_blocks_are_held_once(harness, tmp_path):
    """No /stand/firing at all: the first blocks wait firing_wait for it, once; the later ones
    are analysed as they come (they were held again for every firing_wait, 0.5 s of lag)."""
    ch = channel(duration=3.0)
    bag = write_canonical_bag(tmp_path / 'nofiring', [ch])
    node = start_node(MODULE, '-p', 'reference:=none', '-p', 'firing_wait:=0.3', '-p', 'idle_timeout:=0.0',
                      log_dir=tmp_path)
    try:
        harness.wait_matched()
        blocks = list(iter_pressure_blocks(bag))
        t0 = time.monotonic()
        for b in blocks:
            harness.send_blocks([b])
            harness.spin(0.004)
        assert time.monotonic() - t0 > 4 * 0.3  # long enough to be held several times
        frames = (len(blocks) * 200 - 4096) // 1024 + 1
        harness.spin(20.0, until=lambda: sum(s.frame_index >= 0 for s in harness.statuses) >= frames)
    finally:
        assert node.stop() == 0, node.log_path.read_text()
    log = node.log_path.read_text()
    assert sum(s.frame_index >= 0 for s in harness.statuses) == frames, log
    assert log.count('no /stand/firing within 0.3 s of the first block') == 1, log
