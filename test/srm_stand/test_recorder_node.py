"""The recorder node over real DDS: publish from the test, check the MCAP message by message."""

from __future__ import annotations

import array
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from _recording_check import read_mcap_files, read_rosbags
from mcap.reader import make_reader
from ros_util import start_node

from srm_stand.bag_io import typestore
from srm_stand.recorder import recover_bag

rclpy = pytest.importorskip('rclpy')

pytestmark = pytest.mark.ros

N = 40
TOPICS = ['/stand/pressure/block', '/stand/pressure', '/stand/thrust', '/stand/firing']


@pytest.fixture(scope='module')
def ros_node():
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node('recorder_test_publisher', context=context)
    yield node
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def _publishers(node, suffix: str):
    from geometry_msgs.msg import WrenchStamped
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from sensor_msgs.msg import FluidPressure

    from srm_interfaces.msg import FiringInfo, SampleBlock

    ns = f'/t{suffix}'
    firing = node.create_publisher(FiringInfo, ns + '/stand/firing',
                                   QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    return {
        'firing': firing,
        'block': node.create_publisher(SampleBlock, ns + '/stand/pressure/block', 1000),
        'pressure': node.create_publisher(FluidPressure, ns + '/stand/pressure', 1000),
        'thrust': node.create_publisher(WrenchStamped, ns + '/stand/thrust', 1000),
    }, ns


def _publish_firing(pubs) -> None:
    from srm_interfaces.msg import FiringInfo

    msg = FiringInfo(motor='sprm01', propellant='dbp01', grain_temperature=288.0, scenario='nominal')
    pubs['firing'].publish(msg)


def _publish_data(pubs, n: int = N) -> None:
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import FluidPressure

    from srm_interfaces.msg import SampleBlock

    for i in range(n):
        block = SampleBlock(sensor_id='p_head', quantity='pressure', unit='Pa', sample_rate=20000.0,
                            first_index=i * 200)
        block.header.frame_id = 'head_end'
        block.samples = array.array('d', (np.arange(200, dtype=np.float64) + 1000.0 * i).tobytes())
        pubs['block'].publish(block)
        pubs['pressure'].publish(FluidPressure(fluid_pressure=1e6 + i))
        wrench = WrenchStamped()
        wrench.wrench.force.x = 100.0 + i
        pubs['thrust'].publish(wrench)
        time.sleep(0.002)


def _wait_subscribed(pubs, timeout: float = 15.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if all(p.get_subscription_count() > 0 for p in pubs.values()):
            return
        time.sleep(0.05)
    raise AssertionError('recorder did not subscribe to every topic')


def _counts(bag: Path) -> dict[str, int]:
    try:
        info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    except (OSError, yaml.YAMLError, TypeError, KeyError):
        return {}
    return {t['topic_metadata']['name']: t['message_count'] for t in info['topics_with_message_count']}


def _wait_counts(bag: Path, expected: dict[str, int], timeout: float = 15.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if _counts(bag) == expected:
            return
        time.sleep(0.1)
    raise AssertionError(f'metadata.yaml counts {_counts(bag)} != {expected}')


def _expected(ns: str, n: int = N) -> dict[str, int]:
    return {ns + '/stand/pressure/block': n, ns + '/stand/pressure': n, ns + '/stand/thrust': n,
            ns + '/stand/firing': 1}


def _check(messages, ns: str, n: int = N) -> None:
    by_topic: dict[str, list] = {}
    for topic, _, msg in messages:
        by_topic.setdefault(topic, []).append(msg)
    assert {k: len(v) for k, v in by_topic.items()} == _expected(ns, n)
    firing = by_topic[ns + '/stand/firing'][0]
    assert (firing.motor, firing.propellant, firing.grain_temperature) == ('sprm01', 'dbp01', 288.0)
    for i, msg in enumerate(by_topic[ns + '/stand/pressure/block']):
        assert (msg.sensor_id, msg.first_index, msg.header.frame_id) == ('p_head', i * 200, 'head_end')
        np.testing.assert_array_equal(np.asarray(msg.samples), np.arange(200) + 1000.0 * i)
    assert [m.fluid_pressure for m in by_topic[ns + '/stand/pressure']] == [1e6 + i for i in range(n)]
    assert [m.wrench.force.x for m in by_topic[ns + '/stand/thrust']] == [100.0 + i for i in range(n)]


def _log(rec) -> str:
    return rec.log_path.read_text(errors='replace')


def _start(tmp_path: Path, bag: Path, ns: str, *params: str):
    topics = '[' + ','.join(f"'{ns}{t}'" for t in TOPICS) + ']'
    return start_node('srm_stand.recorder_node', '-p', f'output:={bag}', '-p', f'topics:={topics}',
                      '-p', 'discovery_interval:=0.1', *params, log_dir=tmp_path)


def test_record_then_sigint(tmp_path, ros_node):
    pubs, ns = _publishers(ros_node, 'int')
    _publish_firing(pubs)               # latched before the recorder exists
    bag = tmp_path / 'bag'
    rec = _start(tmp_path, bag, ns)
    try:
        _wait_subscribed(pubs)
        # the default nice 5: the recorder's disk writes yield to the live analysis
        assert os.getpriority(os.PRIO_PROCESS, rec.proc.pid) == os.getpriority(os.PRIO_PROCESS, 0) + 5
        _publish_data(pubs)
        _wait_counts(bag, _expected(ns))
    finally:
        rc = rec.stop()
    assert rc == 0, _log(rec)
    assert 'closed' in _log(rec) and f'{ns}/stand/pressure/block: {N}' in _log(rec)
    _check(read_rosbags(bag), ns)
    messages, _ = read_mcap_files(bag)
    _check(messages, ns)
    # receive time is the log time: recent wall-clock nanoseconds, in order
    times = [t for _, t, _ in messages]
    assert times == sorted(times) and abs(times[-1] / 1e9 - time.time()) < 60
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    qos = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles']
           for t in info['topics_with_message_count']}
    assert qos[ns + '/stand/firing'][0]['durability'] == 'transient_local'
    assert qos[ns + '/stand/pressure/block'][0]['reliability'] == 'reliable'
    # the type hash the publishers advertise is the one rosbags computes from the definitions
    hashes = {t['topic_metadata']['name']: t['topic_metadata']['type_description_hash']
              for t in info['topics_with_message_count']}
    assert hashes[ns + '/stand/thrust'] == typestore().hash_rihs01('geometry_msgs/msg/WrenchStamped')
    assert hashes[ns + '/stand/pressure/block'] == typestore().hash_rihs01('srm_interfaces/msg/SampleBlock')


def test_coalesced_rounds_keep_receive_times(tmp_path, ros_node):
    """coalesce 0.05 s: the three topics' messages of 50 ms are taken in one round; each is still
    logged at its DDS receive time, nothing lost."""
    pubs, ns = _publishers(ros_node, 'coal')
    _publish_firing(pubs)
    bag = tmp_path / 'bag'
    rec = _start(tmp_path, bag, ns, '-p', 'coalesce:=0.05')
    try:
        _wait_subscribed(pubs)
        t0 = time.time_ns()
        _publish_data(pubs, 120)  # 2 ms apart
        t1 = time.time_ns()
        _wait_counts(bag, _expected(ns, 120))
    finally:
        rc = rec.stop()
    assert rc == 0, _log(rec)
    messages, _ = read_mcap_files(bag)
    _check(messages, ns, 120)
    blocks = np.array([t for topic, t, _ in messages if topic.endswith('/stand/pressure/block')])
    # receive times, not the time a round took them: spread like the publications (>= 2 ms apart)
    assert t0 <= blocks[0] and blocks[-1] <= t1 + 2_000_000_000
    assert np.median(np.diff(blocks)) > 1e6


def test_all_topics_picks_up_late_topic_and_sigterm(tmp_path, ros_node):
    from std_msgs.msg import String

    bag = tmp_path / 'all'
    rec = start_node('srm_stand.recorder_node', '-p', f'output:={bag}', '-p', 'all_topics:=true',
                     '-p', 'exclude:=^/(?!tall/)', '-p', 'discovery_interval:=0.1',
                     log_dir=tmp_path)
    try:
        time.sleep(1.0)
        late = ros_node.create_publisher(String, '/tall/late', 100)
        _wait_subscribed({'late': late})
        for i in range(5):
            late.publish(String(data=f'late {i}'))
        _wait_counts(bag, {'/tall/late': 5})
    finally:
        rec.proc.send_signal(signal.SIGTERM)
        rc = rec.wait(timeout=15)
        rec.stop()
        ros_node.destroy_publisher(late)
    assert rc == 0, _log(rec)
    assert [m.data for t, _, m in read_rosbags(bag) if t == '/tall/late'] == [f'late {i}' for i in range(5)]
    assert {t for t, _, _ in read_rosbags(bag)} == {'/tall/late'}   # /rosout etc. excluded
    assert len(read_mcap_files(bag)[0]) == 5


def test_kill_9_then_recover(tmp_path, ros_node):
    pubs, ns = _publishers(ros_node, 'kill')
    _publish_firing(pubs)
    bag = tmp_path / 'killed'
    rec = _start(tmp_path, bag, ns, '-p', 'flush_interval:=0.1')
    try:
        _wait_subscribed(pubs)
        _publish_data(pubs)
        _wait_counts(bag, _expected(ns))
        time.sleep(0.3)                 # > flush_interval: the last chunk is on disk
        os.kill(rec.proc.pid, signal.SIGKILL)
        rec.wait(timeout=10)
    finally:
        rec.stop()
    with pytest.raises(Exception, match=r'(?i)magic|footer|truncat'):
        read_rosbags(bag)
    report = recover_bag(bag)
    assert report.repaired == ['killed_0.mcap']
    _check(read_rosbags(bag), ns)
    _check(read_mcap_files(bag)[0], ns)


def test_split_and_zstd(tmp_path, ros_node):
    pubs, ns = _publishers(ros_node, 'split')
    _publish_firing(pubs)
    bag = tmp_path / 'split'
    rec = _start(tmp_path, bag, ns, '-p', 'compression:=zstd', '-p', 'chunk_size:=8192',
                 '-p', 'split_size:=4000')
    try:
        _wait_subscribed(pubs)
        _publish_data(pubs, 120)
        _wait_counts(bag, _expected(ns, 120))
    finally:
        rc = rec.stop()
    assert rc == 0, _log(rec)
    files = sorted(bag.glob('*.mcap'))
    assert len(files) >= 3
    for f in files:
        with f.open('rb') as fh:
            assert {c.compression for c in make_reader(fh).get_summary().chunk_indexes} <= {'zstd'}
    _check(read_rosbags(bag), ns, 120)
    _check(read_mcap_files(bag)[0], ns, 120)


def test_bad_parameter_is_one_line_error(tmp_path):
    rec = start_node('srm_stand.recorder_node', '-p', f'output:={tmp_path / "x"}', '-p', 'all_topics:=true',
                     '-p', 'compression:=lz5', log_dir=tmp_path)
    assert rec.wait(timeout=20) == 1
    rec.stop()
    assert "recorder: parameter compression: must be 'none' or 'zstd', got 'lz5'" in _log(rec)
    rec = start_node('srm_stand.recorder_node', '-p', f'output:={tmp_path / "y"}', log_dir=tmp_path)
    assert rec.wait(timeout=20) == 1
    rec.stop()
    assert 'recorder: parameter topics: empty; name topics to record or set all_topics:=true' in _log(rec)
    assert not (tmp_path / 'y').exists()
    for param, match in [
            ('chunk_size:=10', 'recorder: parameter chunk_size: Invalid parameter value (10)'),
            ('flush_interval:=abc', "recorder: parameter flush_interval: Trying to set parameter "
                                    "'flush_interval' to 'abc'"),
            ('coalesce:=0.5', 'recorder: parameter coalesce: Invalid parameter value (0.5)')]:
        rec = start_node('srm_stand.recorder_node', '-p', 'all_topics:=true', '-p', param,
                         '-p', f'output:={tmp_path / "z"}', log_dir=tmp_path)
        assert rec.wait(timeout=20) == 1
        rec.stop()
        assert match in _log(rec) and 'Traceback' not in _log(rec)
    assert not (tmp_path / 'z').exists()


def test_bad_ros_arguments_are_one_line_error(tmp_path):
    rec = start_node('srm_stand.recorder_node', '-p', 'all_topics:=true', '-p', f'output:={tmp_path / "r"}',
                     '--remap', log_dir=tmp_path)
    assert rec.wait(timeout=20) == 1
    rec.stop()
    assert "recorder: failed to initialize rcl: Couldn't parse trailing --remap flag" in _log(rec)
    assert 'Traceback' not in _log(rec)
    assert not (tmp_path / 'r').exists()


def test_srm_record_cli_recover_and_overrides(tmp_path, capsys):
    from srm_stand.recorder_node import _cli_overrides, main

    ros, recover = _cli_overrides(['/a', '/b', '-o', 'out', '--compression', 'zstd', '--split-size', '1000'])
    assert recover is None
    assert ros == ['-p', "topics:=['/a','/b']", '-p', "output:='out'", '-p', "compression:='zstd'",
                   '-p', 'split_size:=1000']
    assert main(['--recover', str(tmp_path / 'none')]) == 1
    assert 'srm record --recover: ' in capsys.readouterr().err


def test_use_sim_time_logs_clock_time(tmp_path, ros_node):
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String

    clock = ros_node.create_publisher(Clock, '/clock', 10)
    data = ros_node.create_publisher(String, '/tsim/data', 100)
    bag = tmp_path / 'sim'
    rec = start_node('srm_stand.recorder_node', '-p', f'output:={bag}', '-p', "topics:=['/tsim/data']",
                     '-p', 'use_sim_time:=true', '-p', 'discovery_interval:=0.1', log_dir=tmp_path)
    try:
        _wait_subscribed({'data': data, 'clock': clock})
        for _ in range(10):                          # let the recorder's time source catch up
            msg = Clock()
            msg.clock.sec = 100
            clock.publish(msg)
            time.sleep(0.05)
        for i in range(3):
            data.publish(String(data=str(i)))
        _wait_counts(bag, {'/tsim/data': 3})
    finally:
        rc = rec.stop()
        ros_node.destroy_publisher(clock)
        ros_node.destroy_publisher(data)
    assert rc == 0, _log(rec)
    assert [t for _, t, _ in read_rosbags(bag)] == [100 * 10**9] * 3


def test_graph_topics_are_subscribed_up_front_and_reported_ready(ros_node, tmp_path: Path) -> None:
    """Issue 9: with graph_topics the recorder subscribes to every graph topic before any publisher
    exists (known types and QoS), reports it on /_srm/ready, and adds a topic with its first message."""
    import json

    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    from srm_interfaces.msg import FlightSummary
    from srm_stand import topics

    latched = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    reports: list = []
    ros_node.create_subscription(String, '/_srm/ready', lambda m: reports.append(json.loads(m.data)), latched)
    out = tmp_path / 'bag'
    rec = start_node('srm_stand.recorder_node', '-p', f'output:={out}', '-p', 'all_topics:=true', '-p',
                     'graph_topics:=true', log_dir=tmp_path)
    ex = rclpy.executors.SingleThreadedExecutor(context=ros_node.context)
    ex.add_node(ros_node)
    try:
        t_end = time.monotonic() + 20
        while time.monotonic() < t_end and not any(r['node'] == 'recorder' for r in reports):
            ex.spin_once(timeout_sec=0.05)
        mine = [r for r in reports if r['node'] == 'recorder']
        assert mine, rec.log()
        # every graph topic subscribed before anything publishes it
        assert set(mine[0]['subs']) >= set(topics.TOPICS), mine[0]
        assert mine[0]['subs']['/flight/summary'] == 0
        pub = ros_node.create_publisher(FlightSummary, '/flight/summary', QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        pub.publish(FlightSummary(range=21600.0, status=FlightSummary.STATUS_INCOMPLETE, status_reason='cut'))
        while time.monotonic() < t_end and not any(r['subs'].get('/flight/summary') for r in reports):
            ex.spin_once(timeout_sec=0.05)
        assert any(r['subs'].get('/flight/summary') == 1 for r in reports)
        time.sleep(0.5)
    finally:
        ex.remove_node(ros_node)
        assert rec.stop() == 0, rec.log_path.read_text()
    from srm_stand.bag_io import open_reader

    reader = open_reader(out)
    try:
        counts = {c.topic: c.msgcount for c in reader.connections}
    finally:
        reader.close()
    # the latched summary recorded; no empty topic for the graph topics nobody published
    # (the module's other tests leave latched /t*/stand/firing publishers behind: recorded too)
    assert {t: n for t, n in counts.items() if t in topics.TOPICS} == {'/flight/summary': 1}
