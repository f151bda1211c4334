"""The real replay node over DDS, watched by a subscriber in the test process."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ros_util import start_node

from srm_stand import bag_io
from srm_stand.replay import ReplayBag

pytestmark = pytest.mark.ros

EXTERNAL = Path('/work/shared/external/rosbag2')
FS = 20_000.0
T0 = 7 * 10**9
MODULE = 'srm_stand.replay_node'


class Listener:
    """A node in the test process recording what arrives (raw CDR and receive time)."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        rclpy.init()
        self.node = rclpy.create_node('test_listener')
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.got: dict[str, list[tuple[float, Any]]] = {}
        self.lock = threading.Lock()
        self._stop = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop:
            self.executor.spin_once(timeout_sec=0.05)

    def listen(self, topic: str, msg_type: Any, *, raw: bool = True, depth: int = 100,
               transient: bool = False) -> None:
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        # KEEP_ALL: a reliable reader that cannot store a sample does not acknowledge it, so the
        # replay's backpressure holds (a KEEP_LAST reader overwrites what the app has not taken).
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST if transient else HistoryPolicy.KEEP_ALL,
                         durability=(DurabilityPolicy.TRANSIENT_LOCAL if transient
                                     else DurabilityPolicy.VOLATILE))
        self.got.setdefault(topic, [])

        def cb(msg: Any, topic: str = topic) -> None:
            with self.lock:
                self.got[topic].append((time.monotonic(), msg))

        self.node.create_subscription(msg_type, topic, cb, qos, raw=raw)

    def messages(self, topic: str) -> list[Any]:
        with self.lock:
            return [m for _, m in self.got[topic]]

    def times(self, topic: str) -> list[float]:
        with self.lock:
            return [t for t, _ in self.got[topic]]

    def call(self, srv_type: Any, name: str, timeout: float = 10.0, **fields: Any) -> Any:
        client = self.node.create_client(srv_type, name)
        assert client.wait_for_service(timeout_sec=timeout), f'service {name} not available'
        req = srv_type.Request(**fields)
        future = client.call_async(req)
        t_end = time.monotonic() + timeout
        while not future.done() and time.monotonic() < t_end:
            time.sleep(0.01)
        assert future.done(), f'service {name} did not answer'
        self.node.destroy_client(client)
        return future.result()

    def close(self) -> None:
        import rclpy

        self._stop = True
        self._thread.join()
        self.node.destroy_node()
        rclpy.try_shutdown()


@pytest.fixture
def listener() -> Iterator[Listener]:
    lst = Listener()
    yield lst
    lst.close()


def _log(node: Any) -> str:
    return node.log_path.read_text(errors='replace')


def _wait_for(cond: Any, timeout: float, what: str) -> None:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if cond():
            return
        time.sleep(0.02)
    raise AssertionError(f'timed out waiting for {what}')


def _decode_blocks(raws: list[bytes]) -> list[bag_io.Block]:
    from srm_stand.replay import decode_block

    return [decode_block(bytes(r)) for r in raws]


def _make_bag(path: Path, seconds: float, *, block: float = 0.01) -> Path:
    n = round(FS * seconds)
    rng = np.random.default_rng(7)
    chans = [bag_io.Channel('p_head', 'head_end', 'pressure', 'Pa', FS, T0, 5e6 + rng.normal(0, 1e4, n)),
             bag_io.Channel('thrust', 'load_cell', 'force', 'N', FS, T0, 1e3 + rng.normal(0, 1, n))]
    return bag_io.write_canonical_bag(path, chans, block_duration=block,
                                      firing=bag_io.FiringInfo(motor='sprm01', grain_temperature=288.0))


def test_afap_publishes_every_block_in_order(tmp_path: Path, listener: Listener) -> None:
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import FluidPressure

    from srm_interfaces.msg import FiringInfo, ReplayStatus, SampleBlock

    bag = _make_bag(tmp_path / 'bag', 3.0)
    for topic in (bag_io.PRESSURE_BLOCK_TOPIC, bag_io.THRUST_BLOCK_TOPIC):
        listener.listen(topic, SampleBlock)
    listener.listen('/stand/pressure', FluidPressure, raw=False, depth=1000)
    listener.listen('/stand/thrust', WrenchStamped, raw=False, depth=1000)
    listener.listen('/stand/firing', FiringInfo, raw=False, depth=1, transient=True)
    listener.listen('/stand/replay/status', ReplayStatus, raw=False, depth=1, transient=True)
    node = start_node(MODULE, '-p', f'bag:={bag}', '-p', 'rate:=0.0', '-p', 'wait_for_subscribers:=1',
                      '-p', 'pressure_rate:=200.0', '-p', f'stats_file:={tmp_path / "stats.json"}',
                      log_dir=tmp_path)
    try:
        assert node.wait(timeout=60) == 0, node.log()
    finally:
        node.stop()
    channels = bag_io.read_channels(bag)
    for topic, sid in ((bag_io.PRESSURE_BLOCK_TOPIC, 'p_head'), (bag_io.THRUST_BLOCK_TOPIC, 'thrust')):
        _wait_for(lambda t=topic: len(listener.messages(t)) >= 300, 10, f'300 blocks on {topic}')
        blocks = _decode_blocks(listener.messages(topic))
        assert len(blocks) == 300  # zero lost
        assert [b.first_index for b in blocks] == list(range(0, 60_000, 200))
        np.testing.assert_array_equal(np.concatenate([b.samples for b in blocks]), channels[sid].samples)
    _wait_for(lambda: len(listener.messages('/stand/pressure')) >= 600, 10, '/stand/pressure')
    fp = listener.messages('/stand/pressure')
    assert len(fp) == 600  # 3 s at 200 Hz
    np.testing.assert_allclose([m.fluid_pressure for m in fp],
                               channels['p_head'].samples.reshape(600, 100).mean(axis=1), rtol=1e-12)
    assert fp[0].header.frame_id == 'head_end'
    assert fp[0].header.stamp.sec * 10**9 + fp[0].header.stamp.nanosec == T0 + round(49.5 / FS * 1e9)
    _wait_for(lambda: len(listener.messages('/stand/thrust')) >= 3000, 10, '/stand/thrust')
    wr = listener.messages('/stand/thrust')
    np.testing.assert_allclose([m.wrench.force.x for m in wr],
                               channels['thrust'].samples.reshape(3000, 20).mean(axis=1), rtol=1e-12)
    firing = listener.messages('/stand/firing')
    assert firing[0].motor == 'sprm01' and firing[0].grain_temperature == 288.0
    _wait_for(lambda: listener.messages('/stand/replay/status')[-1].state == ReplayStatus.STATE_FINISHED,
              5, 'STATE_FINISHED')
    last = listener.messages('/stand/replay/status')[-1]
    assert (last.blocks_published, last.samples_published) == (600, 120_000)
    assert 'finished: 600 blocks, 120000 samples' in _log(node)


def test_pause_resume_seek_set_rate_and_clock(tmp_path: Path, listener: Listener) -> None:
    from rosgraph_msgs.msg import Clock
    from std_srvs.srv import Trigger

    from srm_interfaces.msg import ReplayStatus, SampleBlock
    from srm_interfaces.srv import Seek, SetRate

    bag = _make_bag(tmp_path / 'bag', 4.0)
    listener.listen(bag_io.PRESSURE_BLOCK_TOPIC, SampleBlock)
    listener.listen('/clock', Clock, raw=False)
    listener.listen('/stand/replay/status', ReplayStatus, raw=False, depth=1, transient=True)
    node = start_node(MODULE, '-p', f'bag:={bag}', '-p', 'start_paused:=true',
                      '-p', 'wait_for_subscribers:=1',
                      '-p', 'wait_topics:=[/stand/pressure/block]', log_dir=tmp_path)
    try:
        blocks = lambda: listener.messages(bag_io.PRESSURE_BLOCK_TOPIC)  # noqa: E731
        _wait_for(lambda: listener.messages('/stand/replay/status'), 15, 'status')
        time.sleep(0.5)
        assert listener.messages('/stand/replay/status')[-1].state == ReplayStatus.STATE_PAUSED
        assert not blocks()  # paused from the start
        _wait_for(lambda: listener.messages('/clock'), 5, '/clock while paused')
        clock = listener.messages('/clock')
        assert all(c.clock.sec * 10**9 + c.clock.nanosec == T0 for c in clock)
        assert listener.call(Trigger, '/stand/replay/resume').success
        _wait_for(lambda: len(blocks()) >= 20, 5, 'blocks after resume')
        resp = listener.call(Trigger, '/stand/replay/pause')
        assert resp.success and resp.message.startswith('paused at')
        time.sleep(0.2)
        n_paused = len(blocks())
        time.sleep(0.5)
        assert len(blocks()) == n_paused
        first_indices = [b.first_index for b in _decode_blocks(blocks())]
        assert first_indices == list(range(0, 200 * n_paused, 200))
        bad = listener.call(Seek, '/stand/replay/seek', time=9.0)
        assert not bad.success and 'outside the played window' in bad.message
        assert listener.call(Seek, '/stand/replay/seek', time=3.0).success
        assert listener.call(Trigger, '/stand/replay/resume').success
        _wait_for(lambda: len(blocks()) > n_paused + 5, 5, 'blocks after seek')
        after = _decode_blocks(blocks()[n_paused:n_paused + 5])
        assert [b.first_index for b in after] == list(range(59_800, 60_800, 200))  # block ending at 3.0 s
        ck = listener.messages('/clock')[-1].clock
        assert T0 + 3 * 10**9 <= ck.sec * 10**9 + ck.nanosec <= T0 + 4 * 10**9
        assert listener.call(SetRate, '/stand/replay/set_rate', rate=0.0).success
        assert node.wait(timeout=20) == 0
        t = [b.first_index for b in _decode_blocks(blocks()[n_paused:])]
        assert t == list(range(59_800, 80_000, 200))
        assert 'rate set to 0 (as fast as possible)' in _log(node)
    finally:
        node.stop()


@pytest.mark.parametrize('name', ['talker_mcap', 'talker_sqlite3'])
def test_real_talker_bag_at_recorded_timing(name: str, tmp_path: Path, listener: Listener) -> None:
    from std_msgs.msg import String

    with ReplayBag(EXTERNAL / name) as bag:
        log_times = np.array([m.log_ns for m in bag.messages(topics=['/topic'])]) / 1e9
    listener.listen('/topic', String, raw=False)
    node = start_node(MODULE, '-p', f'bag:={EXTERNAL / name}', '-p', 'wait_for_subscribers:=1',
                      '-p', 'wait_topics:=[/topic]', log_dir=tmp_path)
    try:
        assert node.wait(timeout=30) == 0, node.log()
    finally:
        node.stop()
    _wait_for(lambda: len(listener.messages('/topic')) >= 10, 5, '10 strings')
    assert [m.data for m in listener.messages('/topic')] == [f'Hello, world! {i}' for i in range(10)]
    arrivals = np.array(listener.times('/topic'))
    # 0.5 s apart as recorded; 50 ms: the receipt jitter of a loaded 2-core machine (20.7 ms
    # seen with the suite on both cores), far below what a replay ignoring the timing would give
    np.testing.assert_allclose(np.diff(arrivals), np.diff(log_times), atol=0.05)
    # ... and the schedule does not drift: each arrival on time since the first
    np.testing.assert_allclose(arrivals - arrivals[0], log_times - log_times[0], atol=0.05)


def test_old_bag_with_basic_types(tmp_path: Path, listener: Listener) -> None:
    from test_msgs.msg import BasicTypes

    with ReplayBag(EXTERNAL / 'test_bag_for_seek') as bag:
        recorded = [m.raw for m in bag.messages()]
    listener.listen('/topic1', BasicTypes)
    node = start_node(MODULE, '-p', f'bag:={EXTERNAL / "test_bag_for_seek"}', '-p', 'wait_for_subscribers:=1',
                      '-p', 'remap:=["topic1:=/topic1"]', log_dir=tmp_path)
    try:
        assert node.wait(timeout=30) == 0, node.log()
    finally:
        node.stop()
    _wait_for(lambda: len(listener.messages('/topic1')) >= 5, 5, '5 BasicTypes')
    assert [bytes(r) for r in listener.messages('/topic1')] == recorded


def test_remap_and_unimportable_type(tmp_path: Path, listener: Listener) -> None:
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    from std_msgs.msg import String

    ts = get_typestore(Stores.ROS2_JAZZY)
    ts.register(get_types_from_msg('int32 x', 'nosuch_msgs/msg/Thing'))
    path = tmp_path / 'mixed'
    with Writer(path, version=9) as writer:
        c_str = writer.add_connection('/chatter', 'std_msgs/msg/String', typestore=ts)
        c_bad = writer.add_connection('/thing', 'nosuch_msgs/msg/Thing', typestore=ts)
        for k in range(5):
            t = 10**9 + k * 10**7
            writer.write(c_str, t, ts.serialize_cdr(ts.types['std_msgs/msg/String'](data=f's{k}'),
                                                    'std_msgs/msg/String'))
            thing = ts.types['nosuch_msgs/msg/Thing'](x=k)
            writer.write(c_bad, t, ts.serialize_cdr(thing, 'nosuch_msgs/msg/Thing'))
    listener.listen('/renamed', String, raw=False)
    node = start_node(MODULE, '-p', f'bag:={path}', '-p', 'remap:=["/chatter:=/renamed"]',
                      '-p', 'wait_for_subscribers:=1', log_dir=tmp_path)
    try:
        assert node.wait(timeout=30) == 0, node.log()
    finally:
        node.stop()
    _wait_for(lambda: len(listener.messages('/renamed')) >= 5, 5, 'renamed topic')
    assert [m.data for m in listener.messages('/renamed')] == [f's{k}' for k in range(5)]
    log = _log(node)
    warning = 'topic /thing: message type nosuch_msgs/msg/Thing cannot be imported; topic skipped'
    assert log.count(warning) == 1


@pytest.mark.parametrize(('args', 'error'), [
    ((), "parameter 'bag': no bag given"),
    (('-p', 'bag:=/nonexistent/bag'), '/nonexistent/bag: bag not found'),
    (('-p', 'rate:=-2.0'), 'Parameter rate out of range'),
    (('-p', 'remap:=[nocolon]'), "parameter 'remap': rule 'nocolon' is not 'from:=to'"),
    (('-p', "remap:=['/stand/pressure/block:=1bad']"),
     "parameter 'remap': /stand/pressure/block:=1bad is not a valid topic name (topic name token must not "
     'start with a number)'),
])
def test_bad_parameters_give_one_line_errors(tmp_path: Path, args: tuple[str, ...], error: str) -> None:
    bag = _make_bag(tmp_path / 'bag', 0.1)
    if args and args[1].startswith(('rate', 'remap')):
        args = ('-p', f'bag:={bag}', *args)
    node = start_node(MODULE, *args, log_dir=tmp_path)
    try:
        assert node.wait(timeout=20) == 2
    finally:
        node.stop()
    assert error in _log(node)
    assert 'Traceback' not in _log(node)


def test_bad_ros_arguments_give_one_line_error(tmp_path: Path) -> None:
    bag = _make_bag(tmp_path / 'bag', 0.1)
    node = start_node(MODULE, '-p', f'bag:={bag}', '--remap', log_dir=tmp_path)
    try:
        assert node.wait(timeout=20) == 2
    finally:
        node.stop()
    expected = "replay_node: error: Failed to parse ROS arguments: Couldn't parse trailing --remap flag"
    assert expected in _log(node)
    assert 'Traceback' not in _log(node)


# SIGTERM lands while the node is being built (after the bag is open, before its publishers).
_SIGTERM_DURING_STARTUP = """
import os, signal, sys, time
import rclpy
from srm_stand import replay, replay_node
_init = replay.ReplayBag.__init__
def init(self, path, **kwargs):
    _init(self, path, **kwargs)
    os.kill(os.getpid(), signal.SIGTERM)
    t_end = time.monotonic() + 10
    while rclpy.ok() and time.monotonic() < t_end:  # rclpy shuts the context down from its own thread
        time.sleep(0.01)
replay.ReplayBag.__init__ = init
sys.exit(replay_node.main(sys.argv[1:]))
"""


def test_sigterm_during_startup_stops_cleanly(tmp_path: Path) -> None:
    import subprocess
    import sys

    bag = _make_bag(tmp_path / 'bag', 0.1)
    proc = subprocess.run([sys.executable, '-c', _SIGTERM_DURING_STARTUP, '--ros-args', '-p', f'bag:={bag}'],
                          capture_output=True, text=True, timeout=30, check=False)
    assert proc.returncode == 0, proc.stderr
    assert 'Traceback' not in proc.stderr + proc.stdout


def test_srm_play_cli_options_and_ros_remap(tmp_path: Path, listener: Listener) -> None:
    import subprocess
    import sys

    from test_msgs.msg import BasicTypes

    listener.listen('/seek_topic', BasicTypes)
    bag = EXTERNAL / 'test_bag_for_seek'
    proc = subprocess.run(
        [sys.executable, '-m', 'srm_stand.cli', 'play', str(bag), '--rate', '0', '--start-offset', '0.2',
         '--ros-args', '-r', 'topic1:=/seek_topic', '-p', 'wait_for_subscribers:=1'],
        capture_output=True, text=True, timeout=30, check=False)
    assert proc.returncode == 0, proc.stderr
    _wait_for(lambda: len(listener.messages('/seek_topic')) >= 3, 5, 'remapped topic')
    time.sleep(0.2)
    with ReplayBag(bag) as b:
        recorded = [m.raw for m in b.messages()][2:]  # start offset 0.2 s: messages at 0.2, 0.3, 0.4 s
    assert [bytes(r) for r in listener.messages('/seek_topic')] == recorded
    assert 'as fast as possible' in proc.stderr + proc.stdout
