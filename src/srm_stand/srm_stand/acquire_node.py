"""Acquisition node: a live DAQ stream onto the stand topics (``srm acquire``).

Publishes what the replay publishes, from a live source instead of a bag (so the analysis,
flight, recorder and Foxglove nodes work unchanged): SampleBlocks per channel on
``/stand/pressure/block`` (every pressure transducer), ``/stand/thrust/block`` (force) and
``/stand/<quantity>/block`` (accelerometers, ...), the decimated ``/stand/pressure`` and
``/stand/thrust`` streams (the replay's :class:`srm_stand.replay.Decimator`) and the
latched ``/stand/firing`` once per record. Gaps, refused senders and the acquisition
counters go to ``/diagnostics``.

Sources (parameter ``source``): ``tcp://HOST:PORT`` (default ``tcp://127.0.0.1:7600``),
``udp://HOST:PORT`` (docs/daq-protocol.md), or a CSV/TSV/TDMS file that is being written.
With ``trigger`` (``'p_head>0.5MPa'``) and ``output`` every firing goes into its own bag
with ``pre`` seconds before the trigger and ``post`` seconds after the condition stopped
holding, then its report is written; services ``/stand/acquire/start`` and
``/stand/acquire/stop`` (``std_srvs/Trigger``) record by hand.

All the work is :class:`srm_stand.daq.acquisition.Acquisition` (no rclpy); this node wires
it to publishers, services and parameters.
"""

from __future__ import annotations

import argparse
import array
import json
import math
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.duration import Duration
from rclpy.exceptions import ParameterUninitializedException
from rclpy.parameter import Parameter
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import FluidPressure
from std_msgs.msg import String
from std_srvs.srv import Trigger

from srm_interfaces.msg import FiringInfo, SampleBlock
from srm_stand import topics
from srm_stand.bag_io import Block
from srm_stand.base_node import GraphNode, qos_profile, run_node
from srm_stand.daq.acquisition import Acquisition
from srm_stand.daq.session import Gap, Notice, RecordStart, block_topic
from srm_stand.daq.trigger import FiringResult, TriggeredRecorder, parse_trigger
from srm_stand.errors import SrmStandError
from srm_stand.graph_check import barrier_missing, barrier_timeout_message
from srm_stand.replay import Decimator
from srm_stand.replay_node import stamp

__all__ = ['PARAMETERS', 'AcquireNode', 'block_queue', 'main']

NODE_NAME = 'acquire_node'
SERVICE_PREFIX = '/stand/acquire'
DEFAULT_SOURCE = 'tcp://127.0.0.1:7600'
_NO_WAIT = Duration(seconds=0)
#: default depth of the block topics: this long of blocks of this many channels
BLOCK_QUEUE_S, BLOCK_QUEUE_CHANNELS = 2.0, 16
#: exit code when samples were lost (gaps, ring-buffer overflow): the record is not complete
EXIT_INCOMPLETE = 4

# name: (default, description, range or None)
PARAMETERS: dict[str, tuple[Any, str, tuple[float, float] | None]] = {
    'source': (
        DEFAULT_SOURCE,
        'tcp://HOST:PORT, udp://HOST:PORT (listen there; 127.0.0.1 = this machine only), '
        'or a CSV/TSV/TDMS file to follow while it grows.',
        None,
    ),
    'block_duration': (
        0.01,
        'Length of the published SampleBlocks, s (0 = as the sender cut them).',
        (0.0, 10.0),
    ),
    'queue_bytes': (
        64 << 20,
        'Ingest ring buffer between the network and the publishers, bytes (TCP blocks '
        'the sender when full; UDP drops and counts).',
        (1 << 16, 1 << 34),
    ),
    'hello_timeout': (5.0, 'A TCP sender must send HELLO within this, s.', (0.01, 3600.0)),
    'idle_timeout': (10.0, 'A session silent this long is closed, s.', (0.01, 86400.0)),
    'pressure_rate': (1000.0, 'Rate of the decimated /stand/pressure stream, Hz; 0 = off.', (0.0, 100000.0)),
    'thrust_rate': (1000.0, 'Rate of the decimated /stand/thrust stream, Hz; 0 = off.', (0.0, 100000.0)),
    'pressure_sensor': ('', "sensor_id decimated onto /stand/pressure ('' = first pressure channel).", None),
    'thrust_sensor': ('', "sensor_id decimated onto /stand/thrust ('' = first force channel).", None),
    'trigger': ('', "Arm and trigger on CHANNEL>VALUE[UNIT], e.g. 'p_head>0.5MPa' ('' = no trigger).", None),
    'pre': (
        0.2,
        'Pre-trigger time kept in the ring buffer and written into each firing bag, s.',
        (0.0, 3600.0),
    ),
    'post': (1.0, 'A firing stops this long after the trigger condition stopped holding, s.', (0.0, 3600.0)),
    'max_duration': (
        600.0,
        'A firing is stopped after this long even if the condition still holds, s.',
        (0.001, 3600.0),
    ),
    'output': ('', 'Directory of the firing bags (with trigger, or the start/stop services).', None),
    'test_id': ('', 'Test identifier appended to the firing bag names.', None),
    'report': (True, 'Write the HTML report of each firing bag (srm report, in a child process).', None),
    'sample_rate': (0.0, 'Followed CSV/TSV without a time column: sample rate, Hz.', (0.0, 1e7)),
    'unit': ('', 'Followed file: pressure unit when the header has none (Pa, kPa, MPa, bar, psi).', None),
    'poll_period': (0.05, 'Followed file: how often it is checked for new data, s.', (0.001, 60.0)),
    'block_depth': (
        0,
        'Keep-last depth of the block topics (a reliable writer overwrites blocks a subscriber has not '
        f'acknowledged); 0 = {BLOCK_QUEUE_S:g} s of blocks of {BLOCK_QUEUE_CHANNELS} channels at '
        'block_duration (at least the topic depth, 100).',
        (0, 1000000),
    ),
    'ack_window': (
        -1,
        'Every this many blocks on a topic, wait until the subscribers acknowledged them (a slow subscriber '
        'then back-pressures the TCP sender instead of losing blocks); must be below block_depth; '
        '-1 = half of block_depth; 0 = never wait.',
        (-1, 1000000),
    ),
    'diagnostics_rate': (1.0, 'Rate of the acquisition status on /diagnostics, Hz.', (0.01, 100.0)),
    'graph_wait_nodes': (
        [],
        'Start-up barrier (srm run): nodes whose readiness reports must say that all their endpoints are '
        'matched before the source is opened (srm_stand.graph_check, as the replay).',
        None,
    ),
    'graph_recorder': (
        '',
        "Start-up barrier: the recorder node, subscribed to every published topic ('' = none).",
        None,
    ),
    'graph_wait_extra': (
        [],
        "Start-up barrier: 'topic=N' each, N subscribers outside the graph as well.",
        None,
    ),
    'graph_timeout': (
        30.0,
        'Start-up barrier: fail (one line naming what is missing) after this, s.',
        (0.1, 86400.0),
    ),
    'wait_for_subscribers': (
        0,
        'Start the source only when the pressure block topic has this many subscribers '
        '(nothing published is lost to a graph still starting).',
        (0, 1000),
    ),
    'wait_timeout': (30.0, 'Start anyway (with a warning) after this, s; 0 = wait forever.', (0.0, 86400.0)),
    'exit_after_session': (
        False,
        'Exit when the first session ends (BYE or timeout): tests, benchmarks.',
        None,
    ),
    'timing_file': (
        '',
        'Write (sensor, first_index, publish time ns) of every block here at exit (.npz): '
        'benchmarks measure block-to-verdict latency from it.',
        None,
    ),
    'stats_file': ('', 'Write the acquisition counters as JSON here at exit.', None),
}


def block_queue(depth: int, window: int, block_duration: float) -> tuple[int, int]:
    """Keep-last depth of the block topics and the acknowledgement window (parameters
    ``block_depth``, ``ack_window``, ``block_duration``; see :data:`PARAMETERS`).

    Raises
    ------
    SrmStandError
        A window not below the depth (the writer could overwrite blocks before it waits).
    """
    if depth <= 0:
        per_channel = BLOCK_QUEUE_S / block_duration if block_duration > 0 else BLOCK_QUEUE_S / 0.01
        depth = max(topics.STAND_PRESSURE_BLOCK.depth, math.ceil(BLOCK_QUEUE_CHANNELS * per_channel))
    if window < 0:
        window = depth // 2
    if window >= depth:
        raise SrmStandError(
            f"parameter 'ack_window': {window} must be below block_depth ({depth}): the writer would "
            'overwrite blocks not yet acknowledged'
        )
    return int(depth), int(window)


def _log_at(log: Any, level: str, text: str) -> None:
    # one call site per severity: rclpy refuses a call site whose severity changes
    if level == 'info':
        log.info(text)
    elif level == 'warn':
        log.warning(text)
    else:
        log.error(text)


class _Publishers:
    """The node's side of :class:`srm_stand.daq.acquisition.Sink`: ROS publishers."""

    def __init__(self, node: AcquireNode) -> None:
        self.node = node
        p = node.params
        self.block_pubs: dict[str, Any] = {}
        self.depth, self._window = block_queue(p['block_depth'], p['ack_window'], p['block_duration'])
        self._block_qos = qos_profile(topics.STAND_PRESSURE_BLOCK, depth=self.depth)
        for t in (topics.STAND_PRESSURE_BLOCK, topics.STAND_THRUST_BLOCK):
            self.block_pubs[t.name] = node.create_publisher(SampleBlock, t.name, self._block_qos)
        self.firing_pub = node.create_publisher(
            FiringInfo, topics.STAND_FIRING.name, qos_profile(topics.STAND_FIRING)
        )
        # the decimated streams: one message per sample, as deep as BLOCK_QUEUE_S of them, and
        # the same acknowledgement wait every half depth (the recorder must not lose them)
        self._stream_window: dict[str, int] = {}
        self.pressure_pub = self._stream(FluidPressure, topics.STAND_PRESSURE, p['pressure_rate'])
        self.thrust_pub = self._stream(WrenchStamped, topics.STAND_THRUST, p['thrust_rate'])
        self.diag_pub = node.create_publisher(
            DiagnosticArray, topics.DIAGNOSTICS.name, qos_profile(topics.DIAGNOSTICS)
        )
        self._decim: dict[str, tuple[str, Decimator]] = {}
        self._derive_queue: list[Block] = []  # blocks whose decimated streams are due (end_batch)
        self._fluid, self._wrench = FluidPressure(), WrenchStamped()
        self.published = 0
        self.timing: dict[str, tuple[array.array, array.array]] | None = {} if p['timing_file'] else None
        self._unacked: dict[str, int] = {}
        self.ack_waits = 0
        self.ack_wait_s = 0.0  # time spent in those waits, s

    def _stream(self, msg_type: Any, topic: Any, rate: float) -> Any:
        """Publisher of a decimated stream at ``rate`` Hz (None when 0)."""
        if rate <= 0:
            return None
        depth = max(topic.depth, math.ceil(BLOCK_QUEUE_S * rate))
        self._stream_window[topic.name] = depth // 2 if self._window else 0
        return self.node.create_publisher(msg_type, topic.name, qos_profile(topic, depth=depth))

    def _count_unacked(self, pub: Any, n: int, window: int) -> None:
        """``n`` more messages published on ``pub``: every ``window`` of them (0: never), wait
        until the subscribers acknowledged them."""
        if not window:
            return
        total = self._unacked.get(pub.topic_name, 0) + n
        if total >= window:
            total = 0
            self._wait_acked(pub)
        self._unacked[pub.topic_name] = total

    def _wait_acked(self, pub: Any) -> None:
        """Block (the consumer thread, hence the TCP sender) until the subscribers took the blocks.

        Polled with a zero timeout and sleeps in between: ``wait_for_all_acked`` holds the GIL
        while it waits, which would stop the TCP receiver and the executor of this process too.
        """
        t0 = time.monotonic()
        next_warning, pause = t0 + 1.0, 1e-4
        while pub.get_subscription_count() > 0 and not self.node.stop_requested:
            if pub.wait_for_all_acked(_NO_WAIT):
                break
            time.sleep(pause)
            pause = min(2 * pause, 2e-3)
            if time.monotonic() >= next_warning:
                next_warning += 1.0
                self.node.get_logger().warning(
                    f'{pub.topic_name}: a subscriber has not acknowledged for {time.monotonic() - t0:.0f} s; '
                    'the sender is held back',
                    throttle_duration_sec=10,
                )
        self.ack_waits += 1
        self.ack_wait_s += time.monotonic() - t0

    # -- Sink ------------------------------------------------------------------------------
    def record_start(self, rs: RecordStart) -> None:
        self.end_batch()  # the previous record's
        f = rs.firing
        m = FiringInfo(
            motor=f.motor,
            propellant=f.propellant,
            grain_temperature=float(f.grain_temperature),
            scenario=f.scenario,
            description=f.description,
            definition_yaml=f.definition_yaml,
        )
        m.header.stamp = stamp(rs.stamp_ns)
        self.firing_pub.publish(m)
        if self.firing_pub.get_subscription_count() > 0:
            # Subscribers (the analysis) must know the firing before its first block: a block
            # taken first would be analysed under the previous firing and then reset.
            self.firing_pub.wait_for_all_acked(Duration(seconds=2.0))
            time.sleep(0.2)  # ... and have taken it: the analysis resets on a firing that comes late
        self._decim.clear()
        self.node.get_logger().info(
            f'record {rs.record}: '
            + ', '.join(
                f'{c.name} -> {block_topic(c.quantity)} ({c.sample_rate:g} Hz, {c.unit})' for c in rs.channels
            )
        )

    def block(self, block: Block) -> None:
        topic = block_topic(block.quantity)
        pub = self.block_pubs.get(topic)
        if pub is None:
            pub = self.block_pubs[topic] = self.node.create_publisher(
                SampleBlock, topic, self._block_qos
            )
        m = SampleBlock()
        m.header.stamp = stamp(block.stamp_ns)
        m.header.frame_id = block.frame_id
        m.sensor_id, m.quantity, m.unit = block.sensor_id, block.quantity, block.unit
        m.sample_rate = float(block.sample_rate)
        m.first_index = int(block.first_index)
        m.samples = array.array('d', block.samples.astype('<f8', copy=False).tobytes())
        t_pub = time.time_ns()  # before publish(): a subscriber may act on it before publish() returns
        pub.publish(m)
        self.published += 1
        if self.timing is not None:
            idx, ns = self.timing.setdefault(block.sensor_id, (array.array('q'), array.array('q')))
            idx.append(block.first_index)
            ns.append(t_pub)
        self._count_unacked(pub, 1, self._window)
        if block.quantity in ('pressure', 'force'):
            # after the blocks of every channel of this frame (end_batch): the decimated
            # stream's messages (50 per 50 ms block at 1 kHz) would delay the other channels' blocks
            self._derive_queue.append(block)

    def end_batch(self) -> None:
        """Publish the decimated streams of the blocks given since the last call."""
        queued, self._derive_queue = self._derive_queue, []
        for block in queued:
            self._derive(block)

    def _derive(self, block: Block) -> None:
        kind = 'pressure' if block.quantity == 'pressure' else 'thrust'
        pub = self.pressure_pub if kind == 'pressure' else self.thrust_pub
        if pub is None:
            return
        entry = self._decim.get(kind)
        if entry is None:
            wanted = self.node.params[f'{kind}_sensor']
            if wanted and block.sensor_id != wanted:
                return
            entry = self._decim[kind] = (block.sensor_id, Decimator(self.node.params[f'{kind}_rate']))
        sensor, dec = entry
        if block.sensor_id != sensor:
            return
        stamps, means = dec.feed(block)
        m = self._fluid if kind == 'pressure' else self._wrench
        m.header.frame_id = block.frame_id
        hs = m.header.stamp
        for ns, value in zip(stamps.tolist(), means.tolist(), strict=True):
            if kind == 'pressure':
                m.fluid_pressure = value
            else:
                m.wrench.force.x = value
            hs.sec, hs.nanosec = divmod(ns, 1_000_000_000)
            pub.publish(m)
        self._count_unacked(pub, len(means), self._stream_window[pub.topic_name])

    def gap(self, gap: Gap) -> None:
        self.node.get_logger().error(gap.text())
        self.node.exit_code = EXIT_INCOMPLETE  # read by run_node when spinning stops
        st = DiagnosticStatus(
            level=DiagnosticStatus.ERROR,
            name=f'srm_acquire: {gap.sensor_id}',
            message=gap.text(),
            hardware_id=gap.sensor_id,
        )
        st.values = [
            KeyValue(key='missing_samples', value=str(gap.missing)),
            KeyValue(key='index', value=str(gap.index)),
            KeyValue(key='reason', value=gap.reason),
            KeyValue(key='frames', value=str(gap.frames)),
            KeyValue(key='estimated', value=str(gap.estimated).lower()),
        ]
        self._diag([st])

    def notice(self, notice: Notice) -> None:
        _log_at(self.node.get_logger(), notice.level, notice.text)
        if notice.level != 'info':
            level = DiagnosticStatus.WARN if notice.level == 'warn' else DiagnosticStatus.ERROR
            self._diag([DiagnosticStatus(level=level, name='srm_acquire: source', message=notice.text)])

    def _diag(self, statuses: list[DiagnosticStatus]) -> None:
        msg = DiagnosticArray(status=statuses)
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.diag_pub.publish(msg)


class AcquireNode(GraphNode):
    """The acquisition node; see the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._declare()
        self.params = p = {name: self._value(name) for name in PARAMETERS}
        self._reports: dict[str, dict[str, Any]] = {}
        self.create_subscription(
            String, topics.READY.name, self._on_ready, qos_profile(topics.READY, depth=100)
        )
        self.pubs = _Publishers(self)
        recorder = None
        self._report_procs: list[subprocess.Popen[bytes]] = []
        if p['trigger'] or p['output']:
            if not p['output']:
                raise SrmStandError(
                    "parameter 'output': a trigger needs a directory for the firing bags (-o DIR)"
                )
            cond = parse_trigger(p['trigger']) if p['trigger'] else None
            recorder = TriggeredRecorder(
                p['output'],
                cond,
                pre=p['pre'],
                post=p['post'],
                test_id=p['test_id'],
                max_duration=p['max_duration'],
                on_closed=self._on_firing_closed,
                log=self._log,
            )
        follow = {
            'sample_rate': p['sample_rate'] or None,
            'unit': p['unit'] or None,
            'poll_period': p['poll_period'],
        }
        self.acq = Acquisition(
            p['source'],
            self.pubs,
            recorder=recorder,
            block_duration=p['block_duration'],
            queue_bytes=int(p['queue_bytes']),
            hello_timeout=p['hello_timeout'],
            idle_timeout=p['idle_timeout'],
            follow_options=follow,
            log=self._log,
        )
        self.create_service(Trigger, f'{SERVICE_PREFIX}/start', self._srv_start)
        self.create_service(Trigger, f'{SERVICE_PREFIX}/stop', self._srv_stop)
        self.create_timer(1.0 / p['diagnostics_rate'], self._publish_status)
        self._started = False
        self._wall0 = time.monotonic()

    def _declare(self) -> None:
        for name, (default, desc, rng) in PARAMETERS.items():
            kw: dict[str, Any] = {'description': desc}
            if rng is not None and isinstance(default, float):
                kw['floating_point_range'] = [
                    FloatingPointRange(from_value=float(rng[0]), to_value=float(rng[1]), step=0.0)
                ]
            elif rng is not None and isinstance(default, int) and not isinstance(default, bool):
                kw['integer_range'] = [IntegerRange(from_value=int(rng[0]), to_value=int(rng[1]), step=1)]
            if isinstance(default, list):  # an empty string array is declared by type
                self.declare_parameter(name, Parameter.Type.STRING_ARRAY, ParameterDescriptor(**kw))
            else:
                self.declare_parameter(name, default, ParameterDescriptor(**kw))

    def _value(self, name: str) -> Any:
        try:
            value = self.get_parameter(name).value
        except ParameterUninitializedException:  # string arrays declared without a value
            return []
        return [v for v in value if v] if isinstance(PARAMETERS[name][0], list) else value

    def _on_ready(self, msg: Any) -> None:
        report = self.own_graph_report(msg.data, self.params['graph_wait_nodes'])
        if report is not None:
            self._reports[report['node']] = report

    def _wait_for_graph(self) -> bool:
        """The replay's start-up barrier (srm_stand.graph_check); True to start, False if stopped."""
        nodes = self.params['graph_wait_nodes']
        extra: dict[str, int] = {}
        for item in self.params['graph_wait_extra']:
            topic, _, n = item.partition('=')
            try:
                extra[self.resolve_topic_name(topic)] = int(n or 1)
            except ValueError:
                raise SrmStandError(f"parameter 'graph_wait_extra': {item!r} is not 'topic=N'") from None
        timeout = float(self.params['graph_timeout'])
        t0 = time.monotonic()
        self.get_logger().info(f'start-up barrier: waiting for {", ".join(nodes)} and every matched endpoint')
        next_probe = 0.0
        while not self.stop_requested:
            if time.monotonic() >= next_probe:  # data-path probes (graph_check), every 20 ms
                self.send_probe()
                next_probe = time.monotonic() + 0.02
            reports = dict(self._reports)
            reports[self.get_name()] = self.readiness()
            missing = barrier_missing(reports, nodes, recorder=self.params['graph_recorder'], extra=extra,
                                      prober=self.get_name())
            if not missing:
                self.get_logger().info(f'start-up barrier passed in {time.monotonic() - t0:.2f} s')
                return True
            if time.monotonic() - t0 > timeout:
                self.get_logger().error(barrier_timeout_message(timeout, missing))
                self.exit_code = 2
                self.done.set()
                return False
            time.sleep(0.005)
        return False

    def _log(self, level: str, text: str) -> None:
        _log_at(self.get_logger(), level, text)

    # -- start-up ------------------------------------------------------------------------------
    def on_start(self) -> None:
        threading.Thread(target=self._start_when_ready, name='acquire-start', daemon=True).start()

    def _start_when_ready(self) -> None:
        if self.params['graph_wait_nodes'] and not self._wait_for_graph():
            return
        want = int(self.params['wait_for_subscribers'])
        pub = self.pubs.block_pubs[topics.STAND_PRESSURE_BLOCK.name]
        if want > 0:
            timeout = self.params['wait_timeout']
            end = time.monotonic() + timeout if timeout > 0 else float('inf')
            self.get_logger().info(f'waiting for {want} subscriber(s) on {pub.topic_name}')
            while not self.stop_requested and pub.get_subscription_count() < want:
                if time.monotonic() > end:
                    self.get_logger().warning(
                        f"parameter 'wait_timeout': {want} subscriber(s) on "
                        f'{pub.topic_name} not there after {timeout:g} s; starting anyway'
                    )
                    break
                time.sleep(0.01)
            time.sleep(0.3)  # the subscribers' side of discovery
        if self.stop_requested:
            return
        self.acq.start()
        self._started = True
        if self.params['exit_after_session']:
            threading.Thread(target=self._watch_session, daemon=True).start()
        self.get_logger().info(
            f'acquiring from {self.acq.url}'
            + (
                f'; trigger {self.params["trigger"]}, pre {self.params["pre"]:g} s, post '
                f'{self.params["post"]:g} s -> {self.params["output"]}'
                if self.params['trigger']
                else ''
            )
        )

    def _watch_session(self) -> None:
        a = self.acq.assembler
        while not self.stop_requested:
            if a.sessions and a.session_id is None and self.acq.wait_idle(0.2):
                if self.acq.stats()['samples_missing'] or self.acq.queue.overflow_frames:
                    self.exit_code = EXIT_INCOMPLETE
                self.done.set()
                return
            time.sleep(0.05)

    # -- services --------------------------------------------------------------------------
    def _srv_start(self, _req: Any, resp: Any) -> Any:
        rec = self.acq.recorder
        if rec is None:
            resp.success, resp.message = False, "no 'output' directory: nothing can be recorded"
            return resp
        with self.acq.lock:
            resp.message = rec.start()
        resp.success = resp.message.startswith('recording')
        return resp

    def _srv_stop(self, _req: Any, resp: Any) -> Any:
        rec = self.acq.recorder
        if rec is None:
            resp.success, resp.message = False, 'not recording'
            return resp
        with self.acq.lock:
            resp.message = rec.stop()
        resp.success = resp.message.startswith('stopped')
        return resp

    # -- firings ---------------------------------------------------------------------------
    def _on_firing_closed(self, result: FiringResult) -> None:
        self._log('info', f'firing bag {result.bag}, summary {result.summary_path}')
        if self.params['report']:
            out = result.bag.with_name(result.bag.name + '_report')
            self._report_procs.append(
                subprocess.Popen(
                    [sys.executable, '-m', 'srm_analysis.report', str(result.bag), '-o', str(out), '-q'],
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.PIPE,
                )
            )
            self._log('info', f'report: {out / "report.html"} (being written)')

    # -- diagnostics -----------------------------------------------------------------------
    def _publish_status(self) -> None:
        if not self._started:
            return
        s = self.acq.stats()
        if s['overflow_frames']:
            self.exit_code = EXIT_INCOMPLETE
        level = (
            DiagnosticStatus.ERROR
            if s['samples_missing'] or s['overflow_frames']
            else DiagnosticStatus.WARN
            if s['errors'] or s['refused']
            else DiagnosticStatus.OK
        )
        msg = (
            f'{s["samples"]} samples, {s["gaps"]} gaps ({s["samples_missing"]} samples missing), '
            f'{s["frames_lost"]} frames lost, {s["errors"]} errors'
        )
        st = DiagnosticStatus(level=level, name='srm_acquire', message=msg, hardware_id=s['source'])
        st.values = [KeyValue(key=k, value=str(v)) for k, v in s.items() if k != 'channels']
        self.pubs._diag([st])

    def on_shutdown(self, executor: Any) -> None:
        if self._started:
            self.acq.stop()
        s = self.acq.stats()
        complete = not (s['samples_missing'] or s['overflow_frames'])
        if self._started:
            self._publish_status()
        self.get_logger().info(
            f'acquired {s["blocks"]} blocks, {s["samples"]} samples in {s["sessions"]} session(s), '
            f'{s["gaps"]} gaps ({s["samples_missing"]} samples missing), {s["frames_lost"]} frames lost, '
            f'{s["overflow_frames"]} frames dropped on overflow, {s["errors"]} errors, '
            f'{s["firings"]} firing(s)' + ('' if complete else ': INCOMPLETE')
        )
        if not complete:
            self.problems.append(
                f'acquisition incomplete: {s["samples_missing"]} samples missing in {s["gaps"]} '
                f'gaps, {s["overflow_frames"]} frames dropped on overflow'
            )
            if self.exit_code == 0:
                self.exit_code = EXIT_INCOMPLETE
        self.results.update(
            {k: s[k] for k in ('samples', 'gaps', 'samples_missing', 'frames_lost', 'firings')}
        )
        for proc in self._report_procs:
            try:
                _, err = proc.communicate(timeout=120)
            except subprocess.TimeoutExpired:
                continue
            if proc.returncode:
                self._log('error', f'report failed: {err.decode(errors="replace").strip().splitlines()[-1:]}')
        if self.pubs.timing:
            import numpy as np

            np.savez(
                self.params['timing_file'],
                **{
                    f'{k}.{w}': np.frombuffer(a, dtype=np.int64)
                    for k, v in self.pubs.timing.items()
                    for w, a in zip(('index', 'ns'), v, strict=True)
                },
            )
        path = self.params['stats_file']
        if path:
            Path(path).write_text(
                json.dumps(
                    {
                        **s,
                        'wall_s': time.monotonic() - self._wall0,
                        'published': self.pubs.published,
                        'ack_waits': self.pubs.ack_waits,
                        'ack_wait_s': self.pubs.ack_wait_s,
                    },
                    indent=1,
                )
            )
        try:
            pub = self.pubs.block_pubs[topics.STAND_PRESSURE_BLOCK.name]
            if pub.get_subscription_count():
                for p in self.pubs.block_pubs.values():
                    p.wait_for_all_acked(Duration(seconds=2.0))
        except Exception:
            pass


def _parse_cli(argv: list[str]) -> tuple[list[Parameter], list[str]]:
    """Split ``srm acquire [--source URL] [--trigger EXPR] ...`` from the ROS arguments."""
    plain = remove_ros_args(['srm acquire', *argv])[1:]
    ros = [a for a in argv if a not in plain] if plain else list(argv)
    p = argparse.ArgumentParser(
        prog='srm acquire',
        description='Acquire a live DAQ stream onto the stand topics; arm, trigger and '
        'record each firing (docs/acquisition.md). Every option is also a node parameter.',
    )
    p.add_argument(
        '--source',
        help=f'tcp://HOST:PORT, udp://HOST:PORT or a growing CSV/TSV/TDMS file (default {DEFAULT_SOURCE})',
    )
    p.add_argument('--trigger', help="arm and trigger, e.g. 'p_head>0.5MPa'")
    p.add_argument('--pre', type=float, help='pre-trigger time, s (default 0.2)')
    p.add_argument('--post', type=float, help='post-trigger time after the condition ends, s (default 1.0)')
    p.add_argument('-o', '--output', help='directory of the firing bags')
    p.add_argument('--test-id', help='test identifier in the bag names')
    p.add_argument('--no-report', action='store_true', help='no HTML report per firing')
    p.add_argument('--sample-rate', type=float, help='followed file without a time column: rate, Hz')
    p.add_argument('--unit', help='followed file: pressure unit when the header has none')
    p.add_argument('--exit-after-session', action='store_true', help='exit when the first session ends')
    args = p.parse_args(plain)
    out: list[Parameter] = []
    for name in ('source', 'trigger', 'output', 'test_id', 'unit'):
        v = getattr(args, name)
        if v is not None:
            out.append(Parameter(name, value=str(Path(v).resolve()) if name == 'output' else v))
    for name in ('pre', 'post', 'sample_rate'):
        v = getattr(args, name)
        if v is not None:
            out.append(Parameter(name, value=float(v)))
    if args.no_report:
        out.append(Parameter('report', value=False))
    if args.exit_after_session:
        out.append(Parameter('exit_after_session', value=True))
    return out, ros


def main(args: Sequence[str] | None = None) -> int:
    """Run the acquisition node (``srm acquire`` or ``python -m srm_stand.acquire_node --ros-args ...``)."""
    argv = list(sys.argv[1:] if args is None else args)
    try:
        overrides, ros_argv = _parse_cli(argv)
    except Exception as exc:  # bad --ros-args
        print(f'acquire_node: error: {exc}'.splitlines()[0], file=sys.stderr)
        return 2
    from srm_stand.replay_node import _use_fastdds_profile

    _use_fastdds_profile()
    sys.setswitchinterval(0.001)
    return run_node(
        lambda: AcquireNode(parameter_overrides=overrides),
        name=NODE_NAME,
        ros_args=ros_argv,
        errors=(SrmStandError,),
    )


if __name__ == '__main__':
    sys.exit(main())
