"""Replay node: plays a rosbag2 bag onto ROS topics (``srm play``).

Publishes every recorded topic as the raw CDR it was recorded with (SampleBlocks on
``/stand/pressure/block`` and ``/stand/thrust/block``, ``/stand/firing``, and the topics of any
other rosbag2 bag), the decimated ``/stand/pressure`` (``sensor_msgs/FluidPressure``) and
``/stand/thrust`` (``geometry_msgs/WrenchStamped``) streams, ``/clock`` and
``/stand/replay/status``. The schedule (:class:`srm_stand.replay.Player`) runs in a dedicated
timing thread with absolute deadlines (sleep to ``spin_margin`` before, then spin-wait); the
executor thread serves the pause/resume/seek/set-rate services and the periodic topics.

``rate = 0`` plays as fast as the subscribers accept: reliable QoS, the replay first waits for
``wait_for_subscribers`` matched subscriptions, then after every ``afap_window`` messages on a
topic waits until the subscribers acknowledged them, so a full reader queue never drops a block.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.duration import Duration
from rclpy.exceptions import InvalidTopicNameException, ParameterUninitializedException
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger

from srm_interfaces.msg import ReplayStatus
from srm_interfaces.srv import Seek, SetRate
from srm_stand import topics
from srm_stand.bag_io import message_class
from srm_stand.base_node import GraphNode, qos_profile, run_node
from srm_stand.errors import ReplayError, SrmStandError
from srm_stand.graph_check import barrier_missing, barrier_timeout_message
from srm_stand.replay import (
    BLOCK_TOPICS,
    LATCHED_TOPICS,
    STATE_FINISHED,
    STATE_PAUSED,
    BagMessage,
    Decimator,
    LatenessHistogram,
    Player,
    ReplayBag,
    decode_block,
    parse_remaps,
)

__all__ = ['PRESSURE_TOPIC', 'STATUS_TOPIC', 'THRUST_TOPIC', 'ReplayNode', 'main']

PRESSURE_TOPIC = topics.STAND_PRESSURE.name
THRUST_TOPIC = topics.STAND_THRUST.name
STATUS_TOPIC = topics.REPLAY_STATUS.name
SERVICE_PREFIX = '/stand/replay'
NODE_NAME = 'replay_node'
_NS = 1_000_000_000
FLUSH_BUDGET_NS = 2_000_000  # slack kept free when publishing decimated values between deadlines
MAX_PENDING = 2  # blocks whose decimated values may wait for slack

# name: (default, description, range (lo, hi) or None)
PARAMETERS: dict[str, tuple[Any, str, tuple[float, float] | None]] = {
    'bag': ('', 'rosbag2 directory to play (MCAP or SQLite3).', None),
    'rate': (1.0, 'Rate factor: 1.0 live pace, 2.0 twice as fast, 0.0 as fast as subscribers accept.',
             (0.0, 1000.0)),
    'start_offset': (0.0, 'Start this many seconds after the first message of the bag, s.', (0.0, 1e7)),
    'duration': (0.0, 'Play this many seconds of record time; 0 = to the end, s.', (0.0, 1e7)),
    'loop': (False, 'Start over at the window start after its end.', None),
    'start_paused': (False, 'Begin paused (resume with the resume service).', None),
    'skip_damaged': (False, 'Play around damaged chunks of the bag (each a gap, logged) instead of refusing '
                     'a damaged bag (srm verify / srm record --recover).', None),
    'pressure_unit': ('Pa', 'Unit of a numeric (std_msgs Float64/Float32MultiArray/Float64) pressure topic '
                      'played as SampleBlocks: Pa, kPa, MPa, bar or psi (FluidPressure is Pa).', None),
    'pressure_plausibility': (True, 'Refuse such a topic whose values are implausible for pressure_unit '
                              '(peak outside 1 kPa..60 MPa).', None),
    'topics': ([], 'Bag topics to play (empty = all).', None),
    'exclude_topics': ([], 'Bag topics not to play.', None),
    'remap': ([], "Bag topic renames, 'from:=to' each (--ros-args -r also works).", None),
    'pressure_rate': (1000.0, 'Rate of the decimated /stand/pressure stream (block means), Hz; 0 = off.',
                      (0.0, 100000.0)),
    'thrust_rate': (1000.0, 'Rate of the decimated /stand/thrust stream (block means), Hz; 0 = off.',
                    (0.0, 100000.0)),
    'pressure_sensor': ('', "sensor_id decimated onto /stand/pressure ('' = first pressure sensor).", None),
    'thrust_sensor': ('', "sensor_id decimated onto /stand/thrust ('' = first force sensor).", None),
    'clock_rate': (100.0, 'Publication rate of /clock (bag time), Hz of wall time; 0 = off.', (0.0, 10000.0)),
    'status_rate': (2.0, 'Publication rate of /stand/replay/status, Hz (also on every change).',
                    (0.1, 100.0)),
    'log_period': (2.0, 'Interval of the progress log line, s of wall time; 0 = off.', (0.0, 3600.0)),
    'qos_depth': (100, 'Queue depth of the replayed topics (reliable, keep last).', (1, 100000)),
    'wait_for_subscribers': (0, 'Before playing, wait until each waited topic has this many subscribers.',
                             (0, 1000)),
    'wait_topics': ([], 'Topics that wait_for_subscribers applies to (empty = the block topics, '
                    'or every replayed topic of a bag without blocks).', None),
    'wait_timeout': (30.0, 'Play anyway (with a warning) if the subscribers are not there after this, s; '
                     '0 = wait forever.',
                     (0.0, 86400.0)),
    'afap_window': (32, 'As fast as possible: messages per topic between acknowledgement waits.',
                    (1, 100000)),
    'spin_margin': (0.001, 'Sleep until this long before a deadline, then spin-wait, s.', (0.0, 0.1)),
    'exit_on_finish': (True, 'Exit (code 0) when playback ends; with loop it never ends.', None),
    'stats_file': ('', 'Write counters and publish-lateness statistics as JSON here at exit.', None),
    'graph_wait_nodes': ([], 'Start-up barrier: nodes (names) whose readiness reports must say that all '
                         'their endpoints are matched before playing (srm run / srm demo).', None),
    'graph_recorder': ('', 'Start-up barrier: name of the recorder node, which must subscribe to every '
                       "published topic ('' = none).", None),
    'graph_wait_extra': ([], "Start-up barrier: 'topic=N' each, N subscribers outside the graph to wait "
                         'for as well.', None),
    'graph_timeout': (30.0, 'Start-up barrier: fail (one line naming what is missing) after this, s.',
                      (0.1, 86400.0)),
}


def _abs(topic: str) -> str:
    return topic if topic.startswith('/') else '/' + topic


def stamp(ns: int) -> Time:
    """``builtin_interfaces/Time`` of ``ns`` nanoseconds."""
    sec, nsec = divmod(int(ns), _NS)
    return Time(sec=sec, nanosec=nsec)


class ReplayNode(GraphNode):
    """The replay node; see the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._declare_parameters()
        p = self._params = {name: self._value(name) for name in PARAMETERS}
        if not p['bag']:
            raise ReplayError("parameter 'bag': no bag given (-p bag:=PATH)")
        self.bag = ReplayBag(p['bag'], skip_damaged=p['skip_damaged'], on_damage=self._skipped_damage,
                             pressure_unit=p['pressure_unit'],
                             pressure_plausibility=p['pressure_plausibility'])
        self.finished = self.done  # set when playback ended (the spin loop then stops)
        self._stop = threading.Event()
        self._cond = threading.Condition()
        self.lateness = LatenessHistogram()
        self.blocks_published = 0
        self.samples_published = 0
        self._wall_start = time.monotonic()
        self._setup_topics()
        self.player = Player(self.bag, rate=p['rate'], start_offset=p['start_offset'],
                             duration=p['duration'], loop=p['loop'], start_paused=p['start_paused'],
                             topics=list(self._pubs))
        self._last_state = -1
        self._setup_services_and_timers()
        self._pending: list[tuple[str, Any]] = []
        self._fluid, self._wrench = FluidPressure(), WrenchStamped()
        self._thread = threading.Thread(target=self._run_safe, name='replay-timing', daemon=True)

    def _skipped_damage(self, span: Any) -> None:
        """skip_damaged: say which damaged span the replay jumps over."""
        self.get_logger().warning(f'{self._params["bag"]}: skipping damaged data: '
                                  f'{span.describe(self.bag.start_ns if hasattr(self, "bag") else None)}')

    # -- set-up ------------------------------------------------------------------------
    def _declare_parameters(self) -> None:
        for name, (default, desc, rng) in PARAMETERS.items():
            kw: dict[str, Any] = {'description': desc}
            if rng is not None:
                if isinstance(default, float):
                    kw['floating_point_range'] = [FloatingPointRange(
                        from_value=float(rng[0]), to_value=float(rng[1]), step=0.0)]
                else:
                    kw['integer_range'] = [IntegerRange(from_value=int(rng[0]), to_value=int(rng[1]),
                                                        step=1)]
            if isinstance(default, list):
                # an empty string array must be declared by type (rclpy cannot infer it from [])
                self.declare_parameter(name, rclpy.Parameter.Type.STRING_ARRAY, ParameterDescriptor(**kw))
            else:
                self.declare_parameter(name, default, ParameterDescriptor(**kw))

    def _value(self, name: str) -> Any:
        try:
            return self.get_parameter(name).value
        except ParameterUninitializedException:  # string arrays declared without a value
            return []

    def _list_param(self, name: str) -> list[str]:
        return [v for v in self._params[name] or [] if v]

    def _setup_topics(self) -> None:
        p = self._params
        remaps = parse_remaps(self._list_param('remap'))
        remaps = {_abs(k): v for k, v in remaps.items()}
        for src in sorted(set(remaps) - {_abs(t) for t in self.bag.topics}):
            self.get_logger().warning(f"parameter 'remap': {src} is not a topic of {self.bag.path}; "
                                      f'{src}:={remaps[src]} does nothing')
        only = {_abs(t) for t in self._list_param('topics')}
        excluded = {_abs(t) for t in self._list_param('exclude_topics')}
        unknown = only - {_abs(t) for t in self.bag.topics}
        if unknown:
            raise ReplayError(f"parameter 'topics': {', '.join(sorted(unknown))} not in {self.bag.path}")
        depth = int(p['qos_depth'])
        self._pubs: dict[str, Any] = {}          # bag topic -> publisher
        self._afap_count: dict[str, int] = {}
        self._firing: list[tuple[Any, bytes]] = []
        own = self._own_topics()
        for name, info in self.bag.topics.items():
            if info.count == 0 or (only and _abs(name) not in only) or _abs(name) in excluded:
                continue
            if _abs(name) in own:
                self.get_logger().info(f'topic {name} of the bag not played: the replay publishes its own')
                continue
            try:
                cls = message_class(info.msgtype)
            except (ImportError, AttributeError, ValueError):
                self.get_logger().warning(
                    f'topic {name}: message type {info.msgtype} cannot be imported; topic skipped')
                continue
            out = remaps.get(_abs(name), name)
            if name in LATCHED_TOPICS:
                qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
            else:
                qos = QoSProfile(
                    history=HistoryPolicy.KEEP_LAST, depth=depth,
                    reliability=(ReliabilityPolicy.BEST_EFFORT if info.reliable is False
                                 else ReliabilityPolicy.RELIABLE),
                    durability=(DurabilityPolicy.TRANSIENT_LOCAL if info.transient_local
                                else DurabilityPolicy.VOLATILE))
            try:
                pub = self._create(cls, out, qos, f'bag topic {name} [{info.msgtype}]')
            except InvalidTopicNameException as exc:  # only a remap target can be invalid
                reason = str(exc).splitlines()[0].removeprefix('Invalid topic name: ').rstrip(':')
                raise ReplayError(f"parameter 'remap': {name}:={out} is not a valid topic name "
                                  f'({reason})') from None
            if name in LATCHED_TOPICS:
                first = self.bag.first_message(name)
                if first is not None:
                    self._firing.append((pub, first.raw))
                continue
            self._pubs[name] = pub
        if not self._pubs and not self._firing:
            raise ReplayError(f"{self.bag.path}: no topic left to play (check 'topics'/'exclude_topics')")
        self._decim: dict[str, tuple[str, Decimator]] = {}   # kind -> (sensor_id, decimator)
        self._pressure_pub = self._thrust_pub = None
        if p['pressure_rate'] > 0 and BLOCK_TOPICS[0] in self._pubs:
            self._pressure_pub = self._create(FluidPressure, PRESSURE_TOPIC,
                                              qos_profile(topics.STAND_PRESSURE),
                                              f'{PRESSURE_TOPIC} [{topics.STAND_PRESSURE.type}]')
        if p['thrust_rate'] > 0 and BLOCK_TOPICS[1] in self._pubs:
            self._thrust_pub = self._create(WrenchStamped, THRUST_TOPIC, qos_profile(topics.STAND_THRUST),
                                            f'{THRUST_TOPIC} [{topics.STAND_THRUST.type}]')
        self._clock_pub = None
        if p['clock_rate'] > 0:
            self._clock_pub = self._create(Clock, topics.CLOCK.name, qos_profile(topics.CLOCK),
                                           f'{topics.CLOCK.name} [{topics.CLOCK.type}]')
        self._status_pub = self._create(ReplayStatus, STATUS_TOPIC, qos_profile(topics.REPLAY_STATUS),
                                        f'{STATUS_TOPIC} [{topics.REPLAY_STATUS.type}]')
        self._check_collisions()
        self._reports: dict[str, dict[str, Any]] = {}
        waits = self._list_param('graph_wait_nodes') + self._list_param('graph_wait_extra')
        self._graph_started = not waits
        self.create_subscription(String, topics.READY.name, self._on_ready,
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                                            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        if waits:
            self.send_probe()  # the probe writer now, so that discovery matches it with the rest
        waited = [t for t in self._list_param('wait_topics')]
        if waited:
            missing = [t for t in waited if t not in self._pubs and _abs(t) not in map(_abs, self._pubs)]
            if missing:
                raise ReplayError(f"parameter 'wait_topics': {', '.join(missing)} not played")
            self._wait_pubs = [pub for t, pub in self._pubs.items() if _abs(t) in map(_abs, waited)]
        else:
            blocks = [pub for t, pub in self._pubs.items() if t in BLOCK_TOPICS]
            self._wait_pubs = blocks or list(self._pubs.values())

    def _own_topics(self) -> set[str]:
        """Topics the replay publishes itself, so the bag's copies (a recorded run) are not played."""
        p = self._params
        own = {STATUS_TOPIC}
        if p['clock_rate'] > 0:
            own.add(topics.CLOCK.name)
        if p['pressure_rate'] > 0 and BLOCK_TOPICS[0] in self.bag.topics:
            own.add(PRESSURE_TOPIC)
        if p['thrust_rate'] > 0 and BLOCK_TOPICS[1] in self.bag.topics:
            own.add(THRUST_TOPIC)
        return own

    def _create(self, cls: Any, name: str, qos: Any, what: str) -> Any:
        """Create a publisher; a name taken by another type (a remap onto it) is a ReplayError."""
        try:
            return self.create_publisher(cls, name, qos)
        except InvalidTopicNameException:
            raise
        except Exception as exc:
            if 'incompatible type' not in str(exc):
                raise
            taken = self.resolve_topic_name(name)
            other = next((f'{pub.topic_name}' for pub in self.publishers if pub.topic_name == taken), taken)
            raise ReplayError(f'{what}: would be published on {other}, which already carries another '
                              'message type (check the remaps)') from None

    def _check_collisions(self) -> None:
        """Two topics published onto one name (remaps) would merge silently: a ReplayError."""
        by_name: dict[str, list[str]] = {}
        for bag_topic, pub in self._pubs.items():
            by_name.setdefault(pub.topic_name, []).append(bag_topic)
        for pub, _ in self._firing:
            by_name.setdefault(pub.topic_name, []).append(topics.STAND_FIRING.name)
        for pub, own in ((self._pressure_pub, PRESSURE_TOPIC), (self._thrust_pub, THRUST_TOPIC),
                         (self._clock_pub, topics.CLOCK.name), (self._status_pub, STATUS_TOPIC)):
            if pub is not None:
                by_name.setdefault(pub.topic_name, []).append(own)
        for name, sources in sorted(by_name.items()):
            if len(sources) > 1:
                raise ReplayError(f'{" and ".join(sources)} would all be published on {name} '
                                  '(check the remaps): they would merge')

    def _on_ready(self, msg: Any) -> None:
        report = self.own_graph_report(msg.data, self._list_param('graph_wait_nodes'))
        if report is not None:
            self._reports[report['node']] = report

    def _barrier_missing(self) -> list[str]:
        reports = dict(self._reports)
        reports[self.get_name()] = self.readiness()
        extra: dict[str, int] = {}
        for item in self._list_param('graph_wait_extra'):
            topic, _, n = item.partition('=')
            try:
                extra[self.resolve_topic_name(topic)] = int(n or 1)
            except ValueError:
                raise ReplayError(f"parameter 'graph_wait_extra': {item!r} is not 'topic=N'") from None
        return barrier_missing(reports, self._list_param('graph_wait_nodes'),
                               recorder=self._params['graph_recorder'], extra=extra, prober=self.get_name())

    def _wait_for_graph(self) -> bool:
        """The start-up barrier (:mod:`srm_stand.graph_check`); True to play, False if stopped."""
        if self._graph_started:
            return True
        timeout = float(self._params['graph_timeout'])
        t0 = time.monotonic()
        nodes = ', '.join(self._list_param('graph_wait_nodes')) or 'no node'
        self.get_logger().info(f'start-up barrier: waiting for {nodes} and every matched endpoint')
        next_probe = 0.0
        while not self._stop.is_set():
            if time.monotonic() >= next_probe:  # data-path probes, every 20 ms while waiting
                self.send_probe()
                next_probe = time.monotonic() + 0.02
            missing = self._barrier_missing()
            if not missing:
                self.get_logger().info(f'start-up barrier passed in {time.monotonic() - t0:.2f} s')
                self._graph_started = True
                return True
            if time.monotonic() - t0 > timeout:
                raise ReplayError(barrier_timeout_message(timeout, missing))
            time.sleep(0.005)
        return False

    def _setup_services_and_timers(self) -> None:
        p = self._params
        self.create_service(Trigger, f'{SERVICE_PREFIX}/pause', self._srv_pause)
        self.create_service(Trigger, f'{SERVICE_PREFIX}/resume', self._srv_resume)
        self.create_service(SetBool, f'{SERVICE_PREFIX}/set_paused', self._srv_set_paused)
        self.create_service(Seek, f'{SERVICE_PREFIX}/seek', self._srv_seek)
        self.create_service(SetRate, f'{SERVICE_PREFIX}/set_rate', self._srv_set_rate)
        self.create_timer(1.0 / p['status_rate'], self._publish_status)
        # /clock is published by the timing thread (between deadlines): an executor timer at
        # 100 Hz would compete with it for the GIL.
        self._clock_period_ns = round(_NS / p['clock_rate']) if self._clock_pub is not None else 0
        self._next_clock = 0
        if p['log_period'] > 0:
            self.create_timer(p['log_period'], self._log_progress)
        self._status_msg = ReplayStatus()
        self._status_msg.bag = str(self.bag.path)

    # -- services ----------------------------------------------------------------------
    def _control(self, fn: Any, *args: Any) -> Any:
        with self._cond:
            result = fn(*args)
            self._cond.notify_all()
        self._publish_status()
        return result

    def _srv_pause(self, _req: Any, resp: Any) -> Any:
        resp.success = self._control(self.player.pause)
        resp.message = f'paused at {self.player.position:.3f} s' if resp.success else 'not playing'
        return resp

    def _srv_resume(self, _req: Any, resp: Any) -> Any:
        resp.success = self._control(self.player.resume)
        resp.message = f'playing from {self.player.position:.3f} s' if resp.success else 'not paused'
        return resp

    def _srv_set_paused(self, req: Any, resp: Any) -> Any:
        return self._srv_pause(req, resp) if req.data else self._srv_resume(req, resp)

    def _srv_seek(self, req: Any, resp: Any) -> Any:
        try:
            self._control(self.player.seek, float(req.time))
        except ReplayError as exc:
            resp.success, resp.message = False, str(exc)
            return resp
        self.get_logger().info(f'seek to {req.time:.3f} s')
        resp.success, resp.message = True, f'at {req.time:.3f} s'
        return resp

    def _srv_set_rate(self, req: Any, resp: Any) -> Any:
        try:
            self._control(self.player.set_rate, float(req.rate))
        except ReplayError as exc:
            resp.success, resp.message = False, str(exc)
            return resp
        afap = ' (as fast as possible)' if req.rate == 0 else ''
        self.get_logger().info(f'rate set to {req.rate:g}{afap}')
        resp.success, resp.message = True, f'rate {req.rate:g}'
        return resp

    # -- periodic topics ---------------------------------------------------------------
    def _publish_status(self) -> None:
        if not self._graph_started:
            return  # nothing before the barrier: the recorder must get every status published
        m = self._status_msg
        with self._cond:
            pl = self.player
            m.state, m.position, m.start, m.end = pl.state, pl.position, pl.start, pl.end
            m.rate, m.looping, m.loop_count = pl.rate, pl.loop, pl.loop_count
            m.messages_published = pl.messages_published
        m.header.stamp = self.get_clock().now().to_msg()
        m.blocks_published, m.samples_published = self.blocks_published, self.samples_published
        counts = self.published_counts()
        counts[self._status_pub.topic_name] = self._status_pub.count + 1  # this one included
        m.topic_names = list(counts)
        m.topic_counts = [int(n) for n in counts.values()]
        self._status_pub.publish(m)
        self._last_state = m.state

    def _publish_clock(self) -> None:
        with self._cond:
            ns = self.player.clock_ns()
        self._clock_pub.publish(Clock(clock=stamp(ns)))
        self._next_clock = max(self._next_clock + self._clock_period_ns, time.monotonic_ns())

    def _clock_due(self, before: int | None = None) -> bool:
        """Publish /clock if due; True if the next tick falls before ``before`` (wall ns)."""
        if not self._clock_period_ns:
            return False
        if time.monotonic_ns() >= self._next_clock:
            self._publish_clock()
        return before is not None and self._next_clock < before

    def _log_progress(self) -> None:
        pl = self.player
        if pl.state == STATE_FINISHED:
            return
        late = self.lateness.summary()
        rate = 'as fast as possible' if pl.rate == 0 else f'rate {pl.rate:g}'
        self.get_logger().info(
            f'{pl.position:.2f}/{pl.end:.2f} s, {rate}, {"paused, " if pl.state == STATE_PAUSED else ""}'
            f'{self.blocks_published} blocks, {self.samples_published} samples, '
            f'{pl.messages_published} messages' + (f', loop {pl.loop_count}' if pl.loop else '')
            + (f', lateness p99 {late["p99_s"] * 1e3:.2f} ms' if late['n'] else ''))

    # -- timing thread -----------------------------------------------------------------
    def on_start(self) -> None:
        """Freeze the set-up objects out of the collector's scans, start the timing thread."""
        gc.collect()
        gc.freeze()  # set-up objects leave the collector's scans: shorter pauses while playing
        self.start()

    def start(self) -> None:
        """Start the timing thread."""
        self._thread.start()

    def stop(self) -> None:
        """Stop the timing thread (Ctrl-C or exit)."""
        self._stop.set()
        with self._cond:
            self._cond.notify_all()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)

    def _run_safe(self) -> None:
        try:
            self._run()
        except Exception as exc:  # never die silently: report and let main exit non-zero
            if not self._stop.is_set():
                self.get_logger().error(f'replay stopped: {type(exc).__name__}: {exc}')
                self.exit_code = 1
        finally:
            self.finished.set()

    def _wait_for_subscribers(self) -> bool:
        want = int(self._params['wait_for_subscribers'])
        if want <= 0:
            return True
        timeout = self._params['wait_timeout']
        t_end = time.monotonic() + timeout if timeout > 0 else float('inf')
        names = ', '.join(pub.topic_name for pub in self._wait_pubs)
        self.get_logger().info(f'waiting for {want} subscriber(s) on {names}')
        while not self._stop.is_set():
            if all(pub.get_subscription_count() >= want for pub in self._wait_pubs):
                time.sleep(0.3)  # let the subscribers' side of discovery complete too
                return True
            if time.monotonic() > t_end:
                self.get_logger().warning(
                    f"parameter 'wait_timeout': {want} subscriber(s) on {names} not there after "
                    f'{timeout:g} s; playing anyway')
                return True
            time.sleep(0.01)
        return False

    def _run(self) -> None:
        p = self._params
        self._warm_up()  # while the other nodes are still starting
        if not self._wait_for_subscribers() or not self._wait_for_graph():
            return
        for pub, raw in self._firing:
            pub.publish(raw)
        margin_ns = round(p['spin_margin'] * _NS)
        window = self._window = int(p['afap_window'])
        cond, pl = self._cond, self.player
        self._publish_status()
        self.get_logger().info(
            f'playing {self.bag.path} ({pl.start:.3f} to {pl.end:.3f} s, '
            + ('as fast as possible' if pl.rate == 0 else f'rate {pl.rate:g}')
            + (', looping' if pl.loop else '') + (', paused' if pl.state == STATE_PAUSED else '') + ')')
        with cond:
            pl.start_playback()
        while not self._stop.is_set():
            with cond:
                msg = pl.peek()
                if msg is None or pl.state == STATE_PAUSED:
                    if msg is None and self._finish():
                        return
                    self._flush_derived()
                    self._clock_due()
                    cond.wait(timeout=(self._clock_period_ns or 100_000_000) / _NS)
                    continue
                deadline = pl.deadline_ns(msg)
                gen = pl.generation
            if deadline is not None and not self._wait_until(deadline, margin_ns, gen):
                continue
            with cond:
                if pl.generation != gen:
                    continue
                pl.pop()
                afap = pl.rate == 0
            self._publish(msg, deadline, afap, window)

    def _wait_until(self, deadline: int, margin_ns: int, gen: int) -> bool:
        """Sleep until ``margin_ns`` before the deadline, then spin; False if the schedule changed."""
        cond, now = self._cond, time.monotonic_ns
        # Derived streams one block at a time while enough slack remains before the deadline;
        # running short of slack (high rate), still at most MAX_PENDING blocks are left, so
        # they never pile up into a burst that a keep-last queue would drop.
        while self._pending and (deadline - now() > margin_ns + FLUSH_BUDGET_NS
                                 or len(self._pending) > MAX_PENDING):
            self._flush_derived(one=True)
        while True:
            remaining = deadline - now()
            if remaining <= margin_ns:
                break
            wake = deadline - margin_ns
            if self._clock_due(before=wake):
                wake = self._next_clock
            with cond:
                if self.player.generation != gen or self._stop.is_set():
                    return False
                cond.wait(timeout=max(0, min(wake - now(), 50_000_000)) / _NS)
        while now() < deadline:
            pass
        return True

    def _publish(self, msg: BagMessage, deadline: int | None, afap: bool, window: int) -> None:
        pub = self._pubs[msg.topic]
        pub.publish(msg.raw)
        if deadline is not None:
            self.lateness.add(time.monotonic_ns() - deadline)
        if msg.topic in BLOCK_TOPICS:
            self.blocks_published += 1
            self._pending.append((msg.topic, msg.raw))  # decoded in the slack before the next deadline
            if deadline is None:
                self._flush_derived()
        if afap:
            self._clock_due()
            self._backpressure(pub)
        if self.player.state != self._last_state:
            self._publish_status()

    def _backpressure(self, pub: Any) -> None:
        """As fast as possible: every ``afap_window`` messages on ``pub``, wait for acknowledgements."""
        n = self._afap_count.get(pub.topic_name, 0) + 1
        if n >= self._window:
            n = 0
            self._wait_acked(pub)
        self._afap_count[pub.topic_name] = n

    def _wait_acked(self, pub: Any, timeout: float = 1.0) -> None:
        """Block until every matched subscriber acknowledged what ``pub`` sent (AFAP backpressure)."""
        t0 = time.monotonic()
        while not self._stop.is_set() and pub.get_subscription_count() > 0:
            if pub.wait_for_all_acked(Duration(seconds=timeout)):
                return
            if time.monotonic() - t0 > 10:
                self.get_logger().warning(
                    f'{pub.topic_name}: a subscriber has not acknowledged for '
                    f'{time.monotonic() - t0:.0f} s; still waiting', throttle_duration_sec=10)

    def _warm_up(self) -> None:
        """Decode one block and build the derived messages once, so the first deadline is not late."""
        for topic in BLOCK_TOPICS:
            if topic in self._pubs:
                first = self.bag.first_message(topic)
                if first is not None:
                    decode_block(first.raw)

    def _flush_derived(self, *, one: bool = False) -> None:
        """Publish the decimated streams of the blocks published so far (done in deadline slack)."""
        if one:
            pending, self._pending = self._pending[:1], self._pending[1:]
        else:
            pending, self._pending = self._pending, []
        for topic, raw in pending:
            block = decode_block(raw)
            self.samples_published += len(block.samples)
            self._derive(topic, block)

    def _derive(self, topic: str, block: Any) -> None:
        kind = 'pressure' if topic == BLOCK_TOPICS[0] else 'thrust'
        pub = self._pressure_pub if kind == 'pressure' else self._thrust_pub
        if pub is None:
            return
        entry = self._decim.get(kind)
        if entry is None:
            wanted = self._params[f'{kind}_sensor']
            if wanted and block.sensor_id != wanted:
                return
            entry = self._decim[kind] = (block.sensor_id, Decimator(self._params[f'{kind}_rate']))
        sensor, dec = entry
        if block.sensor_id != sensor:
            return
        stamps, means = dec.feed(block)
        afap = self.player.rate == 0
        m = self._fluid if kind == 'pressure' else self._wrench  # reused: publish copies it
        m.header.frame_id = block.frame_id
        hs = m.header.stamp
        for ns, value in zip(stamps.tolist(), means.tolist(), strict=True):
            if kind == 'pressure':
                m.fluid_pressure = value
            else:
                m.wrench.force.x = value
            hs.sec, hs.nanosec = divmod(ns, _NS)
            pub.publish(m)
            if afap:
                self._backpressure(pub)

    def _finish(self) -> bool:
        """Called (under the lock) when the window is played out; True = leave the thread."""
        if self._last_state != STATE_FINISHED:
            self._cond.release()
            try:
                self._flush_derived()
                self._publish_status()
                # Exit only once the subscribers have everything (STATE_FINISHED included).
                extra = (self._pressure_pub, self._thrust_pub, self._clock_pub, self._status_pub)
                for pub in [*self._pubs.values(), *(q for q in extra if q is not None)]:
                    if pub.get_subscription_count() > 0:
                        pub.wait_for_all_acked(Duration(seconds=5.0))
                self._log_summary()
            finally:
                self._cond.acquire()
        return bool(self._params['exit_on_finish'])

    def _log_summary(self) -> None:
        late = self.lateness.summary()
        wall = time.monotonic() - self._wall_start
        text = (f'finished: {self.blocks_published} blocks, {self.samples_published} samples, '
                f'{self.player.messages_published} messages in {wall:.2f} s wall')
        if late['n']:
            text += (f'; publish lateness p50 {late["p50_s"] * 1e3:.3f} ms, '
                     f'p99 {late["p99_s"] * 1e3:.3f} ms, max {late["max_s"] * 1e3:.3f} ms '
                     f'over {late["n"]} messages')
        self.get_logger().info(text)
        self.write_stats()

    def write_stats(self) -> None:
        """Write the ``stats_file`` JSON (counters, lateness), if one is configured."""
        path = self._params['stats_file']
        if not path:
            return
        data = {'bag': str(self.bag.path), 'blocks': self.blocks_published,
                'samples': self.samples_published, 'messages': self.player.messages_published,
                'loops': self.player.loop_count, 'wall_s': time.monotonic() - self._wall_start,
                'state': self.player.state, 'lateness': self.lateness.summary()}
        Path(path).write_text(json.dumps(data, indent=1))

    def destroy_node(self) -> None:
        self.stop()
        self.write_stats()
        self.player.close()
        self.bag.close()
        super().destroy_node()



_CLI_PARAMS = (('rate', float), ('start_offset', float), ('duration', float))


def _parse_cli(argv: list[str]) -> tuple[list[Any], list[str]]:
    """Split ``srm play [BAG] [--rate R] ...`` from the ROS arguments; returns (overrides, ros argv)."""
    plain = remove_ros_args(['srm play', *argv])[1:]
    ros = [a for a in argv if a not in plain] if plain else list(argv)
    parser = argparse.ArgumentParser(
        prog='srm play', description='Replay a rosbag2 bag onto ROS topics (see docs/replay.md). '
        'Every option is also a node parameter (--ros-args -p name:=value).')
    parser.add_argument('bag', nargs='?', help='rosbag2 directory')
    parser.add_argument('--rate', type=float, help='rate factor (1 live pace, 0 as fast as possible)')
    parser.add_argument('--start-offset', type=float, help='start offset, s')
    parser.add_argument('--duration', type=float, help='playback duration, s (0 = to the end)')
    parser.add_argument('--loop', action='store_true', help='loop')
    parser.add_argument('--start-paused', action='store_true', help='start paused')
    parser.add_argument('--skip-damaged', action='store_true', help='play around damaged chunks (logged)')
    args = parser.parse_args(plain)
    overrides = []
    if args.bag:
        overrides.append(Parameter('bag', value=args.bag))
    for name, _ in _CLI_PARAMS:
        value = getattr(args, name)
        if value is not None:
            overrides.append(Parameter(name, value=float(value)))
    for name in ('loop', 'start_paused', 'skip_damaged'):
        if getattr(args, name):
            overrides.append(Parameter(name, value=True))
    return overrides, ros


FASTDDS_PROFILE = Path(__file__).resolve().parents[1] / 'config' / 'fastdds_local.xml'


def _use_fastdds_profile() -> None:
    """Load the replay's Fast DDS profile (short heartbeat period) unless the user set one."""
    if os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') != 'rmw_fastrtps_cpp':
        return
    candidates = [FASTDDS_PROFILE]
    try:  # an installed (non-symlink) package: share/srm_stand/config
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory('srm_stand')) / 'config' / FASTDDS_PROFILE.name)
    except (ImportError, LookupError, KeyError, ValueError):
        pass
    for path in candidates:
        if path.is_file():
            os.environ.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', str(path))
            return


def main(args: Sequence[str] | None = None) -> int:
    """Run the replay node (``python -m srm_stand.replay_node --ros-args ...`` or ``srm play``)."""
    argv = list(sys.argv[1:] if args is None else args)
    try:
        overrides, ros_argv = _parse_cli(argv)
    except Exception as exc:  # bad --ros-args: rclpy's RCLInvalidROSArgsError is not exported
        print(f'replay_node: error: {exc}'.splitlines()[0], file=sys.stderr)
        return 2
    _use_fastdds_profile()
    sys.setswitchinterval(0.0005)  # the timing thread must get the GIL back quickly
    return run_node(lambda: ReplayNode(parameter_overrides=overrides), name='replay_node', ros_args=ros_argv,
                    errors=(SrmStandError,))


if __name__ == '__main__':
    sys.exit(main())
