"""run_node's executor: EventsExecutor by default, the Python one where message info is needed."""

from __future__ import annotations

import time

import pytest
import rclpy
from ros_util import start_node

from srm_stand import base_node
from srm_stand.base_node import GraphNode, executor_kind


def test_executor_kind_default_and_bad_value(monkeypatch):
    monkeypatch.delenv('SRM_EXECUTOR', raising=False)
    assert executor_kind() == 'events'
    monkeypatch.setenv('SRM_EXECUTOR', 'single')
    assert executor_kind() == 'single'
    monkeypatch.setenv('SRM_EXECUTOR', 'multi')
    with pytest.raises(ValueError, match=r"SRM_EXECUTOR must be one of events, single, got 'multi'"):
        executor_kind()


def test_bad_executor_is_one_line_error_before_joining_dds(tmp_path, monkeypatch):
    monkeypatch.setenv('SRM_EXECUTOR', 'multi')
    node = start_node('srm_analysis.analysis_node', log_dir=tmp_path)
    assert node.wait(timeout=30) == 2
    node.stop()
    log = node.log_path.read_text(errors='replace')
    assert "SRM_EXECUTOR must be one of events, single, got 'multi'" in log and 'Traceback' not in log


@pytest.fixture
def context():
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


class _Node(GraphNode):
    def __init__(self, context) -> None:
        super().__init__('base_node_test', context=context)


def test_message_info_callback_needs_the_python_executor(context):
    from std_msgs.msg import String

    node = _Node(context)
    try:
        with pytest.raises(TypeError, match=r"callback of /x takes the message info.*spin_with = 'single'"):
            node.create_subscription(String, '/x', lambda msg, info: None, 10)
        node.create_subscription(String, '/x', lambda msg: None, 10)  # one argument: fine
    finally:
        node.destroy_node()


@pytest.mark.parametrize('kind', base_node.EXECUTORS)
def test_each_executor_delivers_and_counts(context, kind):
    from std_msgs.msg import String

    node = _Node(context)
    got: list[str] = []
    node.create_subscription(String, '/base_node_test', lambda m: got.append(m.data), 10)
    pub = node.create_publisher(String, '/base_node_test', 10)
    executor = base_node.make_executor(kind, context=context)
    executor.add_node(node)
    try:
        end = time.monotonic() + 10
        while len(got) < 5 and time.monotonic() < end:
            pub.publish(String(data=str(len(got))))
            executor.spin_once(timeout_sec=0.05)
        assert len(got) >= 5 and node.consumed['/base_node_test'] == len(got)
    finally:
        executor.shutdown()
        node.destroy_node()


def test_readiness_is_looked_at_less_often_once_settled_and_at_once_again_on_a_change(context, monkeypatch):
    from std_msgs.msg import String

    monkeypatch.setattr(base_node, 'READY_SETTLE_S', 0.3)
    node = _Node(context)
    executor = base_node.make_executor('events', context=context)
    executor.add_node(node)
    fast, slow = round(base_node.READY_FAST_S * 1e9), round(base_node.READY_SLOW_S * 1e9)

    def spin_until(cond, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while not cond() and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        return cond()

    try:
        assert node._ready_timer.timer_period_ns == fast
        assert spin_until(lambda: node._ready_timer.timer_period_ns == slow, 5.0)
        before = node._last_report
        pub = node.create_publisher(String, '/base_node_ready_test', 10)  # the report changes
        assert spin_until(lambda: node._last_report != before, 2.0)
        assert '/base_node_ready_test' in node._last_report and node._ready_timer.timer_period_ns == fast
        node.destroy_publisher(pub)
    finally:
        executor.shutdown()
        node.destroy_node()
