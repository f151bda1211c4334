"""ROS 2 node: live spectra and combustion-instability verdict of the stand's pressure blocks.

Subscribes ``/stand/pressure/block`` (SampleBlock), ``/stand/firing`` (FiringInfo,
transient-local: motor, propellant and grain temperature for the predicted axial modes and
the model reference; parameters override) and ``/stand/replay/status`` (end of data).
Publishes per STFT hop ``/analysis/spectrum`` (Spectrum), ``/analysis/status``
(InstabilityStatus), ``/analysis/mean_pressure`` (sensor_msgs/FluidPressure), when an
event closes ``/analysis/events`` (InstabilityEvent), and ``/diagnostics``
(diagnostic_msgs/DiagnosticArray, on every level change and at 1 Hz). Open events are
closed and published at end of data (replay finished, or ``idle_timeout`` without
blocks), on a new record and at shutdown.

All the analysis is :class:`srm_analysis.pipeline.Analyzer`, the same class ``srm analyze``
runs offline.

Latency: each executor callback takes every block already queued behind the one it got; the
sensors whose frames these blocks complete are fed together (``Analyzer.feed_group``: one
stacked pass over the burst, the same statuses bit for bit as one sensor after the other),
and their statuses go out before the mean pressure, spectrum and response of those hops.
"""

from __future__ import annotations

import array
import math
import sys
import time
from collections import deque
from dataclasses import fields
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import FluidPressure

from srm_analysis.detection import LEVEL_NAMES, PERTURBED, UNSTABLE, Event, flag_names
from srm_analysis.errors import AnalysisError, ResponseError
from srm_analysis.operating_point import predict_at_operating_point
from srm_analysis.pipeline import AnalysisConfig, Analyzer, Status, build_modes, build_reference
from srm_analysis.response_msg import prediction_to_msg
from srm_interfaces.msg import (
    FiringInfo,
    InstabilityEvent,
    InstabilityStatus,
    ReplayStatus,
    ResponsePrediction,
    SampleBlock,
    Spectrum,
)
from srm_stand import topics
from srm_stand.base_node import GraphNode, qos_profile, run_node
from srm_stand.errors import DataFileError

__all__ = ['PARAMETERS', 'AnalysisNode', 'main']

_F = float('inf')
#: default depth of the per-hop output topics: this long of hops of this many sensors
_OUTPUT_SECONDS, _OUTPUT_SENSORS = 2.0, 16
#: name -> (description, (min, max) or None); defaults from AnalysisConfig
PARAMETERS: dict[str, tuple[str, tuple[float, float] | None]] = {
    'window_duration': ('STFT window, s (0.2048 s = 4.88 Hz bins at any sample rate)', (1e-3, 60.0)),
    'hop_duration': ('STFT hop, s; one status per hop', (1e-4, 60.0)),
    'frequency_resolution': ('STFT bin spacing, Hz (> 0: window = 1 / this; 0: window_duration)', (0.0, 1e3)),
    'window_length': ('STFT window, samples: > 0 overrides window_duration (0: the duration)', (0, 1 << 22)),
    'hop': ('STFT hop, samples: > 0 overrides hop_duration (0 = from the duration)', (0, 1 << 22)),
    'window': ('scipy.signal window name (periodic)', None),
    'detrend': ("per-frame detrend before windowing: 'none', 'constant' or 'linear'", None),
    'band_low': ('dominant-mode search band, low edge, Hz', (0.0, 1e6)),
    'band_high': ('dominant-mode search band, high edge, Hz', (0.0, 1e6)),
    'interpolation': ("sub-bin peak interpolation: 'gaussian', 'quadratic' or 'none'", None),
    'lobe_bins': ('main-lobe half-width summed for the mode amplitude, bins', (0, 16)),
    'bandpass_low': ('fluctuation band-pass low edge, Hz', (0.1, 1e6)),
    'bandpass_high': ('fluctuation band-pass high edge, Hz', (1.0, 1e6)),
    'bandpass_order': ('Butterworth order per band edge', (1, 10)),
    'smoothing_sigma': ('Gaussian kernel standard deviation of the mean pressure, s', (1e-4, 10.0)),
    'smoothing_mode': ("mean-pressure kernel: 'centred' or 'causal'", None),
    'amplitude_window': ('window of the peak-to-peak / RMS, s (centred on the frame)', (1e-4, 10.0)),
    'ignition_pressure': ('mean pressure marking ignition (reference-curve alignment), Pa', (0.0, 1e9)),
    'valid_min': ('samples below this are SENSOR_FAULT, Pa', (-1e10, 1e10)),
    'valid_max': ('samples above this are SENSOR_FAULT, Pa', (-1e10, 1e10)),
    'n_modes': ('number of predicted axial modes f_k = k a / (2 L)', (1, 50)),
    'mode_tolerance': ('mode tracking: max frequency step within one track, Hz', (0.0, 1e5)),
    'reset_backjump': ('first_index going back by more than this (s) starts a new record', (1e-3, 1e6)),
    'axial_tolerance': ('an oscillation within this fraction of f_1 of f_k is axial mode k', (1e-3, 0.49)),
    'event_history': ('samples kept to refine an event at its close (edges, rates), s', (0.0, 600.0)),
    'edge_bandwidth': ('relative half-bandwidth isolating an event oscillation (envelope)', (0.05, 0.9)),
    'perturbed_threshold': ('amplitude ratio p2p/mean entering PERTURBED', (1e-6, 1.0)),
    'unstable_threshold': ('amplitude ratio p2p/mean entering UNSTABLE', (1e-6, 10.0)),
    'hysteresis': ('a level is left below (1 - hysteresis) x its entry threshold', (0.0, 0.99)),
    'min_duration': ('a level change must persist this long, s', (0.0, 60.0)),
    'overpressure': ('OVERPRESSURE flag threshold, Pa', (1.0, 1e9)),
    'dc_shift_threshold': ('DC_SHIFT flag at this |mean - reference| / reference', (1e-6, 10.0)),
    'min_mean_pressure': ('detection armed only above this mean pressure, Pa', (0.0, 1e9)),
    'max_drop': (
        'detection disarmed if a short (<= 20 ms) average in the frame is below (1 - max_drop) x mean',
        (1e-6, 1.0),
    ),
    'settle_time': ('quasi-steady time before detection is armed, s', (0.0, 60.0)),
}
_EXTRA: dict[str, tuple[Any, str, tuple[float, float] | None]] = {
    'motor': ('', 'motor data file (name or path); empty = from /stand/firing', None),
    'propellant': ('', 'propellant data file; empty = from /stand/firing or the motor file', None),
    'grain_temperature': (math.nan, 'grain temperature T_i, K; NaN = from /stand/firing', None),
    'reference': ('model', "DC-shift reference: 'model' (equilibrium pressure), 'bag' or 'none'", None),
    'reference_bag': ('', "nominal firing bag for reference 'bag'", None),
    'reference_sensor': ('', 'pressure sensor of the reference bag (empty = first)', None),
    'publish_spectrum': (True, 'publish /analysis/spectrum', None),
    'publish_response': (True, 'publish /analysis/response (QSHOD response at the operating point)', None),
    'spectrum_every': (1, 'publish every n-th spectrum frame', (1, 1000)),
    'idle_timeout': (
        1.0,
        'no block for this long after data = end of data (close events), s; 0 = never',
        (0.0, 3600.0),
    ),
    'output_depth': (
        0,
        'keep-last depth of the per-hop outputs (status, spectrum, mean pressure, response); '
        f'0 = {_OUTPUT_SECONDS:g} s of hops of {_OUTPUT_SENSORS} sensors (a reliable writer overwrites '
        'what a busy subscriber, e.g. the recorder, has not acknowledged yet)',
        (0, 1000000),
    ),
    'firing_wait': (
        0.5,
        'blocks arriving before /stand/firing are held this long for it (analysed whole with '
        'the motor reference), s; 0 = analyse at once',
        (0.0, 60.0),
    ),
}
_DIAG_LEVEL = {0: DiagnosticStatus.OK, 1: DiagnosticStatus.WARN, 2: DiagnosticStatus.ERROR}
#: blocks taken from the queue per round, and rounds per executor callback
_DRAIN_MAX, _DRAIN_ROUNDS = 256, 8


def _stamp(msg_stamp: Any, ns: int) -> None:
    sec, nsec = divmod(int(ns), 1_000_000_000)
    msg_stamp.sec, msg_stamp.nanosec = int(sec), int(nsec)


class AnalysisNode(GraphNode):
    """Live analysis node (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__('analysis_node')
        defaults = AnalysisConfig()
        for f in fields(AnalysisConfig):
            desc, rng = PARAMETERS[f.name]
            self._declare(f.name, getattr(defaults, f.name), desc, rng)
        for name, (default, desc, rng) in _EXTRA.items():
            self._declare(name, default, desc, rng)
        values = {f.name: self.get_parameter(f.name).value for f in fields(AnalysisConfig)}
        self.config = AnalysisConfig.from_mapping(values)  # AnalysisConfigError names the parameter
        p = self.get_parameter
        self.publish_spectrum = bool(p('publish_spectrum').value)
        self.spectrum_every = int(p('spectrum_every').value)
        self.idle_timeout = float(p('idle_timeout').value)
        self.firing_wait = float(p('firing_wait').value)
        self.firing: FiringInfo | None = None
        self.analyzer = self._make_analyzer()
        # Blocks that arrive before /stand/firing (another topic: DDS does not order them)
        # wait for it, so that the record is analysed whole with its motor's reference.
        self._held: list[SampleBlock] = []
        self._firing_given_up = False  # firing_wait expired once: blocks are no longer held
        self._held_since = 0.0
        latched = QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        t = topics
        # per-hop outputs: one message per hop per sensor, published in bursts of all sensors
        self.output_depth = int(p('output_depth').value) or max(
            t.ANALYSIS_STATUS.depth,
            math.ceil(_OUTPUT_SENSORS * _OUTPUT_SECONDS / max(self.config.hop_duration, 1e-4)),
        )
        depth = self.output_depth
        self.pub_spectrum = self.create_publisher(
            Spectrum, t.ANALYSIS_SPECTRUM.name, qos_profile(t.ANALYSIS_SPECTRUM, depth=depth)
        )
        self.pub_status = self.create_publisher(
            InstabilityStatus, t.ANALYSIS_STATUS.name, qos_profile(t.ANALYSIS_STATUS, depth=depth)
        )
        self.pub_event = self.create_publisher(
            InstabilityEvent, t.ANALYSIS_EVENTS.name, qos_profile(t.ANALYSIS_EVENTS)
        )
        self.pub_mean = self.create_publisher(
            FluidPressure, t.ANALYSIS_MEAN_PRESSURE.name, qos_profile(t.ANALYSIS_MEAN_PRESSURE, depth=depth)
        )
        self.pub_diag = self.create_publisher(DiagnosticArray, t.DIAGNOSTICS.name, qos_profile(t.DIAGNOSTICS))
        self.pub_response = self.create_publisher(
            ResponsePrediction, t.ANALYSIS_RESPONSE.name, qos_profile(t.ANALYSIS_RESPONSE, depth=depth)
        )
        self.publish_response_enabled = bool(p('publish_response').value)
        self._warned: set[str] = set()
        # keep-all: a block waiting in our queue is not acknowledged, so a fast replay is slowed
        # down to our pace instead of overwriting blocks we have not taken yet
        keep_all = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
        self._block_sub = self.create_subscription(
            SampleBlock, topics.STAND_PRESSURE_BLOCK.name, self._on_block, keep_all
        )
        self.create_subscription(FiringInfo, topics.STAND_FIRING.name, self._on_firing, latched)
        self.create_subscription(ReplayStatus, topics.REPLAY_STATUS.name, self._on_replay, 10)
        self._last: dict[str, Status] = {}
        self._next_index: dict[str, int] = {}  # sensor -> first_index expected next (continuity)
        self._expected_blocks: int | None = None  # from the FINISHED replay status
        self._finished_at = 0.0
        self._last_block = 0.0
        self._open_data = False
        self._spectrum_count = 0
        self.events_published = 0
        self._pending: dict[str, _Pending] = {}  # sensor -> samples waiting to complete a frame
        self._due: list[str] = []  # sensors whose pending samples complete a frame (_flush_due)
        self._rates: dict[str, float] = {}  # sensor -> sample rate of its last block
        self._products: deque[tuple[Status, InstabilityStatus]] = deque()  # published after the verdicts
        self.create_timer(1.0, self._on_timer)
        self.get_logger().info(
            f'analysis: window {self.config.window_seconds:g} s hop {self.config.hop_duration:g} s '
            f'({self.config.window}), '
            f'reference {self.analyzer.reference.kind if self.analyzer.reference else "none"}, '
            f'modes {[round(f, 1) for f in self.analyzer.modes]} Hz'
        )

    # ----------------------------------------------------------------- set-up
    def _declare(self, name: str, default: Any, description: str, rng: tuple[float, float] | None) -> None:
        d = ParameterDescriptor(description=description)
        if rng is not None and isinstance(default, bool):
            pass
        elif rng is not None and isinstance(default, int):
            d.integer_range = [IntegerRange(from_value=int(rng[0]), to_value=int(rng[1]), step=1)]
        elif rng is not None and isinstance(default, float):
            d.floating_point_range = [
                FloatingPointRange(from_value=float(rng[0]), to_value=float(rng[1]), step=0.0)
            ]
        self.declare_parameter(name, default, d)

    def _source(self) -> tuple[str, str, float]:
        p = self.get_parameter
        f = self.firing
        motor = p('motor').value or (f.motor if f else '')
        prop = p('propellant').value or (f.propellant if f else '')
        t_i = float(p('grain_temperature').value)
        if not math.isfinite(t_i) and f is not None:
            t_i = float(f.grain_temperature)
        return motor, prop, t_i

    def _make_analyzer(self) -> Analyzer:
        p = self.get_parameter
        motor, prop, t_i = self._source()
        modes, notes = build_modes(motor, prop, n_modes=self.config.n_modes)
        reference, notes2 = build_reference(
            p('reference').value,
            motor=motor,
            propellant=prop,
            grain_temperature=t_i,
            reference_bag=p('reference_bag').value,
            reference_sensor=p('reference_sensor').value,
            config=self.config,
        )
        # said when this analyzer gets its first block (not for the one built at start-up
        # that a /stand/firing replaces before any data)
        self._analyzer_notes = notes + notes2
        analyzer = Analyzer(self.config, reference=reference, modes=modes, keep_psd=self.publish_spectrum)
        analyzer.defer_refinement = True  # statuses first; events refined after (refine_pending)
        return analyzer

    # ----------------------------------------------------------------- callbacks
    def _on_firing(self, msg: FiringInfo) -> None:
        same = (
            self.firing is not None
            and msg.motor == self.firing.motor
            and msg.propellant == self.firing.propellant
            and msg.grain_temperature == self.firing.grain_temperature
            and msg.scenario == self.firing.scenario
            and msg.header.stamp == self.firing.header.stamp
        )
        if same:
            return
        if self.analyzer.sensors or self._pending:
            self._flush()
            self._publish_products()
            self._publish_events(self.analyzer.reset())
        self.firing = msg
        self.analyzer = self._make_analyzer()
        self.get_logger().info(
            f'firing {msg.scenario or "?"}: motor {msg.motor}, propellant {msg.propellant}, '
            f'T_i {msg.grain_temperature:g} K; modes {[round(f, 1) for f in self.analyzer.modes]}'
        )
        self._release_held()

    def _on_replay(self, msg: ReplayStatus) -> None:
        if msg.state != ReplayStatus.STATE_FINISHED or self.graph_done:
            return
        counts = dict(zip(msg.topic_names, msg.topic_counts, strict=False))
        self._expected_blocks = int(counts.get(self._block_sub.topic_name, 0))
        self._finished_at = time.monotonic()
        self._check_finished()

    def _check_finished(self) -> None:
        """At the replay's end: all its blocks taken -> end of data; nothing for us -> say so once."""
        if self._expected_blocks is None or self.graph_done:
            return
        got = self.consumed.get(self._block_sub.topic_name, 0)
        if got < self._expected_blocks:
            if time.monotonic() - self._finished_at > max(self.idle_timeout, 1.0):
                self._problem(f'{self._block_sub.topic_name}: received {got} of the {self._expected_blocks} '
                              'blocks the replay published: the analysis is INCOMPLETE')
            else:
                return  # the rest is still in our queue
        if self._expected_blocks == 0 and got == 0:
            name = self._block_sub.topic_name
            self.get_logger().info(f'the replay published no {name}: nothing to analyse')
        if self._open_data:
            self.end_of_data('end_of_data')
        self.results['blocks'] = got
        self.results['complete'] = not self.problems
        self.mark_done()

    def _problem(self, text: str) -> None:
        """A result that must not be trusted: logged as an error, reported to the launcher."""
        if text not in self.problems:
            self.problems.append(text)
            self.get_logger().error(text)

    def _check_continuity(self, msg: SampleBlock) -> None:
        """First-sample index and stamps of the stream: a late start or a gap is a problem."""
        sid, first = msg.sensor_id, int(msg.first_index)
        expected = self._next_index.get(sid)
        if expected is None:
            f = self.firing
            if f is not None:
                start = int(f.header.stamp.sec) * 1_000_000_000 + int(f.header.stamp.nanosec)
                stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
                block_ns = len(msg.samples) / max(float(msg.sample_rate), 1e-9) * 1e9
                if start > 0 and stamp - start > 1.5 * block_ns:
                    self._problem(f'{sid}: pressure record began {(stamp - start) * 1e-9:.3f} s after the '
                                  f'start of the firing (first block index {first}): '
                                  'the analysis is INCOMPLETE')
        elif first > expected:
            self._problem(f'{sid}: gap of {first - expected} samples in the pressure blocks at index '
                          f'{expected}: the analysis is INCOMPLETE')
        self._next_index[sid] = max(first + len(msg.samples), expected or 0)

    def _on_block(self, msg: SampleBlock) -> None:
        """One executor callback: this block and every block queued behind it (see the class
        notes on latency), statuses first, then the secondary outputs."""
        batch = [msg]
        for rounds in range(_DRAIN_ROUNDS + 1):
            for m in batch:
                self._accept(m)
            self._flush_due()
            if rounds == _DRAIN_ROUNDS:
                break  # the rest on the next callback: the secondary outputs are due
            batch = self._take_queued()
            if not batch:
                break
        self._publish_products(preempt=True)
        # the level was flagged with the statuses above; the events closed by these blocks are
        # refined (edges, rates: srm_analysis.envelope) and published now
        self._publish_events(self.analyzer.refine_pending())
        if self._expected_blocks is not None:
            self._check_finished()

    def _take_queued(self, limit: int = _DRAIN_MAX) -> list[SampleBlock]:
        """Up to ``limit`` blocks already waiting in our subscription queue (no executor round trip)."""
        sub, out = self._block_sub, []
        for _ in range(limit):
            with sub.handle:
                taken = sub.handle.take_message(sub.msg_type, False)
            if taken is None:
                break
            out.append(taken[0])
        if out:
            self.count_consumed_message(sub.topic_name, len(out))
        return out

    def _accept(self, msg: SampleBlock) -> None:
        """A received block: held for /stand/firing (once per node: a graph without it is not
        held again and again), or on to the analysis."""
        if self.firing is None and self.firing_wait > 0 and not self._firing_given_up:
            if not self._held:
                self._held_since = time.monotonic()
            self._held.append(msg)
            if time.monotonic() - self._held_since <= self.firing_wait:
                return
            self._give_up_firing()
            return
        self._analyse_block(msg)

    def _give_up_firing(self) -> None:
        self._firing_given_up = True
        self.get_logger().warning(
            f'no {topics.STAND_FIRING.name} within {self.firing_wait:g} s of the first block: '
            'analysing without the motor (no model reference)')
        self._release_held()

    def _release_held(self) -> None:
        """Analyse the blocks held while waiting for /stand/firing, in arrival order."""
        held, self._held = self._held, []
        for m in held:
            self._analyse_block(m)
        self._flush_due()

    def _analyse_block(self, msg: SampleBlock) -> None:
        """Continuity check, then the block joins its sensor's pending samples; they are fed
        to the analyzer once they complete the sensor's next frame, with those of the other
        sensors of the same round of blocks (:meth:`_flush_due`), or at once when the block is
        not a plain continuation (first block, gap, new rate, invalid samples)."""
        for note in self._analyzer_notes:
            self.get_logger().warning(note)
        self._analyzer_notes = []
        sid = msg.sensor_id
        expected = self._next_index.get(sid)
        self._check_continuity(msg)
        self._last_block = time.monotonic()
        self._open_data = True
        try:
            x = np.frombuffer(msg.samples, dtype=np.float64) if len(msg.samples) else np.empty(0)
        except (TypeError, ValueError) as exc:
            self.get_logger().error(
                f'{topics.STAND_PRESSURE_BLOCK.name}: message rejected ({type(exc).__name__}: {exc})'
            )
            return
        c = self.config
        plain = (
            expected == int(msg.first_index)
            and float(msg.sample_rate) == self._rates.get(sid)
            and x.size > 0
            and x.min() >= c.valid_min  # NaN fails both comparisons
            and x.max() <= c.valid_max
        )
        self._rates[sid] = float(msg.sample_rate)
        if not plain:  # first block, gap, new rate, invalid samples: the analyzer says so now
            self._flush(sid)
            self._pending[sid] = _Pending(msg, x)
            self._flush(sid)
            return
        pend = self._pending.get(sid)
        if pend is None:
            self._pending[sid] = pend = _Pending(msg, x)
        else:
            pend.add(x)
        if pend.samples >= self.analyzer.samples_to_frame(sid) and sid not in self._due:
            self._due.append(sid)

    def _flush(self, sid: str | None = None) -> None:
        """Feed the pending samples of ``sid`` (None: of every sensor); publish the statuses."""
        keys = list(self._pending) if sid is None else [sid]
        self._due = [] if sid is None else [d for d in self._due if d != sid]
        for key in keys:
            pend = self._pending.pop(key, None)
            if pend is None or not pend.parts:
                continue
            try:
                result = self.analyzer.feed(pend.block())
            except Exception as exc:
                self.get_logger().error(
                    f'{topics.STAND_PRESSURE_BLOCK.name}: message rejected ({type(exc).__name__}: {exc})'
                )
                continue
            self._publish_result(result)

    def _flush_due(self) -> None:
        """Feed the sensors whose pending samples complete a frame, together
        (``Analyzer.feed_group``: one stacked pass for the frames of one DAQ burst, the same
        statuses as one sensor after the other); publish the statuses."""
        if not self._due:
            return
        due, self._due = self._due, []
        pending = (self._pending.pop(sid, None) for sid in due)
        blocks = [p.block() for p in pending if p is not None and p.parts]
        try:
            results = self.analyzer.feed_group(blocks)
        except Exception as exc:
            self.get_logger().error(
                f'{topics.STAND_PRESSURE_BLOCK.name}: messages of {", ".join(due)} rejected '
                f'({type(exc).__name__}: {exc})'
            )
            return
        for result in results:
            self._publish_result(result)

    def _publish_result(self, result: Any) -> None:
        for note in result.notices:
            self.get_logger().warning(note)
        for st in result.statuses:
            self._publish_status(st)
        self._publish_events(result.events)

    def _on_timer(self) -> None:
        if self._held and time.monotonic() - self._held_since > self.firing_wait:
            self._give_up_firing()
        self._check_finished()
        if (
            self._open_data
            and self.idle_timeout > 0
            and time.monotonic() - self._last_block > self.idle_timeout
        ):
            self.end_of_data('end_of_data')
        self._publish_diagnostics()

    # ----------------------------------------------------------------- outputs
    def on_shutdown(self, executor: SingleThreadedExecutor) -> None:
        """Close and publish the open events (run_node then waits until they are acknowledged)."""
        try:
            self.end_of_data('shutdown')
        except Exception as exc:
            self.get_logger().error(f'open events not published at shutdown ({type(exc).__name__}: {exc})')

    def end_of_data(self, reason: str) -> None:
        """Close and publish open events (end of data / shutdown)."""
        self._release_held()
        self._flush()
        self._publish_products()
        self._publish_events(self.analyzer.finish(reason))
        self._open_data = False

    def _publish_status(self, st: Status) -> None:
        m = InstabilityStatus()
        _stamp(m.header.stamp, st.stamp_ns)
        m.header.frame_id = st.sensor_id
        m.sensor_id = st.sensor_id
        m.frame_index = int(st.frame_index)
        m.time = st.time
        m.level = int(st.level)
        m.flags = int(st.flags)
        m.dominant_frequency = st.dominant_frequency
        m.dominant_amplitude = st.dominant_amplitude
        m.amplitude_ratio = st.amplitude_ratio
        m.peak_to_peak = st.peak_to_peak
        m.rms = st.rms
        m.mean_pressure = st.mean_pressure
        m.reference_pressure = st.reference_pressure
        m.dc_shift = st.dc_shift
        m.dc_shift_relative = st.dc_shift_relative
        m.nearest_mode = int(st.mode_number)
        m.nearest_mode_frequency = st.mode_frequency
        m.armed = bool(st.armed)
        self.pub_status.publish(m)
        prev = self._last.get(st.sensor_id)
        self._last[st.sensor_id] = st
        if st.frame_index >= 0:
            self._products.append((st, m))
        if prev is None or prev.level != st.level or (prev.flags ^ st.flags) & 0b111:
            self._publish_diagnostics()

    def _publish_products(self, *, preempt: bool = False) -> None:
        """Mean pressure, spectrum and response of the statuses published so far: after the
        verdicts of every block taken, so that no sensor's verdict waits for them.

        ``preempt``: a block that arrives meanwhile (the other channels of a DAQ burst) is
        analysed, and its verdict published, before the next product (at most ``_DRAIN_MAX``
        blocks per call, so that the products of a continuous stream still go out).
        """
        taken = 0
        while self._products:
            if preempt and taken < _DRAIN_MAX:
                late = self._take_queued(1)
                if late:
                    taken += 1
                    self._accept(late[0])
                    self._flush_due()
                    continue
            st, m = self._products.popleft()
            fp = FluidPressure()
            fp.header.stamp = m.header.stamp
            fp.header.frame_id = st.sensor_id
            fp.fluid_pressure = st.mean_pressure
            fp.variance = 0.0
            self.pub_mean.publish(fp)
            if self.publish_spectrum and st.psd is not None:
                self._spectrum_count += 1
                if self._spectrum_count % self.spectrum_every == 0:
                    self._publish_spectrum(st, m)
            self.publish_response(st)

    def publish_response(self, status: Status) -> None:
        """Publish the QSHOD response predicted at this hop's operating point (issue 4).

        Operating point: grain temperature (parameter or FiringInfo, K), smoothed mean
        pressure (Pa), dominant frequency (Hz) and measured amplitude ratio; the model's
        p'/p_mean is half the peak-to-peak ratio. Skipped, with one warning per cause, when
        there is no propellant, no finite grain temperature, no burning pressure, or the
        model rejects the point (e.g. E <= 2).
        """
        if not self.publish_response_enabled:
            return
        _, prop, t_i = self._source()
        p_mean, f_dom = status.mean_pressure, status.dominant_frequency
        if not prop or not math.isfinite(t_i):
            self._warn_once('response-source', 'response: no propellant or grain temperature yet '
                            '(parameters propellant/grain_temperature or /stand/firing); not published')
            return
        if not (math.isfinite(p_mean) and p_mean >= self.config.min_mean_pressure and math.isfinite(f_dom)):
            return  # not burning (ignition, tail-off) or no dominant mode in this frame
        amp = status.amplitude_ratio if math.isfinite(status.amplitude_ratio) else 0.0
        try:
            pred = predict_at_operating_point(prop, T_i=t_i, p_mean=p_mean, f_dominant=max(f_dom, 0.0),
                                              amplitude_ratio=min(max(amp, 0.0), 1.999),
                                              mode_frequencies=self.analyzer.modes)
        except (ResponseError, DataFileError) as exc:
            self._warn_once(f'response-{type(exc).__name__}', f'response: {exc}; not published')
            return
        msg = prediction_to_msg(pred, frame_id=status.sensor_id)
        _stamp(msg.header.stamp, status.stamp_ns)
        self.pub_response.publish(msg)

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warning(text)

    def _publish_spectrum(self, st: Status, status_msg: InstabilityStatus) -> None:
        c = self.config
        s = Spectrum()
        s.header = status_msg.header
        s.sensor_id = st.sensor_id
        s.frame_index = int(st.frame_index)
        s.centre_index = max(0, round(st.time * st.sample_rate))
        s.time = st.time
        s.sample_rate = st.sample_rate
        s.bin_spacing = st.bin_spacing
        s.window_length = int(st.window_length)  # this sensor's, from window_duration at its rate
        s.hop = int(st.hop)
        s.window = c.window
        s.detrend = c.detrend or 'none'
        s.psd = array.array('d', st.psd.tobytes())
        s.band_low, s.band_high = c.band_low, c.band_high
        s.dominant_frequency = st.dominant_frequency
        s.dominant_amplitude = st.dominant_amplitude
        self.pub_spectrum.publish(s)

    def _publish_events(self, events: list[Event]) -> None:
        for ev in events:
            m = InstabilityEvent()
            _stamp(m.header.stamp, ev.end_stamp_ns)
            m.header.frame_id = ev.sensor_id
            m.sensor_id = ev.sensor_id
            m.event_id = int(ev.event_id)
            m.level = int(ev.level)
            m.start, m.end = ev.start, ev.end
            _stamp(m.start_stamp, ev.start_stamp_ns)
            _stamp(m.end_stamp, ev.end_stamp_ns)
            m.peak_amplitude_ratio = ev.peak_amplitude_ratio
            m.peak_time = ev.peak_time
            m.peak_frequency = ev.peak_frequency
            m.peak_to_peak = ev.peak_to_peak
            m.mean_pressure_at_peak = ev.mean_pressure_at_peak
            m.median_frequency = ev.median_frequency
            m.max_dc_shift = ev.max_dc_shift
            m.max_dc_shift_relative = ev.max_dc_shift_relative
            m.nearest_mode = int(ev.nearest_mode)
            m.nearest_mode_frequency = ev.nearest_mode_frequency
            m.flags = int(ev.flags)
            m.frames = int(ev.frames)
            m.close_reason = ev.close_reason
            m.edge_method, m.edge_threshold = ev.edge_method, ev.edge_threshold
            m.detect_start, m.detect_end = ev.detect_start, ev.detect_end
            m.growth_rate, m.decay_rate = ev.growth_rate, ev.decay_rate
            m.limit_amplitude_ratio, m.frequency_drift = ev.limit_amplitude_ratio, ev.frequency_drift
            m.mode_kind = ev.mode_kind
            self.pub_event.publish(m)
            self.events_published += 1
            log = self.get_logger().warning if ev.level >= PERTURBED else self.get_logger().info
            log(
                f'{ev.sensor_id}: {LEVEL_NAMES[ev.level]} event {ev.event_id} {ev.start:.3f}-{ev.end:.3f} s, '
                f'peak p2p/mean {ev.peak_amplitude_ratio:.3f} at {ev.peak_frequency:.1f} Hz, '
                f'max DC shift {ev.max_dc_shift_relative:+.3f}; {ev.mode_kind}, '
                f'growth {ev.growth_rate:.1f} /s, '
                f'decay {ev.decay_rate:.1f} /s (edges: {ev.edge_method}; flagged at {ev.detect_start:.3f} s)'
            )

    def _publish_diagnostics(self) -> None:
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        for sid, st in self._last.items():
            d = DiagnosticStatus()
            d.name = f'srm_analysis: {sid} combustion stability'
            d.hardware_id = sid
            lvl = _DIAG_LEVEL.get(st.level, DiagnosticStatus.ERROR)
            names = flag_names(st.flags)
            if 'SENSOR_FAULT' in names or 'OVERPRESSURE' in names:
                lvl = DiagnosticStatus.ERROR
            elif 'DC_SHIFT' in names and lvl == DiagnosticStatus.OK:
                lvl = DiagnosticStatus.WARN
            d.level = lvl
            d.message = st.level_name + (f' ({", ".join(names)})' if names else '')
            d.values = [
                KeyValue(key=k, value=v)
                for k, v in (
                    ('dominant_frequency_Hz', f'{st.dominant_frequency:.2f}'),
                    ('amplitude_ratio', f'{st.amplitude_ratio:.5f}'),
                    ('peak_to_peak_Pa', f'{st.peak_to_peak:.1f}'),
                    ('mean_pressure_Pa', f'{st.mean_pressure:.1f}'),
                    ('dc_shift_relative', f'{st.dc_shift_relative:.5f}'),
                    ('time_s', f'{st.time:.4f}'),
                    ('unstable', str(st.level >= UNSTABLE)),
                )
            ]
            arr.status.append(d)
        if arr.status:
            self.pub_diag.publish(arr)


class _Pending:
    """Consecutive SampleBlocks of one sensor waiting to complete its next frame; :meth:`block`
    is them as one block with the attributes the Analyzer reads (stamp of the first)."""

    __slots__ = ('first_index', 'parts', 'sample_rate', 'samples', 'sensor_id', 'stamp_ns')

    def __init__(self, msg: SampleBlock, x: np.ndarray) -> None:
        self.sensor_id = msg.sensor_id
        self.sample_rate = float(msg.sample_rate)
        self.first_index = int(msg.first_index)
        self.stamp_ns = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        self.parts: list[np.ndarray] = [x]
        self.samples: Any = x.size  # count until block() joins the parts

    def add(self, x: np.ndarray) -> None:
        """Append the samples ``x`` of the next block (a continuation of the previous part)."""
        self.parts.append(x)
        self.samples += x.size

    def block(self) -> _Pending:
        """Self, with ``samples`` the joined parts (float64 array)."""
        self.samples = self.parts[0] if len(self.parts) == 1 else np.concatenate(self.parts)
        return self


def main(args: list[str] | None = None) -> int:
    """Run the analysis node until Ctrl-C; open events are published before exiting."""
    # run_node installs no rclpy signal handler: the context stays valid after Ctrl-C so the
    # open events can still be published (on_shutdown).
    argv = list(sys.argv[1:] if args is None else args)
    return run_node(AnalysisNode, name='analysis_node', ros_args=argv, errors=(AnalysisError,),
                    error_prefix='analysis_node: ')


if __name__ == '__main__':
    sys.exit(main())
