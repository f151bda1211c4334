"""The one skeleton every srm-stand node follows: a :class:`GraphNode` and :func:`run_node`.

The five nodes (replay, recorder, analysis, flight, Foxglove bridge) are each a class in a
module of their own that imports rclpy at the top, and a ``main()`` that hands a factory to
:func:`run_node`, which builds, spins and shuts down every node the same way (as the nodes
of ros2/demos do):

* ``rclpy.init`` without rclpy's signal handlers; SIGINT, SIGTERM and SIGHUP only set a
  stop flag (while the node is still being built they abort the build, unless the node
  asks otherwise), so the node's shutdown hook can still publish and nothing is cut in
  the middle of a write;
* a single-threaded executor spun in 0.1 s steps until the flag is set, the node says it
  is done (:attr:`GraphNode.done`) or the context is shut down;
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

import signal
import sys
import threading
from collections.abc import Callable, Sequence
from typing import Any, TextIO

import rclpy
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
    ParameterUninitializedException,
)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from srm_stand.errors import NetworkError, SecurityError
from srm_stand.network import configure_process
from srm_stand.topics import Topic

__all__ = ['PARAMETER_ERRORS', 'STOP_SIGNALS', 'GraphNode', 'qos_profile', 'run_node']

#: Signals that stop a node cleanly (SIGHUP: the terminal or SSH session went away).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
#: rclpy's parameter errors: bad input, reported in one line.
PARAMETER_ERRORS: tuple[type[Exception], ...] = (
    InvalidParameterValueException, InvalidParameterTypeException, ParameterUninitializedException,
    ParameterException)


def qos_profile(topic: Topic, *, depth: int | None = None) -> QoSProfile:
    """The publisher QoS of ``topic`` (:mod:`srm_stand.topics`), keep-last ``depth`` if given."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=topic.depth if depth is None else depth,
        reliability=ReliabilityPolicy.RELIABLE if topic.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if topic.transient_local else DurabilityPolicy.VOLATILE)


class GraphNode(Node):
    """Base class of the srm-stand nodes: what :func:`run_node` drives.

    Attributes
    ----------
    done : threading.Event
        Set by the node when it has finished its work (the replay at the end of its bag);
        :func:`run_node` then stops spinning.
    exit_code : int
        Exit code :func:`run_node` returns after a normal end.
    stop_requested : bool
        True once a stop signal arrived.
    """

    def __init__(self, node_name: str, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.done = threading.Event()
        self.exit_code = 0
        self.stop_requested = False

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
        except (NetworkError, SecurityError) as exc:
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
                executor = SingleThreadedExecutor()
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
                finally:
                    node.destroy_node()
            rclpy.try_shutdown()
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
    return rc
