"""ROS integration: the flight node publishes the deterministic summary, then the dispersion."""

from __future__ import annotations

import math
import time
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


def test_summary_first_then_dispersion(tmp_path: Path) -> None:
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from srm_flight.thrust import synthetic_thrust
    from srm_interfaces.msg import FlightSummary

    curve = synthetic_thrust(F_mean=42000.0, burn_time=0.5, tail=0.05)
    node_proc = start_node(
        'srm_flight.flight_node',
        '-p', 'elevation_deg:=30.0',
        '-p', 'dispersion_samples:=6',
        '-p', 'dispersion_confidence:=0.9',
        log_dir=tmp_path,
    )  # fmt: skip
    rclpy.init()
    node = rclpy.create_node('flight_disp_feeder')
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    summaries: list = []
    arrivals: list[float] = []
    try:
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(
            depth=5, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        pub = node.create_publisher(WrenchStamped, '/stand/thrust', reliable)

        def got(msg: FlightSummary) -> None:
            summaries.append(msg)
            arrivals.append(time.monotonic())

        node.create_subscription(FlightSummary, '/flight/summary', got, latched)
        assert _spin_until(node, ex, lambda: pub.get_subscription_count() > 0, 20.0), node_proc.log()
        t0_ns = 1_700_000_000 * 10**9
        t = np.concatenate([np.arange(-50, 0) * 1e-3, curve.t, curve.t[-1] + np.arange(1, 201) * 1e-3])
        F = np.concatenate([np.zeros(50), curve.F, np.zeros(200)])
        for k, (tk, Fk) in enumerate(zip(t, F, strict=True)):
            msg = WrenchStamped()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t0_ns + round(tk * 1e9), 10**9)
            msg.wrench.force.x = float(Fk)
            pub.publish(msg)
            if k % 10 == 0:
                ex.spin_once(timeout_sec=0.0)
                time.sleep(0.01)
        assert _spin_until(node, ex, lambda: summaries, 60.0), node_proc.log()
        assert _spin_until(node, ex, lambda: any(m.has_dispersion for m in summaries), 120.0), node_proc.log()
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        node_proc.stop()
    first, last = summaries[0], summaries[-1]
    # the deterministic summary comes first, unchanged by the dispersion that follows it
    assert not first.has_dispersion and math.isnan(first.range_mean)
    assert last.has_dispersion and last.dispersion_samples == 6 and last.dispersion_confidence == 0.9
    assert last.range == first.range and last.apogee == first.apogee
    assert last.safety_range_low <= last.range_mean <= last.safety_range_high
    assert 0 < last.range_sigma < 0.2 * last.range_mean
    assert last.fraction_not_completed == 0.0 and last.fraction_unstable == 0.0
    assert first.critical_period > 0 and first.pitch_period > 0
    # a 0.5 s burn: shorter than the critical period after rail exit (the paper's warning case)
    burn = first.burnout_time - first.rail_exit_time
    assert (
        first.burn_exceeds_critical_period == (burn > first.critical_period)
        and not first.burn_exceeds_critical_period
    )
    assert first.misalignment_angle == pytest.approx(0.001)
