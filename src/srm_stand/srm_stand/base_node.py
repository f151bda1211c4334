"""The one skeleton every srm-stand node follows: a :class:`GraphNode` and :func:`run_node`.

The five nodes (replay, recorder, analysis, flight, Foxglove bridge) are each a class in a
module of their own that imports rclpy at the top, and a ``main()`` that hands a factory to
:func:`run_node`, which builds, spins and shuts down every node the same way (as the nodes
of ros2/demos do):

* ``rclpy.init`` without rclpy's signal handlers; SIGINT, SIGTERM and SIGHUP only set a
  stop flag (while the node is still being built they abort the build, unless the node
  asks otherwise), so the node's shutdown hook can still publish and nothing is cut in
  the middle of a write;
* an executor spun in 0.1 s steps until the flag is set, the node says it is done
  (:attr:`GraphNode.done`) or the context is shut down: rclpy's C++ ``EventsExecutor``
  (about a quarter of the CPU time per message of the Python ``SingleThreadedExecutor``:
  the recorder and the analysis take thousands of messages a second), or the Python one
  with ``SRM_EXECUTOR=single`` (:func:`make_executor`);
* :meth:`GraphNode.on_shutdown`, ``destroy_node``, ``rclpy.try_shutdown``;
* before ``rclpy.init``, :func:`srm_stand.network.configure_process` applies the network
  mode (``SRM_NETWORK``: local by default, every DDS socket on loopback) and DDS Security
  (``SRM_SECURITY``); unusable settings stop the node with one line, before it joins DDS;
* bad input (the node's error classes, rclpy parameter errors, bad ``--ros-args``) is one
  line on stderr and a non-zero exit code, never a traceback; neither is Ctrl-C.

The rclpy import of the node modules is paid once, when the ``srm`` dispatcher imports the
command's module (:mod:`srm_stand.cli`), so ``srm --help`` stays fast.
"""

from __future__ import annotations

import inspect
import itertools
import json
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.duration import Duration
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
    ParameterUninitializedException,
)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String

from srm_stand.errors import NetworkError, SecurityError
from srm_stand.graph_check import graph_id, hidden, parse_report
from srm_stand.network import configure_process
from srm_stand.topics import PROBE, READY, Topic

__all__ = [
    'EXECUTORS', 'PARAMETER_ERRORS', 'STOP_SIGNALS', 'CountingPublisher', 'GraphNode', 'executor_kind',
    'make_executor', 'qos_profile', 'run_node',
]

#: Signals that stop a node cleanly (SIGHUP: the terminal or SSH session went away).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
#: rclpy's parameter errors: bad input, reported in one line.
PARAMETER_ERRORS: tuple[type[Exception], ...] = (
    InvalidParameterValueException, InvalidParameterTypeException, ParameterUninitializedException,
    ParameterException)


#: Readiness reports (the start-up barrier): looked at every READY_FAST_S s, and every
#: READY_SLOW_S s once nothing has changed for READY_SETTLE_S s (a change: fast again).
READY_FAST_S, READY_SLOW_S, READY_SETTLE_S = 0.05, 0.5, 5.0
#: Values of ``SRM_EXECUTOR``: the executor :func:`run_node` spins.
EXECUTORS = ('events', 'single')


def executor_kind(kind: str | None = None) -> str:
    """``kind`` (default ``SRM_EXECUTOR``, else ``'events'``) checked; ValueError naming
    ``SRM_EXECUTOR`` when it is not one of :data:`EXECUTORS`."""
    kind = (os.environ.get('SRM_EXECUTOR') or 'events') if kind is None else kind
    if kind not in EXECUTORS:
        raise ValueError(f'SRM_EXECUTOR must be one of {", ".join(EXECUTORS)}, got {kind!r}')
    return kind


def make_executor(kind: str | None = None, *, context: Any = None) -> Any:
    """The executor named by ``kind`` (default ``SRM_EXECUTOR``, else ``'events'``).

    ``'events'``: ``rclpy.experimental.EventsExecutor`` (C++, driven by the middleware's
    events, about 21 us of CPU per message against 83 us for the Python executor, measured
    with 8 raw subscriptions at 5000 messages/s); ``'single'``: ``SingleThreadedExecutor``.

    Raises
    ------
    ValueError
        An unknown name (one line, naming ``SRM_EXECUTOR``).
    """
    if executor_kind(kind) == 'events':
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def qos_profile(topic: Topic, *, depth: int | None = None) -> QoSProfile:
    """The publisher QoS of ``topic`` (:mod:`srm_stand.topics`), keep-last ``depth`` if given."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=topic.depth if depth is None else depth,
        reliability=ReliabilityPolicy.RELIABLE if topic.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if topic.transient_local else DurabilityPolicy.VOLATILE)


class CountingPublisher(Publisher):
    """A publisher that counts the messages it published (end-to-end accounting)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._counter = itertools.count(1)
        #: messages published so far
        self.count = 0

    def publish(self, msg: Any) -> None:
        """Publish ``msg`` (a message or its serialized bytes) and count it."""
        super().publish(msg)
        self.count = next(self._counter)  # atomic under the GIL: safe from several threads


class GraphNode(Node):
    """Base class of the srm-stand nodes: what :func:`run_node` drives.

    Besides the life cycle (:meth:`on_start`, :meth:`on_shutdown`, :attr:`done`) it keeps
    the node's part of the graph's bookkeeping:

    * every publisher it creates is a :class:`CountingPublisher`; every subscription
      callback counts what it took (:attr:`consumed`, unless ``count_consumed`` is False);
    * :meth:`readiness` (matched endpoints per topic) is published on the hidden latched
      topic ``/_srm/ready`` whenever it changes (the replay's start-up barrier reads it);
      it also names the nodes whose data-path probes (``/_srm/probe``, :meth:`send_probe`)
      this node received, so the barrier knows the data path is up, not only discovery;
    * at exit the counts and :attr:`problems` go to the JSON file of the parameter
      ``graph_stats_file`` (the launcher's accounting table).

    Attributes
    ----------
    done : threading.Event
        Set by the node when it has finished its work (the replay at the end of its bag);
        :func:`run_node` then stops spinning.
    exit_code : int
        Exit code :func:`run_node` returns after a normal end.
    stop_requested : bool
        True once a stop signal arrived.
    consumed : dict
        Topic -> messages taken by this node's subscriptions.
    problems : list of str
        Results that must not be trusted (e.g. an INCOMPLETE flight): the launcher exits
        non-zero when a node reports any.
    results : dict
        Short live results for the run statistics (e.g. the flight status).

    Class attribute ``spin_with``: None (the default of :func:`make_executor`) or ``'single'``
    for a node whose subscription callbacks take the message info (rclpy's EventsExecutor
    fails on those: ``SystemError: null argument to internal routine``).
    """

    #: count the messages each subscription callback takes (the recorder counts its bag)
    count_consumed = True
    spin_with: str | None = None

    def __init__(self, node_name: str, **kwargs: Any) -> None:
        self.consumed: dict[str, int] = {}
        self.problems: list[str] = []
        self.results: dict[str, Any] = {}
        self.graph_done = False
        self._extra_endpoints: list[Any] = []
        #: nodes whose data-path probe this node received (start-up barrier)
        self._heard: set[str] = set()
        self._foreign_nodes: set[str] = set()
        self._own_nodes: set[str] = set()
        self._probe_pub: Any = None
        super().__init__(node_name, **kwargs)
        self.done = threading.Event()
        self.exit_code = 0
        self.stop_requested = False
        self._stats_file = str(self.declare_parameter('graph_stats_file', '', ParameterDescriptor(
            description="write the per-topic counts as JSON here at exit (srm run / srm demo); '' = none"
        )).value)
        self._ready_pub = super().create_publisher(String, READY.name, qos_profile(READY))
        self._last_report = ''
        super().create_subscription(String, PROBE.name, self._on_probe, qos_profile(PROBE))
        self._ready_changed = time.monotonic()
        self._ready_timer = self.create_timer(READY_FAST_S, self._publish_readiness)

    # -- endpoints ----------------------------------------------------------------------
    def create_publisher(self, msg_type: Any, topic: str, qos_profile: Any, **kwargs: Any) -> Any:
        """Create a counting publisher (rclpy's own topics stay plain)."""
        if not hidden(topic):
            kwargs.setdefault('publisher_class', CountingPublisher)
        return super().create_publisher(msg_type, topic, qos_profile, **kwargs)

    def create_subscription(self, msg_type: Any, topic: str, callback: Callable[[Any], None],
                            qos_profile: Any, **kwargs: Any) -> Any:
        """Create a subscription whose callback counts the messages it takes."""
        if self.spin_with != 'single' and len(inspect.signature(callback).parameters) >= 2:
            raise TypeError(
                f'{type(self).__name__}: the callback of {topic} takes the message info, which '
                "rclpy's EventsExecutor cannot pass: set spin_with = 'single' on the node class"
            )
        if not self.count_consumed or hidden(topic):
            return super().create_subscription(msg_type, topic, callback, qos_profile, **kwargs)
        holder: list[Any] = []
        consumed = self.consumed

        def count() -> None:
            name = holder[0].topic_name
            consumed[name] = consumed.get(name, 0) + 1

        # rclpy passes the message info only to a callback that takes two arguments
        if len(inspect.signature(callback).parameters) >= 2:
            def counted(msg: Any, info: Any) -> None:
                count()
                callback(msg, info)
        else:
            def counted(msg: Any) -> None:  # type: ignore[misc]
                count()
                callback(msg)

        sub = super().create_subscription(msg_type, topic, counted, qos_profile, **kwargs)
        holder.append(sub)
        return sub

    def watch_endpoint(self, endpoint: Any) -> None:
        """Report ``endpoint`` (a publisher or subscription of a helper node) in :meth:`readiness`."""
        self._extra_endpoints.append(endpoint)

    def count_consumed_message(self, topic: str, n: int = 1) -> None:
        """Count ``n`` messages taken on ``topic`` outside a subscription callback."""
        self.consumed[topic] = self.consumed.get(topic, 0) + n

    def published_counts(self) -> dict[str, int]:
        """Topic -> messages published by this node (all its counting publishers)."""
        counts: dict[str, int] = {}
        for pub in [*self.publishers, *self._extra_endpoints]:
            if isinstance(pub, CountingPublisher):
                counts[pub.topic_name] = counts.get(pub.topic_name, 0) + pub.count
        return counts

    def readiness(self) -> dict[str, Any]:
        """This node's report for the start-up barrier: matched endpoints per topic."""
        pubs: dict[str, int] = {}
        subs: dict[str, int] = {}
        for ep in [*self.publishers, *self.subscriptions, *self._extra_endpoints]:
            name = ep.topic_name
            if hidden(name):
                continue
            if isinstance(ep, Publisher):
                pubs[name] = min(pubs.get(name, 1 << 30), ep.get_subscription_count())
            else:
                subs[name] = min(subs.get(name, 1 << 30), ep.get_publisher_count())
        return {'node': self.get_name(), 'graph': graph_id(), 'pubs': pubs, 'subs': subs,
                'heard': sorted(self._heard), 'done': self.graph_done}

    def own_graph_report(self, text: str, named: Sequence[str] = ()) -> dict[str, Any] | None:
        """A readiness report of this graph, parsed; None if malformed or another graph's.

        A report is this graph's when it carries this process's graph id (the same launcher)
        or comes from a node in ``named`` (``graph_wait_nodes``: e.g. the control room's nodes,
        started by another launcher in the lab-network mode). Any other node is named in a
        warning, once: two graphs in one ROS domain share (and record) each other's topics.
        """
        try:
            report = parse_report(text)
        except ValueError:
            return None
        if report['graph'] == graph_id():
            self._own_nodes.add(report['node'])
            return report
        if report['node'] in named and report['node'] not in self._own_nodes:
            return report  # (a node of the same name from this launcher takes precedence)
        if report['node'] not in self._foreign_nodes:
            self._foreign_nodes.add(report['node'])
            self.get_logger().warn(
                f"node {report['node']} of another launcher is in ROS domain "
                f"{os.environ.get('ROS_DOMAIN_ID', '0')}: not waited for (not in graph_wait_nodes); two "
                'graphs in one domain share every topic: name it in graph_wait_nodes if it is part of '
                'this one, else give each graph its own ROS_DOMAIN_ID')
        return None

    def send_probe(self) -> None:
        """Publish one data-path probe (this node's name on ``/_srm/probe``; the start-up barrier)."""
        if self._probe_pub is None:
            self._probe_pub = super().create_publisher(String, PROBE.name, qos_profile(PROBE))
        self._probe_pub.publish(String(data=self.get_name()))

    def _on_probe(self, msg: Any) -> None:
        if msg.data not in self._heard and msg.data != self.get_name():
            self._heard.add(msg.data)
            self._publish_readiness()  # at once: the sender's barrier waits for it

    def _publish_readiness(self) -> None:
        text = json.dumps(self.readiness(), sort_keys=True)
        now = time.monotonic()
        fast = round(READY_FAST_S * 1e9)
        if text != self._last_report:
            self._last_report = text
            self._ready_pub.publish(String(data=text))
            self._ready_changed = now
            if self._ready_timer.timer_period_ns != fast:
                self._ready_timer.timer_period_ns = fast
        elif now - self._ready_changed > READY_SETTLE_S and self._ready_timer.timer_period_ns == fast:
            # nothing has changed for a while: look less often (0.6 % of a core per node at 20 Hz)
            self._ready_timer.timer_period_ns = round(READY_SLOW_S * 1e9)

    # -- accounting ----------------------------------------------------------------------
    def mark_done(self) -> None:
        """This node has finished its work for the run (the launcher may stop it now)."""
        if not self.graph_done:
            self.graph_done = True
            self._publish_readiness()
            self.write_graph_stats()

    def write_graph_stats(self, *, final: bool = False) -> None:
        """Write the counts, results and problems to ``graph_stats_file`` (if set).

        ``final``: written at exit, after every subscriber acknowledged what we published
        (the launcher may stop the recorder then).
        """
        if not self._stats_file:
            return
        data = {'node': self.get_name(), 'published': self.published_counts(),
                'consumed': dict(self.consumed), 'results': self.results,
                'problems': list(self.problems), 'done': self.graph_done, 'final': final,
                'time': time.time()}
        path = Path(self._stats_file)
        tmp = path.with_suffix('.tmp')
        tmp.write_text(json.dumps(data, indent=1, default=str))
        tmp.replace(path)

    def flush_publishers(self, timeout: float = 2.0) -> None:
        """Wait (at most ``timeout`` s in all) until every subscriber acknowledged what we published."""
        t_end = time.monotonic() + timeout
        for pub in list(self.publishers):
            if not isinstance(pub, CountingPublisher) or pub.count == 0:
                continue
            left = t_end - time.monotonic()
            if left <= 0 or not rclpy.ok():
                return
            try:
                if pub.get_subscription_count() > 0:
                    pub.wait_for_all_acked(Duration(seconds=left))
            except Exception:  # best effort at shutdown
                return

    def request_stop(self) -> None:
        """Ask the spin loop to stop (safe to call from a signal handler)."""
        self.stop_requested = True

    def on_start(self) -> None:
        """Called once the node is built and added to the executor, before spinning."""

    def on_shutdown(self, executor: SingleThreadedExecutor) -> None:
        """Called after spinning, before ``destroy_node`` (publish what is still open)."""


def run_node(factory: Callable[[], GraphNode], *, name: str, ros_args: Sequence[str] = (),
             errors: tuple[type[BaseException], ...] = (), error_code: int = 2,
             error_prefix: str | None = None, error_stream: TextIO | None = None,
             interruptible_build: bool = True) -> int:
    """Build the node with ``factory``, spin it until stopped, shut it down; returns the exit code.

    Parameters
    ----------
    factory : callable
        Builds the node (after ``rclpy.init``).
    name : str
        Program name given to ``rclpy.init`` and used in error lines.
    ros_args : sequence of str
        Command-line arguments for ``rclpy.init`` (``--ros-args ...``).
    errors : tuple of exception classes
        Bad-input errors of the node: one line ``<prefix><message>``, exit ``error_code``.
    error_code : int
        Exit code for those errors (and for bad ``--ros-args``).
    error_prefix : str, optional
        Start of the error line (default ``'<name>: error: '``).
    error_stream : file, optional
        Where the error line goes (default stderr).
    interruptible_build : bool
        A stop signal while the node is being built aborts the build (True) or only sets
        the stop flag, so the build completes and is shut down normally (False: the
        recorder, whose bag must be closed).
    """
    prefix = f'{name}: error: ' if error_prefix is None else error_prefix

    def fail(exc: BaseException) -> None:
        print((prefix + str(exc)).splitlines()[0], file=error_stream or sys.stderr, flush=True)

    state: dict[str, Any] = {'node': None, 'stop': False, 'building': False}

    def on_signal(_signum: int, _frame: Any) -> None:
        state['stop'] = True
        node = state['node']
        if node is not None:
            node.request_stop()
        elif state['building'] and interruptible_build:
            raise KeyboardInterrupt

    previous = {s: signal.signal(s, on_signal) for s in STOP_SIGNALS}
    rc = 0
    try:
        try:  # network mode (local by default) and DDS Security, before any participant exists
            configure_process()
            kind = executor_kind()
        except (NetworkError, SecurityError, ValueError) as exc:
            fail(exc)
            return error_code
        try:
            rclpy.init(args=[name, *ros_args], signal_handler_options=SignalHandlerOptions.NO)
        except Exception as exc:  # rclpy's RCLInvalidROSArgsError is not exported
            fail(exc)
            return error_code
        executor = None
        try:
            state['building'] = not state['stop']
            if state['building']:
                node = factory()
                state['node'] = node
                state['building'] = False
                if state['stop']:
                    node.request_stop()
                executor = make_executor(node.spin_with or kind)
                executor.add_node(node)
                node.on_start()
                while rclpy.ok() and not node.stop_requested and not node.done.is_set():
                    executor.spin_once(timeout_sec=0.1)
                rc = node.exit_code
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except (*errors, *PARAMETER_ERRORS) as exc:
            fail(exc)
            rc = error_code
        except Exception:
            if rclpy.ok() and not state['stop']:
                raise
            # A stop signal while the node was being built (e.g. the context shut down under
            # it): a requested stop, not a crash.
        finally:
            node = state['node']
            if node is not None:
                try:
                    if executor is not None and rclpy.ok():
                        node.on_shutdown(executor)
                        node.flush_publishers()
                finally:
                    try:
                        node.write_graph_stats(final=True)
                    finally:
                        node.destroy_node()
            rclpy.try_shutdown()
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
    return rc
