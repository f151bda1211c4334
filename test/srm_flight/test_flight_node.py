"""ROS integration: the real flight node over DDS, fed a thrust profile on /stand/thrust."""

from __future__ import annotations

import itertools
import math
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from ros_util import start_node

pytestmark = pytest.mark.ros


def _spin_until(node, executor, cond, timeout):
    end = time.monotonic() + timeout
    while time.monotonic() < end and not cond():
        executor.spin_once(timeout_sec=0.05)
    return cond()


def test_flight_node_follows_thrust_and_publishes_summary(tmp_path: Path) -> None:
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from nav_msgs.msg import Path as PathMsg
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from srm_flight.rocket import load_rocket
    from srm_flight.thrust import synthetic_thrust
    from srm_flight.trajectory import simulate
    from srm_interfaces.msg import FlightState, FlightSummary

    curve = synthetic_thrust(F_mean=42000.0, burn_time=0.5, tail=0.05)
    # a bad block in the middle: NaN, negative, a stamp going backwards (must be skipped)
    ref_csv = tmp_path / 'reference.csv'
    np.savetxt(ref_csv, np.column_stack([curve.t, curve.F]), delimiter=',')
    node_proc = start_node(
        'srm_flight.flight_node',
        '-p', 'elevation_deg:=30.0',
        '-p', 'state_rate_hz:=100.0',
        '-p', f'reference_thrust:={ref_csv}',
        log_dir=tmp_path,
    )  # fmt: skip
    rclpy.init()
    node = rclpy.create_node('flight_test_feeder')
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    states: list = []
    summaries: list = []
    paths: list = []
    try:
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        pub = node.create_publisher(WrenchStamped, '/stand/thrust', reliable)
        node.create_subscription(FlightState, '/flight/state', states.append, reliable)
        node.create_subscription(FlightSummary, '/flight/summary', summaries.append, latched)
        node.create_subscription(PathMsg, '/flight/path', paths.append, QoSProfile(depth=1))
        assert _spin_until(node, ex, lambda: pub.get_subscription_count() > 0, 20.0), node_proc.log()
        t0_ns = 1_700_000_000 * 10**9
        # 50 ms of silence (zeros) before ignition, then the curve, then 0.2 s of zeros
        t = np.concatenate([np.arange(-50, 0) * 1e-3, curve.t, curve.t[-1] + np.arange(1, 201) * 1e-3])
        F = np.concatenate([np.zeros(50), curve.F, np.zeros(200)])
        bad_at = 300
        for k, (tk, Fk) in enumerate(zip(t, F, strict=True)):
            msg = WrenchStamped()
            ns = t0_ns + round(tk * 1e9)
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 10**9)
            msg.wrench.force.x = float(Fk)
            pub.publish(msg)
            if k == bad_at:
                for bad_F, back in ((math.nan, 0), (-1e5, 0), (float(Fk), 2_000_000)):
                    m2 = WrenchStamped()
                    m2.header.stamp.sec, m2.header.stamp.nanosec = divmod(ns + 100 - back, 10**9)
                    m2.wrench.force.x = bad_F
                    pub.publish(m2)
            if k % 20 == 0:
                ex.spin_once(timeout_sec=0.0)
                time.sleep(0.015)
        assert _spin_until(node, ex, lambda: summaries, 30.0), node_proc.log()
        _spin_until(node, ex, lambda: False, 0.5)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        code = node_proc.stop()
    log = node_proc.log_path.read_text(errors='replace')
    assert code == 0, log
    assert 'time goes backwards' in log and 'non-finite' in log and 'negative thrust' in log
    s = summaries[-1]
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        ref_result = simulate(load_rocket(), curve, elevation_deg=30.0)
    ref = ref_result.summary
    # the summary is flown from the whole received record through the offline path
    assert s.range == pytest.approx(ref.range, rel=1e-6)
    assert s.apogee == pytest.approx(ref.apogee, rel=1e-6)
    assert s.burnout_speed == pytest.approx(ref.burnout_speed, rel=1e-6)
    assert s.statically_stable and s.has_reference and s.reference_source == str(ref_csv)
    # reference = the same thrust flown offline: the differences are the live-vs-offline ones
    assert s.d_range == pytest.approx(s.range - ref.range, abs=1e-6) and abs(s.d_range) < 0.01 * ref.range
    assert s.d_flight_time == pytest.approx(s.flight_time - ref.flight_time, abs=1e-9)
    assert s.elevation == pytest.approx(math.radians(30.0))
    assert len(states) > 20
    ts = [m.t for m in states]
    assert all(b > a for a, b in itertools.pairwise(ts))
    powered = [m for m in states if m.phase == FlightState.PHASE_POWERED]
    assert powered and max(m.thrust for m in powered) > 30000.0
    # the live flight (live_rtol 1e-4, display only) follows the offline trajectory: speed and
    # position within 0.1 % (+ 1 cm / 1 cm/s near the start) at the same flight time
    t_live = np.array([m.t for m in powered])
    for name in ('v', 'x', 'y'):
        got = [getattr(m, name) for m in powered]
        want = np.interp(t_live, ref_result.t, getattr(ref_result, name))
        np.testing.assert_allclose(got, want, rtol=1e-3, atol=0.01, err_msg=f'live {name} against offline')
    assert states[-1].phase == FlightState.PHASE_IMPACT and states[-1].x == pytest.approx(s.range, rel=1e-6)
    assert all(m.header.frame_id == 'launcher' and m.mass <= 60.0 + 1e-9 for m in states)
    assert paths and len(paths[-1].poses) > 10 and paths[-1].header.frame_id == 'launcher'
    assert max(p.pose.position.z for p in paths[-1].poses) == pytest.approx(s.apogee, rel=0.01)


@pytest.mark.parametrize(('value', 'match'), [
    ('elevation_deg:=0.0', 'parameter elevation_deg 0.0 deg outside (0, 90)'),
    ('elevation_deg:=95.0', 'Parameter elevation_deg out of range Min: 0.0, Max: 90.0, value: 95.0'),
    ('rocket:=/nonexistent/r.yaml',
     'flight_node: parameter rocket: /nonexistent/r.yaml: rocket data file not found'),
    ('reference_thrust:=/nonexistent/nominal.csv',
     'flight_node: parameter reference_thrust: /nonexistent/nominal.csv: thrust source not found'),
])
def test_flight_node_rejects_bad_elevation(tmp_path: Path, value: str, match: str) -> None:
    proc = start_node('srm_flight.flight_node', '-p', value, log_dir=tmp_path)
    code = proc.wait(timeout=30)
    proc.stop()
    log = proc.log_path.read_text()
    assert code == 1
    assert match in log and 'Traceback' not in log


def _wrench_cdr(frame_id: str, sec: int, nanosec: int, fx: float) -> bytes:
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import serialize_message

    msg = WrenchStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    msg.header.frame_id = frame_id
    msg.wrench.force.x, msg.wrench.force.y, msg.wrench.torque.z = fx, -1.0, 7.0
    return serialize_message(msg)


@pytest.mark.parametrize('frame_id', ['', 'a', 'abc', 'abcd', 'load_cell', 'x' * 16, 'y' * 37, 'Schub_ü°'])
def test_decode_wrench_stamped_matches_rclpy_serialization(frame_id: str) -> None:
    """The node's in-place CDR reader against rclpy's serializer, every string padding."""
    import struct

    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import deserialize_message

    from srm_flight.flight_node import decode_wrench_stamped

    buf = _wrench_cdr(frame_id, 1_700_000_123, 987_654_321, 41234.567)
    ref = deserialize_message(buf, WrenchStamped)
    ns, fx = decode_wrench_stamped(buf)
    assert ns == ref.header.stamp.sec * 10**9 + ref.header.stamp.nanosec == 1_700_000_123_987_654_321
    assert fx == ref.wrench.force.x == 41234.567
    # the same message in big-endian CDR (encapsulation 00 00), built field by field
    body = struct.pack('>iII', 1_700_000_123, 987_654_321, len(frame_id.encode()) + 1)
    body += frame_id.encode() + b'\0'
    body += b'\0' * (-len(body) % 8) + struct.pack('>6d', 41234.567, -1.0, 0.0, 0.0, 0.0, 7.0)
    assert decode_wrench_stamped(b'\0\0\0\0' + body) == (ns, fx)


def test_decode_wrench_stamped_rejects_other_encapsulations() -> None:
    import struct

    from srm_flight.flight_node import decode_wrench_stamped

    buf = _wrench_cdr('load_cell', 1, 2, 3.0)
    with pytest.raises(ValueError, match=r'unsupported CDR encapsulation 0007 \(expected 0000 or 0001\)'):
        decode_wrench_stamped(b'\x00\x07' + buf[2:])  # XCDR2: float64 aligned to 4, not 8
    with pytest.raises(struct.error):
        decode_wrench_stamped(buf[:30])


def test_gap_in_the_thrust_makes_the_flight_incomplete(tmp_path: Path) -> None:
    """Issue 9: a flight flown across a hole in its thrust record is published as INCOMPLETE."""
    import json

    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from srm_flight.thrust import synthetic_thrust
    from srm_interfaces.msg import FlightSummary

    curve = synthetic_thrust(F_mean=42000.0, burn_time=0.5, tail=0.05)
    stats = tmp_path / 'flight.json'
    node_proc = start_node('srm_flight.flight_node', '-p', f'graph_stats_file:={stats}', log_dir=tmp_path)
    rclpy.init()
    node = rclpy.create_node('flight_gap_feeder')
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    summaries: list = []
    try:
        pub = node.create_publisher(WrenchStamped, '/stand/thrust',
                                    QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        node.create_subscription(FlightSummary, '/flight/summary', summaries.append, QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        assert _spin_until(node, ex, lambda: pub.get_subscription_count() > 0, 20.0), node_proc.log()
        t = np.concatenate([np.arange(-50, 0) * 1e-3, curve.t, curve.t[-1] + np.arange(1, 201) * 1e-3])
        F = np.concatenate([np.zeros(50), curve.F, np.zeros(200)])
        keep = (t < 0.2) | (t >= 0.3)  # 100 ms of the burn never arrive
        for k, (tk, Fk) in enumerate(zip(t[keep], F[keep], strict=True)):
            msg = WrenchStamped()
            ns = 1_700_000_000 * 10**9 + round(tk * 1e9)
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 10**9)
            msg.wrench.force.x = float(Fk)
            pub.publish(msg)
            if k % 20 == 0:
                ex.spin_once(timeout_sec=0.0)
                time.sleep(0.015)
        assert _spin_until(node, ex, lambda: summaries, 30.0), node_proc.log()
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        code = node_proc.stop()
    log = node_proc.log_path.read_text(errors='replace')
    assert code == 0, log
    s = summaries[-1]
    assert s.status == FlightSummary.STATUS_INCOMPLETE
    assert s.status_reason.startswith('gap of 101.0 ms in the thrust at t = 0.1')
    assert 'flight INCOMPLETE (gap of 101.0 ms' in log
    data = json.loads(stats.read_text())
    assert data['results']['status'] == 'INCOMPLETE'
    assert data['problems'][0].startswith('flight INCOMPLETE: gap')
