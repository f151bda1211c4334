"""Recorder node: chosen topics (or all) into a rosbag2-layout MCAP directory.

The node discovers topics and their types from the ROS graph (every
``discovery_interval`` seconds, so topics that appear later are picked up), subscribes
with ``raw=True`` and hands the serialized CDR bytes straight to
:class:`srm_stand.recorder.BagRecorder` — no deserialization on the hot path.

QoS: like ``ros2 bag record``'s adaptive QoS, a topic is subscribed *reliable* if every
publisher offers reliable (else best effort) and *transient-local* if every publisher
offers it (so the latched ``/stand/firing`` is recorded even when it was published
before the recorder started). History: keep-all for reliable topics when ``keep_all`` is
true (the default: a reader with a full keep-all queue does not acknowledge, so a publisher
that waits for acknowledgements is slowed down instead of losing samples), else keep-last
``qos_depth``.

Log time: the DDS receive time of each message (``received_timestamp`` of the message
info, ns since the epoch), or the node clock — ``/clock`` — when ``use_sim_time`` is
true. Publish time: the source timestamp.

Shutdown: SIGINT (Ctrl-C) and SIGTERM only set a flag that the spin loop checks at least
every 0.1 s; the bag is then closed (last chunk, summary, footer, metadata.yaml). A
``KeyboardInterrupt`` is never raised in the middle of a chunk write. After ``kill -9``
run ``srm record --recover DIR``.

Also the ``srm record`` command (see :func:`main`).
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import time
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from srm_stand import topics
from srm_stand.bag_io import message_class
from srm_stand.base_node import GraphNode, run_node
from srm_stand.errors import RecorderError
from srm_stand.recorder import DEFAULT_CHUNK_SIZE, BagRecorder, message_definition, qos_profile

__all__ = ['RecorderNode', 'main']

_GIB = 1 << 30
#: messages taken directly per callback before yielding to the executor (fairness)
_DRAIN_MAX = 256
#: bytes of messages one round holds before writing them (large blocks at MHz rates)
_SWEEP_BYTES = 4 << 20


def _received(entry: tuple[Any, bytes, dict[str, Any]]) -> int:
    return entry[2].get('received_timestamp') or 0


def _enum_name(value: Any) -> str:
    name = getattr(value, 'name', str(value))
    return name.lower()


def _duration(d: Any) -> tuple[int, int]:
    ns = int(getattr(d, 'nanoseconds', 0))
    if ns >= (1 << 63) - 1 or ns < 0:            # rmw "infinite" as rosbag2 stores it
        return 2147483647, 4294967295
    return divmod(ns, 1_000_000_000)


def _offered(profile: QoSProfile) -> dict[str, Any]:
    return qos_profile(
        reliability=_enum_name(profile.reliability), durability=_enum_name(profile.durability),
        history=_enum_name(profile.history), depth=profile.depth,
        deadline=_duration(profile.deadline), lifespan=_duration(profile.lifespan),
        liveliness=_enum_name(profile.liveliness),
        liveliness_lease_duration=_duration(profile.liveliness_lease_duration))


def _graph_type_hash(publishers: Sequence[Any]) -> str | None:
    """``RIHS01_<hex>`` the publishers advertise (what rosbag2 stores), None if unknown."""
    for info in publishers:
        h = getattr(info, 'topic_type_hash', None)
        value = bytes(getattr(h, 'value', b'') or b'')
        if getattr(h, 'version', 0) == 1 and any(value):
            return f'RIHS01_{value.hex()}'
    return None


class RecorderNode(GraphNode):
    """Subscribe raw to the selected topics and write them into an MCAP bag."""

    count_consumed = False  # what it took is what the bag holds
    spin_with = 'single'  # the callbacks take the message info (receive and source stamps)

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('recorder', **kwargs)
        p = self._declare_parameters()
        self._subscriptions_by_topic: dict[str, Any] = {}
        self._drains: list[Any] = []
        self._takers: list[Any] = []  # take_one of every subscription (_sweep)
        self._skipped: set[str] = set()
        output = p['output'] or datetime.now().strftime('rosbag2_%Y_%m_%d-%H_%M_%S')
        try:
            self.bag = BagRecorder(
                Path(output), compression=p['compression'], chunk_size=p['chunk_size'],
                split_size=p['split_size'], split_duration=p['split_duration'],
                flush_interval=p['flush_interval'])
        except RecorderError as exc:
            raise RecorderError(f'parameter output: {exc}') from None
        self._use_sim_time = bool(self.get_parameter('use_sim_time').value)
        if p['graph_topics']:
            self._subscribe_graph_topics()
        self._discover()
        # Steady-clock timers: with use_sim_time a paused or absent /clock must not stop
        # discovery or the time-based chunk flush.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._discovery_timer = self.create_timer(p['discovery_interval'], self._discover, clock=steady)
        self._poll_timer = self.create_timer(min(0.25, p['flush_interval']), self.bag.poll, clock=steady)
        what = 'all topics' if p['all_topics'] else ', '.join(p['topics'])
        self.get_logger().info(f'recording {what} into {self.bag.path}'
                               f' (compression {p["compression"]}, chunk {p["chunk_size"]} B)')

    # -- parameters -------------------------------------------------------------------
    def _declare_parameters(self) -> dict[str, Any]:
        def declare(name: str, default: Any, description: str, **ranges: Any) -> Any:
            try:
                return self.declare_parameter(
                    name, default, ParameterDescriptor(description=description, **ranges)).value
            except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
                reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                raise RecorderError(f'parameter {name}: {reason}') from None

        p: dict[str, Any] = {}
        p['output'] = declare('output', '', 'bag directory to create (must not exist); '
                              "'' = rosbag2_YYYY_MM_DD-HH_MM_SS in the working directory")
        p['topics'] = list(declare('topics', [''], 'topics to record (string array)'))
        p['topics'] = [t for t in p['topics'] if t]
        p['all_topics'] = bool(declare('all_topics', False, 'record every topic of the graph (-a)'))
        p['exclude'] = declare('exclude', '', 'regular expression: matching topics are not recorded')
        p['include_hidden'] = bool(declare('include_hidden', False,
                                           'with all_topics: also hidden topics (/_...)'))
        p['compression'] = declare('compression', 'none', "MCAP chunk compression: 'none' or 'zstd'")
        p['chunk_size'] = declare('chunk_size', DEFAULT_CHUNK_SIZE, 'uncompressed MCAP chunk size, bytes',
                                  integer_range=[IntegerRange(from_value=1024, to_value=_GIB, step=0)])
        p['split_size'] = declare('split_size', 0, 'start a new .mcap file at this size, bytes (0 = never)',
                                  integer_range=[IntegerRange(from_value=0, to_value=1 << 50, step=0)])
        p['split_duration'] = declare('split_duration', 0.0,
                                      'start a new .mcap file after this much log time, s (0 = never)',
                                      floating_point_range=[FloatingPointRange(
                                          from_value=0.0, to_value=1e7, step=0.0)])
        p['flush_interval'] = declare('flush_interval', 0.5,
                                      'write a pending chunk older than this, s (bounds loss on kill -9)',
                                      floating_point_range=[FloatingPointRange(
                                          from_value=0.01, to_value=3600.0, step=0.0)])
        p['discovery_interval'] = declare('discovery_interval', 0.5,
                                          'period of the graph scan for new topics, s',
                                          floating_point_range=[FloatingPointRange(
                                              from_value=0.01, to_value=60.0, step=0.0)])
        p['graph_topics'] = bool(declare('graph_topics', False,
                                         'subscribe up front to every topic of the srm-stand graph '
                                         '(srm_stand.topics, docs/topics.md) with its known type and QoS, '
                                         'before any publisher exists (srm run / srm demo)'))
        p['keep_all'] = bool(declare('keep_all', True,
                                     'reliable topics: keep-all history (flow control, no overwrite)'))
        p['qos_depth'] = declare('qos_depth', 1000, 'keep-last history depth (best-effort topics, '
                                 'or all topics with keep_all false)',
                                 integer_range=[IntegerRange(from_value=1, to_value=100000, step=0)])
        p['coalesce'] = declare('coalesce', 0.02,
                                'after a wake-up, wait this long before taking what is queued, s (0 = '
                                'at once): fewer, larger rounds, and the writes yield to the live '
                                'analysis during a DAQ burst; the log time stays the DDS receive time',
                                floating_point_range=[FloatingPointRange(
                                    from_value=0.0, to_value=0.1, step=0.0)])
        p['nice'] = declare('nice', 5, 'CPU niceness added at start to the thread that writes the bag '
                            '(0-19): disk writes yield to the live analysis; the subscriptions queue '
                            '(keep-all) meanwhile',
                            integer_range=[IntegerRange(from_value=0, to_value=19, step=0)])
        if p['nice']:
            os.nice(int(p['nice']))  # Linux: this (the main, writing) thread and those it starts
        if p['compression'] not in ('none', 'zstd'):
            raise RecorderError(f"parameter compression: must be 'none' or 'zstd', got {p['compression']!r}")
        if not p['topics'] and not p['all_topics']:
            raise RecorderError('parameter topics: empty; name topics to record or set all_topics:=true')
        try:
            self._exclude = re.compile(p['exclude']) if p['exclude'] else None
        except re.error as exc:
            raise RecorderError(f'parameter exclude: invalid regular expression ({exc})') from None
        self._topics = set(p['topics'])
        self._all = p['all_topics']
        self._include_hidden = p['include_hidden']
        self._qos_depth = p['qos_depth']
        self._coalesce = float(p['coalesce'])
        self._caught_up = True  # the last sweep emptied every queue (then the next one waits)
        self._keep_all = p['keep_all']
        return p

    def readiness(self) -> dict[str, Any]:
        """GraphNode's report, plus every named topic not subscribed yet with 0 matched publishers
        (it is subscribed when its publisher is discovered): the start-up barrier waits for it."""
        report = super().readiness()
        for t in sorted(getattr(self, '_topics', ())):
            name = self.resolve_topic_name(t)
            if name not in self._subscriptions_by_topic and name not in self._skipped and self._wanted(name):
                report['subs'].setdefault(name, 0)
        return report

    # -- discovery ----------------------------------------------------------------------
    def _wanted(self, topic: str) -> bool:
        if self._exclude is not None and self._exclude.search(topic):
            return False
        if topic in self._topics:
            return True
        if not self._all:
            return False
        return self._include_hidden or not any(part.startswith('_') for part in topic.split('/'))

    def _subscribe_graph_topics(self) -> None:
        """Subscribe to every graph topic now, with the type and QoS of :mod:`srm_stand.topics`."""
        done = []
        for t in topics.TOPICS.values():
            name = self.resolve_topic_name(t.name)
            if name in self._subscriptions_by_topic or not self._wanted(name):
                continue
            try:
                self._subscribe(t.name, t.type, (), reliable=t.reliable, latched=t.transient_local, log=False)
                done.append(name)
            except Exception as exc:
                self._skipped.add(name)
                self.get_logger().error(f'{name}: not recorded ({type(exc).__name__}: {exc})'.splitlines()[0])
        self.get_logger().info(f'subscribed up front to {len(done)} graph topics ({", ".join(done)})')

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subscriptions_by_topic or topic in self._skipped or not self._wanted(topic):
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # only subscribers so far: the offered QoS is not known yet
            if len(types) > 1:
                self.get_logger().warning(f'{topic}: several types {types}; recording {types[0]}')
            try:
                self._subscribe(topic, types[0], publishers)
            except Exception as exc:
                self._skipped.add(topic)
                self.get_logger().error(f'{topic}: not recorded ({type(exc).__name__}: {exc})')

    def _subscribe(self, topic: str, msgtype: str, publishers: Sequence[Any], *,
                   reliable: bool | None = None, latched: bool | None = None, log: bool = True) -> None:
        """Subscribe raw to ``topic``; QoS from its ``publishers`` (or given, for an up-front subscription).

        The topic is added to the bag when its first message arrives, with the QoS its
        publishers offer at that moment (so an up-front subscription leaves no empty topic).
        """
        profiles = [p.qos_profile for p in publishers]
        if reliable is None:
            reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
        if latched is None:
            latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_ALL if reliable and self._keep_all else HistoryPolicy.KEEP_LAST,
            depth=self._qos_depth,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
        msg_class = message_class(msgtype)
        message_definition(msgtype)  # parsed now (cached), not when the first message arrives
        bag = self.bag
        write = bag.write
        clock = self.get_clock()
        use_sim_time = self._use_sim_time
        holder: list[Any] = []
        tids: list[int] = []

        def add_topic() -> int:
            name = holder[0].topic_name
            offered = self.get_publishers_info_by_topic(name) or publishers
            tids.append(bag.add_topic(name, msgtype,
                                      offered_qos_profiles=[_offered(q.qos_profile) for q in offered],
                                      type_hash_=_graph_type_hash(offered)))
            return tids[0]

        def record(data: bytes, info: dict[str, Any]) -> None:
            stamp = clock.now().nanoseconds if use_sim_time else \
                (info.get('received_timestamp') or time.time_ns())
            write(tids[0] if tids else add_topic(), stamp, data, info.get('source_timestamp') or None)

        def take_one(out: list[tuple[Any, bytes, dict[str, Any]]]) -> bool:
            """Take one queued message into ``out``; False when none is queued."""
            sub = holder[0]
            with sub.handle:
                taken = sub.handle.take_message(msg_class, True)
            if taken is None:
                return False
            out.append((record, *taken))
            return True

        def callback(data: bytes, info: dict[str, Any]) -> None:
            self._sweep([(record, data, info)])

        def drain() -> int:
            """Take and record everything still queued (at shutdown), one message at a time."""
            n, one = 0, []
            while take_one(one):
                rec, data, info = one.pop()
                rec(data, info)
                n += 1
            return n

        sub = self.create_subscription(msg_class, topic, callback, qos, raw=True)
        holder.append(sub)
        self._drains.append(drain)
        self._takers.append(take_one)
        self._subscriptions_by_topic[sub.topic_name] = sub
        if log:
            self.get_logger().info(
                f'subscribed {topic} [{msgtype}] {"reliable" if reliable else "best_effort"}'
                f'{" transient_local" if latched else ""}'
                f'{" keep_all" if qos.history == HistoryPolicy.KEEP_ALL else f" keep_last {qos.depth}"}')

    def _sweep(self, batch: list[tuple[Any, bytes, dict[str, Any]]]) -> None:
        """Record ``batch`` (the message of the callback) and what else is queued on every
        subscription, without a round trip through the executor's wait set: rclpy rebuilds it
        for every callback, which cost more than the write itself (half the recorder's CPU with
        the analysis graph on 8 channels at 100 kHz: about 1800 messages/s over 7 topics, a
        burst on each every hop).

        Caught up (the last sweep emptied every queue), it first waits ``coalesce`` s: what a
        DAQ burst brings is then taken in one round, after the analysis has had the CPU for
        its verdicts. The round is written in receive-time order (each topic's queue is in
        order; across topics the sweep is not). At most ``_DRAIN_MAX`` messages or about
        ``_SWEEP_BYTES``, then back to the executor (timers, discovery, the stop flag); a sweep
        that stops there is followed by one without wait.
        """
        if self._caught_up and self._coalesce > 0:
            time.sleep(self._coalesce)
        budget, room = _DRAIN_MAX, _SWEEP_BYTES - len(batch[0][1])
        while budget > 0 and room > 0:
            took = 0
            for take in self._takers:
                while budget > 0 and room > 0 and take(batch):
                    took += 1
                    budget -= 1
                    room -= len(batch[-1][1])
            if not took:
                break
        self._caught_up = budget > 0 and room > 0
        batch.sort(key=_received)
        for record, data, info in batch:
            record(data, info)

    # -- shutdown -----------------------------------------------------------------------
    def on_shutdown(self, executor: Any) -> None:
        """Record what is still queued on every subscription (the bag is closed next)."""
        for drain in self._drains:
            try:
                drain()
            except Exception as exc:  # a subscription already gone: nothing left to take
                self.get_logger().warning(f'draining a subscription at shutdown failed ({exc})')

    def close(self) -> None:
        """Close the bag (idempotent) and log what was recorded."""
        bag = getattr(self, 'bag', None)
        if bag is None or bag._closed:
            return
        try:
            bag.close()
        finally:
            counts = ', '.join(f'{t.name}: {t.message_count}' for t in bag.topics) or 'no topic'
            self.get_logger().info(
                f'closed {bag.path}: {bag.message_count} messages in {len(bag.files)} file(s) ({counts})')

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


def _cli_overrides(argv: Sequence[str]) -> tuple[list[str], list[str] | None]:
    """``srm record`` options -> ``--ros-args -p`` overrides; returns (ros args, recover dirs)."""
    parser = argparse.ArgumentParser(
        prog='srm record', description='Record topics into a rosbag2-layout MCAP directory '
        '(ROS parameters of the recorder node may also be given after --ros-args).')
    parser.add_argument('topics', nargs='*', help='topics to record')
    parser.add_argument('-a', '--all', action='store_true', help='record every topic')
    parser.add_argument('-o', '--output', help='bag directory to create')
    parser.add_argument('-x', '--exclude', help='regular expression of topics not to record')
    parser.add_argument('--compression', choices=('none', 'zstd'), help='MCAP chunk compression')
    parser.add_argument('--chunk-size', type=int, help='MCAP chunk size, bytes')
    parser.add_argument('--split-size', type=int, help='split at this file size, bytes')
    parser.add_argument('--split-duration', type=float, help='split after this many seconds')
    parser.add_argument('--flush-interval', type=float, help='max age of a pending chunk, s')
    parser.add_argument('--recover', nargs='+', metavar='DIR',
                        help='repair killed or damaged recordings (no ROS needed; keeps NAME.mcap.orig, '
                        'srm record --recover DIR --no-backup does not) and exit')
    args = parser.parse_args(list(argv))
    if args.recover:
        return [], args.recover
    ros: list[str] = []

    def param(name: str, value: Any) -> None:
        ros.extend(['-p', f'{name}:={value}'])

    if args.topics:
        param('topics', '[' + ','.join(f"'{t}'" for t in args.topics) + ']')
    if args.all:
        param('all_topics', 'true')
    for name in ('output', 'exclude', 'compression', 'chunk_size', 'split_size', 'split_duration',
                 'flush_interval'):
        value = getattr(args, name)
        if value is not None:
            param(name, f"'{value}'" if isinstance(value, str) else value)
    return ros, None


def _recover(dirs: Sequence[str]) -> int:
    """``--recover``: srm_stand.integrity's safe recovery (original kept as NAME.mcap.orig)."""
    from srm_stand.integrity import recover_main

    return recover_main(dirs)


def main(args: Sequence[str] | None = None) -> int:
    """Run the recorder node; also ``srm record [TOPIC ...] [-a] [-o DIR] ... [--ros-args ...]``.

    ``srm record --recover DIR`` repairs a killed recording instead (no ROS needed).
    """
    argv = list(sys.argv[1:] if args is None else args)
    if '--ros-args' in argv:
        cut = argv.index('--ros-args')
        own, ros_args = argv[:cut], argv[cut:]
    else:
        own, ros_args = argv, []
    extra, recover_dirs = _cli_overrides(own)
    if recover_dirs:
        return _recover(recover_dirs)
    if extra:
        ros_args = ['--ros-args', *extra, *ros_args[1:]] if ros_args else ['--ros-args', *extra]
    # A signal only sets a flag (also while the node is being built), so no KeyboardInterrupt
    # can land inside a chunk write; the spin loop notices it within 0.1 s and closes the bag.
    return run_node(RecorderNode, name='srm_record', ros_args=ros_args, errors=(RecorderError,),
                    error_code=1, error_prefix='recorder: ', interruptible_build=False)


if __name__ == '__main__':
    sys.exit(main())
