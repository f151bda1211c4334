"""ROS 2 node: serve the stand's topics to the Foxglove app over WebSocket (foxglove-sdk).

Subscribes the selected topics raw (serialized CDR, no deserialization) as they appear in
the graph, with a QoS matching their publishers (reliable and transient-local only when
every publisher offers it), and forwards the bytes to a Foxglove WebSocket server with
message encoding ``cdr`` and schema encoding ``ros2msg``: the Foxglove app decodes them as
it does from ``foxglove_bridge``. The last messages of transient-local topics
(``/stand/firing``, ``/analysis/events``) are kept and re-sent when a client subscribes,
as a latched subscriber would get them. All the protocol work is
:class:`srm_stand.foxglove_bridge.FoxgloveBridge`.

Run: ``python -m srm_stand.foxglove_bridge_node --ros-args -p port:=8765`` or
``srm bridge [--port N] [--host ADDR] [TOPIC ...]``; then in the Foxglove app, *Open
connection* -> *Foxglove WebSocket* -> ``ws://127.0.0.1:8765`` (docs/foxglove.md).
"""

from __future__ import annotations

import argparse
import collections
import sys
import threading
import time
from collections.abc import Sequence
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterValueException, ParameterException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from srm_stand.bag_io import message_class
from srm_stand.base_node import GraphNode, run_node
from srm_stand.errors import BridgeError, SrmStandError
from srm_stand.foxglove_bridge import (
    DEFAULT_PORT,
    DEFAULT_TOPICS,
    TOPIC_TYPES,
    FoxgloveBridge,
    parse_topics,
    topic_selected,
)

__all__ = ['FoxgloveBridgeNode', 'main']


class FoxgloveBridgeNode(GraphNode):
    """Raw subscriptions to the selected topics, forwarded to a Foxglove WebSocket server."""

    count_consumed = False  # a viewer: not part of the accounting
    spin_with = 'single'  # the callbacks take the message info (receive stamps)

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('foxglove_bridge', **kwargs)
        p = self._declare_parameters()
        self._topics = p['topics']
        self._qos_depth = p['qos_depth']
        self._latched_keep = p['latched_keep']
        self._subs: dict[str, Any] = {}
        self._skipped: set[str] = set()
        self._latched: dict[str, collections.deque[tuple[bytes, int]]] = {}
        self._replay_pending: set[str] = set()
        self._pending_lock = threading.Lock()
        self.forwarded: dict[str, int] = {}
        self.bridge = FoxgloveBridge(
            host=p['host'],
            port=p['port'],
            name=p['server_name'],
            message_backlog=p['message_backlog'],
            on_first_subscribe=self._on_first_subscribe,
        )
        try:
            if p['advertise_known']:
                self._advertise_known()
            self._discover()
            self.create_timer(p['discovery_interval'], self._discover)
            self.create_timer(0.1, self._replay_latched)
        except BaseException:  # e.g. SIGTERM during start-up: do not leave the server running
            self.bridge.close()
            raise
        self.get_logger().info(
            f'Foxglove WebSocket server on {self.bridge.url} '
            f'(port {self.bridge.port}); topics {", ".join(self._topics)}'
        )

    # -- parameters -------------------------------------------------------------------
    def _declare_parameters(self) -> dict[str, Any]:
        def declare(name: str, default: Any, description: str, **ranges: Any) -> Any:
            try:
                return self.declare_parameter(
                    name, default, ParameterDescriptor(description=description, **ranges)
                ).value
            except (InvalidParameterValueException, ParameterException) as exc:
                reason = str(exc).splitlines()[0]
                if 'Reason: ' in reason:  # rclpy: "Invalid parameter value (...) ... Reason: <why>: <name>"
                    reason = reason.split('Reason: ', 1)[1].removesuffix(f': {name}')
                raise BridgeError(f'parameter {name}: {reason}') from None

        def irange(lo: int, hi: int) -> dict[str, Any]:
            return {'integer_range': [IntegerRange(from_value=lo, to_value=hi, step=0)]}

        def frange(lo: float, hi: float) -> dict[str, Any]:
            return {'floating_point_range': [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]}

        p: dict[str, Any] = {}
        p['host'] = declare(
            'host', '127.0.0.1', 'bind address of the WebSocket server (0.0.0.0 serves the network)'
        )
        p['port'] = declare(
            'port', DEFAULT_PORT, 'TCP port of the WebSocket server (0 = any free port)', **irange(0, 65535)
        )
        p['topics'] = parse_topics(
            list(
                declare('topics', list(DEFAULT_TOPICS), 'topics to serve: names or fnmatch globs (/flight/*)')
            )
        )
        p['server_name'] = declare('server_name', 'srm-stand', 'server name shown in the Foxglove app')
        p['discovery_interval'] = declare(
            'discovery_interval', 1.0, 'period of the graph scan for new topics, s', **frange(0.05, 60.0)
        )
        p['message_backlog'] = declare(
            'message_backlog',
            1024,
            'messages buffered per client before the oldest is dropped',
            **irange(1, 1_000_000),
        )
        p['qos_depth'] = declare('qos_depth', 100, 'history depth of each subscription', **irange(1, 100_000))
        p['latched_keep'] = declare(
            'latched_keep',
            100,
            'messages of each transient-local topic re-sent to a new client',
            **irange(1, 10_000),
        )
        p['advertise_known'] = bool(
            declare(
                'advertise_known',
                True,
                'advertise our topics (exact names) with their known types at start, '
                'before their publishers appear, so that open Foxglove panels subscribe at once',
            )
        )
        p['host'] = str(p['host'])
        return p

    def _advertise_known(self) -> None:
        for topic in self._topics:
            msgtype = TOPIC_TYPES.get(topic)
            if msgtype is None:
                continue  # a glob or a topic of someone else's: advertised when it appears
            try:
                self.bridge.advertise(topic, msgtype)
            except BridgeError as exc:
                self.get_logger().warning(f'{topic}: not advertised in advance ({exc})')

    # -- discovery ----------------------------------------------------------------------
    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or topic in self._skipped or not topic_selected(topic, self._topics):
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # only subscribers so far: the offered QoS is not known yet
            try:
                self._subscribe(topic, types[0], publishers)
            except Exception as exc:
                self._skipped.add(topic)
                self.get_logger().error(f'{topic}: not served ({type(exc).__name__}: {exc})'.splitlines()[0])

    def _subscribe(self, topic: str, msgtype: str, publishers: Sequence[Any]) -> None:
        profiles = [p.qos_profile for p in publishers]
        reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in profiles)
        latched = all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in profiles)
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=self._qos_depth,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )
        msg_class = message_class(msgtype)
        self.bridge.advertise(
            topic,
            msgtype,
            metadata={
                'qos_reliability': 'reliable' if reliable else 'best_effort',
                'qos_durability': 'transient_local' if latched else 'volatile',
            },
        )
        keep = None
        if latched:
            keep = self._latched.setdefault(topic, collections.deque(maxlen=self._latched_keep))
        publish = self.bridge.publish
        counts = self.forwarded

        def forward(data: bytes, info: Any) -> None:
            stamp = (info.get('received_timestamp') if isinstance(info, dict) else None) or time.time_ns()
            if keep is not None:
                keep.append((bytes(data), stamp))
            if publish(topic, data, stamp):
                counts[topic] = counts.get(topic, 0) + 1

        self._subs[topic] = self.create_subscription(msg_class, topic, forward, qos, raw=True)
        self.get_logger().info(
            f'serving {topic} [{msgtype}] {"reliable" if reliable else "best_effort"}'
            f'{" transient_local" if latched else ""}'
        )

    # -- latched topics -----------------------------------------------------------------
    def _on_first_subscribe(self, topic: str) -> None:
        # Called from the server's thread: only note it; the node's timer re-sends.
        with self._pending_lock:
            self._replay_pending.add(topic)

    def _replay_latched(self) -> None:
        with self._pending_lock:
            pending, self._replay_pending = self._replay_pending, set()
        for topic in pending:
            for data, stamp in list(self._latched.get(topic, ())):
                self.bridge.publish(topic, data, stamp)

    def destroy_node(self) -> None:
        bridge = getattr(self, 'bridge', None)
        if bridge is not None:
            bridge.close()
        super().destroy_node()


def _cli_overrides(argv: Sequence[str]) -> list[str]:
    """``srm bridge`` options -> ``--ros-args -p`` overrides."""
    parser = argparse.ArgumentParser(
        prog='srm bridge',
        description='Serve the stand topics to the Foxglove app over WebSocket '
        '(ROS parameters of the node may also be given after --ros-args).',
    )
    parser.add_argument('topics', nargs='*', help='topics or globs to serve (default: all of ours)')
    parser.add_argument('--host', help='bind address (default 127.0.0.1)')
    parser.add_argument('--port', type=int, help=f'TCP port (default {DEFAULT_PORT}; 0 = any free port)')
    args = parser.parse_args(list(argv))
    ros: list[str] = []
    if args.topics:
        ros += ['-p', 'topics:=[' + ','.join(f"'{t}'" for t in args.topics) + ']']
    if args.host is not None:
        ros += ['-p', f"host:='{args.host}'"]
    if args.port is not None:
        ros += ['-p', f'port:={args.port}']
    return ros


def main(args: Sequence[str] | None = None) -> int:
    """Run the bridge node (``python -m srm_stand.foxglove_bridge_node --ros-args ...`` or ``srm bridge``)."""
    argv = list(sys.argv[1:] if args is None else args)
    cut = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    own, ros_args = argv[:cut], argv[cut:]
    extra = _cli_overrides(own)
    if extra:
        ros_args = ['--ros-args', *extra, *ros_args[1:]]
    return run_node(FoxgloveBridgeNode, name='foxglove_bridge', ros_args=ros_args, errors=(SrmStandError,))


if __name__ == '__main__':
    sys.exit(main())
