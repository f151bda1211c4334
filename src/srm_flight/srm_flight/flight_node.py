"""Live trajectory node: flies the rocket with the thrust being measured on the stand.

Subscribes ``/stand/thrust`` (geometry_msgs/WrenchStamped, ``wrench.force.x`` = thrust N,
~1 kHz) and ``/stand/firing`` (srm_interfaces/FiringInfo, transient local: a new record
resets the flight). At ignition (thrust >= ``ignition_threshold_n``) it starts a
:class:`srm_flight.trajectory.Flight` and integrates it in step with the incoming thrust
(lagging ``burnout_hold_s`` behind the newest sample, so that burnout is declared at the
same instant as offline), publishing ``/flight/state`` at ``state_rate_hz`` and
``/flight/path`` at ``path_rate_hz``. Burnout: thrust below ``burnout_fraction`` of the
peak for ``burnout_hold_s``, or no thrust message for ``stream_timeout_s`` (end of
stream). The ballistic phase is then completed to impact at once and ``/flight/summary``
published (transient local), with the differences from a nominal reference flight when
``reference_thrust`` names a thrust source.

Bad samples (NaN, significantly negative, time going backwards) are skipped with a
throttled warning; gaps are bridged linearly with a warning. The node never stops on them.
"""

from __future__ import annotations

import math
import struct
import sys
import time
import warnings
from typing import Any

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Path
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from srm_flight.atmosphere import isa_scalar
from srm_flight.dynamics import State
from srm_flight.errors import FlightError, FlightInputError
from srm_flight.rocket import load_rocket
from srm_flight.thrust import ThrustTable, condition_thrust, load_thrust
from srm_flight.trajectory import Flight, FlightResult, Phase, Summary, check_elevation, simulate
from srm_interfaces.msg import FiringInfo, FlightState, FlightSummary, ReplayStatus
from srm_stand import topics
from srm_stand.base_node import GraphNode, qos_profile, run_node

__all__ = ['FlightNode', 'decode_wrench_stamped', 'main']

FRAME = 'launcher'
_WAITING, _FLYING, _DONE = 'waiting', 'flying', 'done'


def decode_wrench_stamped(buf: bytes) -> tuple[int, float]:
    """(stamp ns, wrench.force.x) of a CDR-serialized geometry_msgs/WrenchStamped.

    Plain (XCDR1) CDR as every ROS 2 rmw writes it: 4-byte encapsulation header
    (``00 00`` big, ``00 01`` little endian), then int32 sec, uint32 nanosec, the frame_id
    as uint32 byte length (with its NUL) plus bytes, and the float64 force.x aligned to 8
    from the start of the body. ValueError for any other encapsulation (XCDR2 aligns
    float64 to 4), struct.error for a truncated buffer.
    """
    if len(buf) < 4 or buf[0] != 0 or buf[1] > 1:
        raise ValueError(f'unsupported CDR encapsulation {bytes(buf[:2]).hex()} (expected 0000 or 0001)')
    end = '<' if buf[1] else '>'
    sec, nsec, slen = struct.unpack_from(end + 'iII', buf, 4)
    off = 16 + slen
    off += (-(off - 4)) % 8  # float64 aligned to 8 from the start of the CDR body
    return sec * 1_000_000_000 + nsec, struct.unpack_from(end + 'd', buf, off)[0]


def _fp(description: str, lo: float, hi: float) -> ParameterDescriptor:
    return ParameterDescriptor(
        description=description, floating_point_range=[FloatingPointRange(from_value=lo, to_value=hi)]
    )


class FlightNode(GraphNode):
    """Pitch-plane flight of the rocket driven by /stand/thrust (see module docstring)."""

    def __init__(self) -> None:
        super().__init__('flight')
        self._warned: dict[str, float] = {}
        self.declare_parameter(
            'elevation_deg', 45.0, _fp('launch elevation theta_0, deg, in (0, 90)', 0.0, 90.0)
        )
        self.declare_parameter(
            'rocket',
            'r127',
            ParameterDescriptor(
                description='rocket data file (path) or shipped name (srm_flight/data/rockets)'
            ),
        )
        self.declare_parameter(
            'reference_thrust',
            '',
            ParameterDescriptor(
                description='nominal thrust source (bag dir, .csv, .eng) for the d_* fields of '
                '/flight/summary; '
                'empty = none'
            ),
        )
        self.declare_parameter(
            'state_rate_hz', 25.0, _fp('/flight/state publish rate, Hz (flight time)', 1.0, 1000.0)
        )
        self.declare_parameter(
            'path_rate_hz', 5.0, _fp('/flight/path publish rate, Hz (wall time)', 0.1, 50.0)
        )
        self.declare_parameter(
            'live_rtol',
            1e-4,
            _fp('relative tolerance of the incremental flight behind /flight/state during the burn '
                '(display only: /flight/summary is flown from the whole record at the offline 1e-5)',
                1e-8, 1e-3),
        )
        self.declare_parameter('ignition_threshold_n', 500.0, _fp('thrust starting a flight, N', 1e-3, 1e7))
        self.declare_parameter(
            'burnout_fraction', 0.02, _fp('burnout: thrust below this fraction of the peak', 1e-4, 0.5)
        )
        self.declare_parameter(
            'burnout_hold_s', 0.05, _fp('time below the burnout level to declare burnout, s', 0.001, 10.0)
        )
        self.declare_parameter(
            'stream_timeout_s', 0.5, _fp('no thrust for this long (wall) ends the burn, s', 0.01, 60.0)
        )
        self.declare_parameter(
            'max_gap_s', 0.05, _fp('thrust time steps longer than this are reported, s', 1e-4, 10.0)
        )
        # issue 13: a dispersion around the measured thrust, after the deterministic summary
        self.declare_parameter(
            'dispersion_samples',
            200,
            ParameterDescriptor(
                description='Monte Carlo samples flown after burnout (0 = none); /flight/summary is '
                're-published with the dispersion fields',
                integer_range=[IntegerRange(from_value=0, to_value=5000, step=1)],
            ),
        )
        self.declare_parameter(
            'dispersion_seed',
            0,
            ParameterDescriptor(
                description='random seed of the dispersion',
                integer_range=[IntegerRange(from_value=0, to_value=2**31 - 1, step=1)],
            ),
        )
        self.declare_parameter(
            'dispersion_confidence',
            0.9973,
            _fp('share of the impacts inside the safety interval of /flight/summary', 0.5, 0.99999),
        )
        self.declare_parameter(
            'dispersion_timeout_s',
            120.0,
            _fp('give the dispersion up after this long (wall), s', 1.0, 3600.0),
        )
        gp = self.get_parameter
        self.elevation_deg = float(gp('elevation_deg').value)
        check_elevation(self.elevation_deg, name='parameter elevation_deg')
        self.rocket_name = str(gp('rocket').value)
        try:
            self.rocket = load_rocket(self.rocket_name)
        except FlightError as exc:
            raise FlightInputError(f'parameter rocket: {exc}') from None
        self.state_dt = 1.0 / float(gp('state_rate_hz').value)
        self.path_dt = 1.0 / float(gp('path_rate_hz').value)
        self.live_rtol = float(gp('live_rtol').value)
        self.ignition_n = float(gp('ignition_threshold_n').value)
        self.burnout_fraction = float(gp('burnout_fraction').value)
        self.hold = float(gp('burnout_hold_s').value)
        self.timeout = float(gp('stream_timeout_s').value)
        self.max_gap = float(gp('max_gap_s').value)
        self.reference_source = str(gp('reference_thrust').value)
        self.disp_n = int(gp('dispersion_samples').value)
        self.disp_seed = int(gp('dispersion_seed').value)
        self.disp_conf = float(gp('dispersion_confidence').value)
        self.disp_timeout = float(gp('dispersion_timeout_s').value)
        self._disp_pool: Any = None
        self._disp_job: Any = None  # (future, summary message, wall start)
        self.reference: Summary | None = None
        if self.reference_source:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter('always')
                try:
                    self.reference = simulate(
                        self.rocket, load_thrust(self.reference_source), elevation_deg=self.elevation_deg
                    ).summary
                except FlightError as exc:
                    raise FlightInputError(f'parameter reference_thrust: {exc}') from None
            self._log_warnings(caught)
            self.get_logger().info(f'reference {self.reference_source}: range {self.reference.range:.1f} m')
        stab = self.rocket.stability_report
        (self.get_logger().info if stab.stable else self.get_logger().warn)(
            f'{self.rocket.name}: {stab.describe()}'
        )

        latched = QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        self.pub_state = self.create_publisher(
            FlightState, topics.FLIGHT_STATE.name, qos_profile(topics.FLIGHT_STATE)
        )
        self.pub_path = self.create_publisher(Path, topics.FLIGHT_PATH.name, qos_profile(topics.FLIGHT_PATH))
        self.pub_summary = self.create_publisher(
            FlightSummary, topics.FLIGHT_SUMMARY.name, qos_profile(topics.FLIGHT_SUMMARY)
        )
        # /stand/thrust at 1 kHz: one executor callback per message would cost a third of a
        # core in rclpy, so the subscription lives on a helper node that is never spun and a
        # 20 Hz timer drains it, reading stamp and force.x from the raw CDR in place. Its
        # reader keeps every sample it has not taken yet (keep-all: a sample waiting in the
        # queue is not acknowledged, so a fast replay waits for us instead of losing thrust).
        self._rx_node = rclpy.create_node(
            'flight_thrust_rx', context=self.context, start_parameter_services=False
        )
        self._thrust_sub = self._rx_node.create_subscription(
            WrenchStamped,
            topics.STAND_THRUST.name,
            lambda _msg: None,
            QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE),
            raw=True,
        )
        self.watch_endpoint(self._thrust_sub)
        self.create_timer(0.05, self._on_timer)
        self.create_subscription(FiringInfo, topics.STAND_FIRING.name, self._on_firing, latched)
        self.create_subscription(ReplayStatus, topics.REPLAY_STATUS.name, self._on_replay, 10)
        self.firing: FiringInfo | None = None
        self._expected_thrust: int | None = None  # from the FINISHED replay status
        self._replay_seen = -math.inf  # wall time of the last status of a playing replay
        self._reset()
        self.get_logger().info(
            f'flight node ready: elevation {self.elevation_deg:g} deg, rocket {self.rocket_name}'
        )

    # -- bookkeeping ------------------------------------------------------------------------
    def _reset(self) -> None:
        self.mode = _WAITING
        self.first_ns: int | None = None  # stamp of the first thrust sample of this record
        self.incomplete: list[str] = []  # why this flight cannot be trusted (empty = complete)
        self.flight: Flight | None = None
        self.table: ThrustTable | None = None
        self.t0_ns = 0
        self.last_ns: int | None = None
        self.prev_sample: tuple[int, float] | None = None
        self.peak = 0.0
        self.last_above = 0.0
        self.last_wall = time.monotonic()
        self.next_state_t = 0.0
        self.last_path_wall = 0.0
        self.path_poses: list[PoseStamped] = []
        self._warned = {}

    def _warn(self, key: str, text: str) -> None:
        now = time.monotonic()
        if now - self._warned.get(key, -math.inf) >= 2.0:
            self._warned[key] = now
            self.get_logger().warn(text)

    def _log_warnings(self, caught: list[Any]) -> None:
        for w in caught:
            self._warn(str(w.message)[:60], str(w.message))

    def _on_firing(self, msg: FiringInfo) -> None:
        first, self.firing = self.firing is None, msg
        if first and self.first_ns is not None:  # the firing came in after the first thrust samples
            self._check_start(self.first_ns)
            return
        if self.mode != _FLYING:
            self.get_logger().info(
                f'new firing: motor {msg.motor!r}, T_i {msg.grain_temperature:g} K, scenario {msg.scenario!r}'
            )
            self._reset()

    # -- thrust input -------------------------------------------------------------------------
    def _on_thrust_raw(self, buf: bytes) -> None:
        try:
            ns, F = decode_wrench_stamped(buf)
        except (struct.error, ValueError) as exc:
            self._warn('cdr', f'/stand/thrust: undecodable message of {len(buf)} bytes skipped ({exc})')
            return
        self._on_sample(ns, F)

    def _drain_thrust(self) -> None:
        sub = self._thrust_sub
        for _ in range(5000):
            with sub.handle:
                taken = sub.handle.take_message(sub.msg_type, True)
            if taken is None:
                return
            self.count_consumed_message(sub.topic_name)
            self._on_thrust_raw(taken[0])

    def destroy_node(self) -> None:
        """Destroy the helper receive node too."""
        self._rx_node.destroy_node()
        super().destroy_node()

    def _on_sample(self, ns: int, F: float) -> None:
        if not math.isfinite(F):
            self._warn('nan', f'/stand/thrust: non-finite thrust {F} at stamp {ns * 1e-9:.6f} s skipped')
            return
        if self.last_ns is not None and ns <= self.last_ns:
            if self.mode == _DONE or self.last_ns - ns > 1_000_000_000:
                self.get_logger().info('/stand/thrust: time jumped back: new record')
                self._reset()
            else:
                self._warn(
                    'back',
                    f'/stand/thrust: time goes backwards ({ns * 1e-9:.6f} s after '
                    f'{self.last_ns * 1e-9:.6f} s): sample skipped',
                )
                return
        if F < 0.0:
            if -max(self.burnout_fraction * self.peak, self.ignition_n) > F:
                self._warn('neg', f'/stand/thrust: negative thrust {F:.1f} N skipped')
                return
            F = 0.0
        if self.last_ns is not None and (ns - self.last_ns) * 1e-9 > self.max_gap and self.mode == _FLYING:
            self._warn(
                'gap',
                f'/stand/thrust: gap of {(ns - self.last_ns) * 1e-6:.1f} ms in the thrust '
                'stream: bridged linearly',
            )
            self._incomplete(
                f'gap of {(ns - self.last_ns) * 1e-6:.1f} ms in the thrust at '
                f't = {(self.last_ns - self.t0_ns) * 1e-9:.3f} s'
            )
        if self.first_ns is None:
            self.first_ns = ns
            self._check_start(ns)
        self.last_ns = ns
        self.last_wall = time.monotonic()
        if self.mode == _WAITING:
            if self.ignition_n <= F:
                self._ignite(ns, F)
            else:
                self.prev_sample = (ns, F)
            return
        if self.mode == _DONE or self.table is None:
            return
        t = (ns - self.t0_ns) * 1e-9
        self.table.append(t, F)
        self.peak = max(self.peak, F)
        if self.burnout_fraction * self.peak <= F:
            self.last_above = t
        elif t - self.last_above >= self.hold:
            self._complete()
            return
        t_int = t - self.hold
        if t_int >= self.next_state_t:
            self._advance(t_int)
            self.next_state_t = t_int + self.state_dt

    def _incomplete(self, reason: str) -> None:
        if reason not in self.incomplete:
            self.incomplete.append(reason)

    def _check_start(self, ns: int) -> None:
        """The first thrust sample must be at the start of the firing (not seconds into it)."""
        f = self.firing
        if f is None:
            return
        start = int(f.header.stamp.sec) * 1_000_000_000 + int(f.header.stamp.nanosec)
        if start > 0 and (ns - start) * 1e-9 > self.max_gap:
            self._incomplete(f'thrust record began {(ns - start) * 1e-9:.3f} s after the start of the firing')

    def _ignite(self, ns: int, F: float) -> None:
        if self.prev_sample is None:
            self._incomplete(f'thrust record began after ignition (first sample already {F:.0f} N)')
        t0_ns, F0 = self.prev_sample if self.prev_sample is not None else (ns, F)
        self.t0_ns = t0_ns
        self.table = ThrustTable([0.0], [F0])
        if ns != t0_ns:
            self.table.append((ns - t0_ns) * 1e-9, F)
        self.peak = max(F, F0)
        self.last_above = (ns - t0_ns) * 1e-9
        # error-controlled steps (not one per thrust sample) at a display tolerance: the 10 %
        # CPU budget at 1 kHz (rtol 1e-4 against 1e-5: 30 % fewer CPU, speed within 0.02 %)
        self.flight = Flight(
            self.rocket,
            self.table,
            elevation_deg=self.elevation_deg,
            output_dt=self.state_dt,
            knot_steps=False,
            rtol=self.live_rtol,
        )
        self.mode = _FLYING
        self.next_state_t = 0.0
        self.get_logger().info(f'ignition at stamp {ns * 1e-9:.6f} s ({F:.0f} N)')

    def _advance(self, t: float) -> None:
        assert self.flight is not None
        if t <= self.flight.t:
            return
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter('always')
                self.flight.advance(t)
            self._log_warnings(caught)
        except FlightError as exc:
            self.get_logger().error(f'flight integration failed: {exc}; waiting for the next firing')
            self.mode = _DONE
            self.problems.append(f'flight integration failed: {exc}'.splitlines()[0])
            self.results['status'] = 'FAILED'
            self.mark_done()
            return
        self._publish_state()
        now = time.monotonic()
        if now - self.last_path_wall >= self.path_dt:
            self.last_path_wall = now
            self.pub_path.publish(self._path_msg(self.path_poses))

    def _on_replay(self, msg: ReplayStatus) -> None:
        if msg.state in (ReplayStatus.STATE_PLAYING, ReplayStatus.STATE_PAUSED):
            self._replay_seen = time.monotonic()
        elif msg.state == ReplayStatus.STATE_FINISHED and self._expected_thrust is None:
            counts = dict(zip(msg.topic_names, msg.topic_counts, strict=False))
            self._expected_thrust = int(counts.get(self._thrust_sub.topic_name, 0))

    def _on_timer(self) -> None:
        self._drain_thrust()
        self._poll_dispersion()
        name = self._thrust_sub.topic_name
        if self._expected_thrust is not None and self.consumed.get(name, 0) >= self._expected_thrust:
            # the replay has finished and we have every sample it published
            if self.mode == _FLYING:
                self._incomplete(f'the replay ended {self._t_last():.3f} s after ignition, before burnout')
                self._complete()
            elif self.mode == _WAITING and not self.graph_done:
                what = 'no thrust' if self._expected_thrust == 0 else 'no ignition in the thrust'
                self.get_logger().info(f'the replay published {what} on {name}: nothing to fly')
                self.results['status'] = 'NONE'
                self.mark_done()
        elif (self.mode == _FLYING and time.monotonic() - self.last_wall > self.timeout
              and time.monotonic() - self._replay_seen > self.timeout):
            self._incomplete(f'{name} stopped {self._t_last():.3f} s after ignition, before burnout '
                             f'(silent for {self.timeout:g} s)')
            self._complete()

    def _t_last(self) -> float:
        return ((self.last_ns or self.t0_ns) - self.t0_ns) * 1e-9

    def on_shutdown(self, executor: Any) -> None:
        """Stopped in flight: publish the shortened flight, marked INCOMPLETE."""
        self._stop_dispersion('the graph stopped')
        self._drain_thrust()
        if self.mode == _FLYING:
            self._incomplete(f'the graph stopped {self._t_last():.3f} s after ignition, before burnout')
            self._complete()

    # -- output -------------------------------------------------------------------------------
    def _stamp(self, t: float) -> Any:
        ns = self.t0_ns + round(t * 1e9)
        st = FlightState().header.stamp
        st.sec, st.nanosec = divmod(ns, 1_000_000_000)
        return st

    def _state_msg(self, t: float, st: State, phase: int) -> FlightState:
        v, theta, phi, omega, x, y, m = st.v, st.theta, st.phi, st.omega, st.x, st.y, st.m
        msg = FlightState()
        msg.header.stamp = self._stamp(t)
        msg.header.frame_id = FRAME
        msg.phase = phase
        msg.t, msg.x, msg.y, msg.v = t, x, y, v
        msg.mach = v / isa_scalar(y)[3]
        msg.alpha, msg.omega, msg.phi, msg.theta = phi - theta, omega, phi, theta
        msg.mass = m
        msg.thrust = self.table.at(t)[0] if self.table is not None and phase <= Phase.POWERED else 0.0
        return msg

    def _pose(self, t: float, x: float, y: float, phi: float) -> PoseStamped:
        p = PoseStamped()
        p.header.stamp = self._stamp(t)
        p.header.frame_id = FRAME
        p.pose.position.x, p.pose.position.z = x, y
        # body axis pitched up by phi about -y (x downrange, z up): quaternion about y by -phi
        p.pose.orientation.y = math.sin(-phi / 2)
        p.pose.orientation.w = math.cos(-phi / 2)
        return p

    def _path_msg(self, poses: list[PoseStamped]) -> Path:
        path = Path()
        path.header.frame_id = FRAME
        path.header.stamp = poses[-1].header.stamp if poses else self.get_clock().now().to_msg()
        path.poses = poses
        return path

    def _publish_state(self) -> None:
        assert self.flight is not None
        s = self.flight.state
        self.pub_state.publish(self._state_msg(self.flight.t, s, int(self.flight.phase)))
        if len(self.path_poses) < 2000:
            self.path_poses.append(self._pose(self.flight.t, s.x, s.y, s.phi))

    def _complete(self) -> None:
        assert self.flight is not None
        self.mode = _DONE
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter('always')
                # The summary is flown from the whole received record through the offline
                # path (condition_thrust + simulate, as `srm fly`): the same numbers as
                # `srm fly` on the same thrust. The incremental flight fed /flight/state.
                result = self._fly_record()
            self._log_warnings(caught)
        except FlightError as exc:
            self.get_logger().error(f'flight not completed: {exc}')
            self.problems.append(f'flight not completed: {exc}'.splitlines()[0])
            self.results['status'] = 'FAILED'
            if self.incomplete:  # cut short: say so on /flight/summary too (no trajectory to give)
                self._incomplete(f'flight not completed: {exc}'.splitlines()[0])
                msg = FlightSummary()
                msg.header.stamp = self._stamp(self._t_last())
                msg.header.frame_id = FRAME
                for name in ('elevation', 'range', 'apogee', 'burnout_speed', 'burnout_time', 'max_alpha',
                             'flight_time', 'rail_exit_speed', 'rail_exit_time', 'total_impulse',
                             'critical_period', 'pitch_period', 'misalignment_angle', 'misalignment_offset',
                             'dispersion_confidence', 'range_mean', 'range_sigma', 'safety_range_low',
                             'safety_range_high', 'apogee_mean', 'apogee_sigma', 'max_alpha_q99865',
                             'fraction_unstable', 'fraction_not_completed'):
                    setattr(msg, name, math.nan)
                msg.elevation = math.radians(self.elevation_deg)
                msg.rocket, msg.thrust_source = self.rocket.source, self._thrust_sub.topic_name
                msg.status = FlightSummary.STATUS_INCOMPLETE
                msg.status_reason = '; '.join(self.incomplete)
                for name in ('range', 'apogee', 'burnout_speed', 'max_alpha', 'flight_time',
                             'rail_exit_speed'):
                    setattr(msg, f'd_{name}', math.nan)
                self.pub_summary.publish(msg)
            self.mark_done()
            return
        dec = result.decimated(2000)
        self.pub_path.publish(
            self._path_msg(
                [
                    self._pose(float(t), float(x), float(y), float(p))
                    for t, x, y, p in zip(dec['t'], dec['x'], dec['y'], dec['phi'], strict=True)
                ]
            )
        )
        last = len(result.t) - 1
        self.pub_state.publish(
            self._state_msg(
                float(result.t[last]),
                State(
                    v=float(result.v[last]),
                    theta=float(result.theta[last]),
                    phi=float(result.phi[last]),
                    omega=float(result.omega[last]),
                    x=float(result.x[last]),
                    y=0.0,
                    m=float(result.m[last]),
                ),
                int(Phase.IMPACT),
            )
        )
        summary_msg = self._summary_msg(result)
        self.pub_summary.publish(summary_msg)
        s = result.summary
        text = (
            f'impact: range {s.range:.1f} m, apogee {s.apogee:.1f} m, burnout speed '
            f'{s.burnout_speed:.1f} m/s, max |alpha| {math.degrees(s.max_alpha):.2f} deg, '
            f'time of flight {s.flight_time:.2f} s'
        )
        self.results.update(status='INCOMPLETE' if self.incomplete else 'COMPLETE', range=s.range,
                            apogee=s.apogee, reason='; '.join(self.incomplete))
        if self.incomplete:
            reason = '; '.join(self.incomplete)
            self.problems.append(f'flight INCOMPLETE: {reason}')
            self.get_logger().error(f'flight INCOMPLETE ({reason}): {text} is that of a shortened flight')
        else:
            self.get_logger().info(text)
        if not self._start_dispersion(summary_msg):
            self.mark_done()

    def _fly_record(self) -> FlightResult:
        """The flight of the whole received thrust record, conditioned as offline (``srm fly``)."""
        assert self.table is not None
        curve = condition_thrust(
            np.asarray(self.table.t),
            np.asarray(self.table.F),
            name=self._thrust_sub.topic_name,
            ignition_fraction=self.burnout_fraction,
            max_gap=self.max_gap,
            check_gaps=False,  # gaps were already reported (INCOMPLETE) as they arrived
            note='live record',
        )
        return simulate(self.rocket, curve, elevation_deg=self.elevation_deg)

    # -- dispersion after burnout (issue 13) -----------------------------------------------------
    def _start_dispersion(self, msg: FlightSummary) -> bool:
        """Fly ``dispersion_samples`` perturbed copies in a worker process; False if none."""
        if self.disp_n <= 0 or self.incomplete or self.table is None or not math.isfinite(msg.range):
            return False
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        from srm_flight.dispersion import node_dispersion

        T_meas = None
        if self.firing is not None and math.isfinite(self.firing.grain_temperature):
            T_meas = float(self.firing.grain_temperature)
        tab = self.table
        n_k = sum(1 for t in tab.t if t <= msg.burnout_time + 0.5)  # the burn and its tail
        try:
            if self._disp_pool is None:  # a fresh interpreter (no fork of the rclpy process)
                ctx = multiprocessing.get_context('spawn')
                self._disp_pool = ProcessPoolExecutor(max_workers=1, mp_context=ctx)
            fut = self._disp_pool.submit(
                node_dispersion,
                self.rocket_name,
                list(tab.t[:n_k]),
                list(tab.F[:n_k]),
                burnout_time=msg.burnout_time,
                elevation_deg=self.elevation_deg,
                n=self.disp_n,
                seed=self.disp_seed,
                T_meas=T_meas,
                confidence=self.disp_conf,
            )
        except (OSError, RuntimeError) as exc:
            self.get_logger().warn(f'dispersion not started: {exc}')
            return False
        self._disp_job = (fut, msg, time.monotonic())
        self.get_logger().info(f'dispersion: {self.disp_n} samples around the measured thrust, in a worker')
        return True

    def _poll_dispersion(self) -> None:
        if self._disp_job is None:
            return
        fut, msg, start = self._disp_job
        if not fut.done():
            if time.monotonic() - start > self.disp_timeout:
                self._stop_dispersion(f'no result within dispersion_timeout_s = {self.disp_timeout:g} s')
            return
        self._disp_job = None
        try:
            res = fut.result()
        except Exception as exc:  # a worker error: say so, keep the deterministic summary
            self.get_logger().error(f'dispersion failed: {str(exc).splitlines()[0] if str(exc) else exc!r}')
            self.problems.append('dispersion failed')
            self.mark_done()
            return
        msg.has_dispersion = True
        for key, value in res.items():
            if hasattr(msg, key):
                setattr(msg, key, type(getattr(msg, key))(value))
        self.pub_summary.publish(msg)
        self.results['dispersion'] = {k: v for k, v in res.items() if isinstance(v, (int, float))}
        self.get_logger().info(
            f'dispersion ({res["dispersion_samples"]} samples, {res["elapsed_s"]:.1f} s): range '
            f'{res["range_mean"]:.0f} +/- {res["range_sigma"]:.0f} m, {100 * self.disp_conf:.2f} % '
            f'interval [{res["safety_range_low"]:.0f}, {res["safety_range_high"]:.0f}] m'
        )
        self.mark_done()

    def _stop_dispersion(self, why: str) -> None:
        busy = self._disp_job is not None
        if busy:
            self.get_logger().warn(f'dispersion abandoned: {why}')
            self._disp_job = None
            self.mark_done()
        if self._disp_pool is not None:
            if busy:  # a worker still flying: stop it now
                procs = list((getattr(self._disp_pool, '_processes', None) or {}).values())
                self._disp_pool.shutdown(wait=False, cancel_futures=True)
                for proc in procs:
                    proc.terminate()  # our own worker process
            else:  # an idle worker exits at once; waiting lets it release its semaphores
                self._disp_pool.shutdown(wait=True)
            self._disp_pool = None

    def _summary_msg(self, result: FlightResult) -> FlightSummary:
        s = result.summary
        msg = FlightSummary()
        msg.header.stamp = self._stamp(s.flight_time)
        msg.header.frame_id = FRAME
        msg.elevation = result.elevation
        msg.range, msg.apogee = s.range, s.apogee
        msg.burnout_speed, msg.burnout_time = s.burnout_speed, s.burnout_time
        msg.max_alpha, msg.flight_time = s.max_alpha, s.flight_time
        msg.rail_exit_speed = s.rail_exit_speed if math.isfinite(s.rail_exit_speed) else math.nan
        msg.rail_exit_time = s.rail_exit_time
        msg.total_impulse = s.total_impulse
        msg.statically_stable = s.statically_stable
        msg.rocket = self.rocket.source
        msg.thrust_source = self._thrust_sub.topic_name
        msg.status = FlightSummary.STATUS_INCOMPLETE if self.incomplete else FlightSummary.STATUS_COMPLETE
        msg.status_reason = '; '.join(self.incomplete)
        msg.reference_source = self.reference_source
        ref = self.reference
        msg.has_reference = ref is not None
        for name in ('range', 'apogee', 'burnout_speed', 'max_alpha', 'flight_time', 'rail_exit_speed'):
            setattr(msg, f'd_{name}', getattr(s, name) - getattr(ref, name) if ref is not None else math.nan)
        msg.critical_period, msg.pitch_period = s.critical_period, s.pitch_period
        exceeds = s.contract()['burn_exceeds_critical_period']
        msg.burn_exceeds_critical_period = bool(exceeds)
        msg.misalignment_angle, msg.misalignment_offset = s.misalignment_angle, s.misalignment_offset
        msg.has_dispersion = False
        for name in ('dispersion_confidence', 'range_mean', 'range_sigma', 'safety_range_low',
                     'safety_range_high', 'apogee_mean', 'apogee_sigma', 'max_alpha_q99865',
                     'fraction_unstable', 'fraction_not_completed'):
            setattr(msg, name, math.nan)
        return msg


def main(args: list[str] | None = None) -> int:
    """Run the flight node (``python -m srm_flight.flight_node --ros-args ...``)."""
    argv = list(sys.argv[1:] if args is None else args)
    # bad parameter or data file: one line on stdout, exit 1, no traceback
    return run_node(FlightNode, name='flight_node', ros_args=argv, errors=(FlightError,), error_code=1,
                    error_prefix='flight_node: ', error_stream=sys.stdout)


if __name__ == '__main__':
    sys.exit(main())
