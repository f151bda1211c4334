"""`srm run` / `srm demo` with the real replay and recorder nodes; recordings checked message by message."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from ros_util import SrmProcess, pid_alive, wait_pids_gone

from srm_stand import bag_io
from srm_stand.launcher import _split
from srm_stand.replay import ReplayBag, decode_block

pytestmark = pytest.mark.ros

FS = 20_000.0


def _make_bag(path: Path, seconds: float = 2.0) -> Path:
    n = round(FS * seconds)
    rng = np.random.default_rng(3)
    chans = [bag_io.Channel('p_head', 'head_end', 'pressure', 'Pa', FS, 10**9, 5e6 + rng.normal(0, 1e4, n)),
             bag_io.Channel('thrust', 'load_cell', 'force', 'N', FS, 10**9, 1e3 + rng.normal(0, 1, n))]
    return bag_io.write_canonical_bag(path, chans, firing=bag_io.FiringInfo(motor='sprm01'))


#: ``srm ...`` in a child process, its output collected line by line
Launcher = SrmProcess


def _block_messages(path: Path, topic: str) -> list[bytes]:
    with ReplayBag(path) as bag:
        return [m.raw for m in bag.messages(topics=[topic])]


def test_split_forwarded_ros_args() -> None:
    assert _split(['--bag', 'b', '--', '--ros-args', '-p', 'x:=1']) == (['--bag', 'b'], ['-p', 'x:=1'])
    assert _split(['--bag', 'b', '--ros-args', '-r', 'a:=b']) == (['--bag', 'b'], ['-r', 'a:=b'])
    assert _split(['--no-flight']) == (['--no-flight'], [])


def test_run_ctrl_c_leaves_a_complete_recording(tmp_path: Path) -> None:
    source = _make_bag(tmp_path / 'source')
    record = tmp_path / 'rec'
    params = tmp_path / 'params.yaml'
    # one params file for several nodes, as ROS params files allow
    params.write_text('/**:\n  ros__parameters:\n    qos_depth: 1000\n'
                      'replay_node:\n  ros__parameters:\n    rate: 0.0\n    pressure_rate: 500.0\n')
    run = Launcher('run', '--bag', str(source), '--record', str(record), '--no-analysis', '--no-flight',
                   '--params-file', str(params), '--', '--ros-args', '-p', 'log_period:=0.5')
    try:
        run.wait_line('[replay  ] ', 30)
        run.wait_line('replay finished', 60)
        time.sleep(1.0)  # let the recorder take the last messages off its queue
        run.proc.send_signal(signal.SIGINT)
        assert run.wait(timeout=40) == 0, run.text
    finally:
        run.kill()
    text = run.text
    assert 'as fast as possible' in text  # rate from the replay_node section of the params file
    assert 'Ctrl-C: stopping the nodes (recorder last)' in text
    assert text.index('[recorder] ') >= 0 and all(line.startswith('[') for line in run.lines)
    # The recording, message by message, against the source bag
    for topic in (bag_io.PRESSURE_BLOCK_TOPIC, bag_io.THRUST_BLOCK_TOPIC):
        src, rec = _block_messages(source, topic), _block_messages(record, topic)
        assert len(rec) == len(src) == 200
        for a, b in zip(src, rec, strict=True):
            ba, bb = decode_block(a), decode_block(b)
            assert (bb.sensor_id, bb.first_index, bb.stamp_ns) == (ba.sensor_id, ba.first_index, ba.stamp_ns)
            np.testing.assert_array_equal(bb.samples, ba.samples)
            assert bytes(a) == bytes(b)  # replayed as recorded: the same CDR
    with ReplayBag(record) as bag:
        assert bag.topics['/stand/pressure'].count == 1000  # 2 s at 500 Hz
        assert bag.topics['/stand/firing'].count == 1


def test_demo_replays_into_a_run_directory(tmp_path: Path) -> None:
    source = _make_bag(tmp_path / 'mini_firing', seconds=1.0)
    env = dict(os.environ, SRM_ROOT=str(tmp_path))
    # analysis and flight are left out: this test is about the launcher, replay and recorder
    demo = Launcher('demo', '--bag', str(source), '--rate', '4', '--grace', '0.5', '--no-analysis',
                    '--no-flight', env=env)
    try:
        assert demo.wait(timeout=60) == 0, demo.text
    finally:
        demo.kill()
    runs = sorted((tmp_path / 'runs').iterdir())
    assert len(runs) == 2 and runs[0].name.endswith('_mini_firing')
    # the demo ends by writing the run report beside the run and printing its path
    page = runs[1] / 'report.html'
    assert runs[1].name == f'{runs[0].name}_report' and page.is_file()
    assert f'report: {page}' in demo.lines
    assert (runs[0] / 'metadata.yaml').exists()
    assert 'rate 4 (4x)' in demo.text
    assert str(runs[0]) in demo.lines
    summary = next(ln for ln in demo.lines if ln.startswith('recorded: '))
    assert '/stand/pressure/block 100' in summary and '/stand/thrust/block 100' in summary
    chans = bag_io.read_channels(runs[0])
    np.testing.assert_array_equal(chans['p_head'].samples, bag_io.read_channels(source)['p_head'].samples)


def test_a_node_dying_stops_the_graph_non_zero(tmp_path: Path) -> None:
    source = _make_bag(tmp_path / 'source', seconds=0.2)
    run = Launcher('run', '--bag', str(source), '--no-record', '--no-analysis', '--no-flight',
                   '--', '-p', 'start_offset:=99.0', '-p', 'use_sim_time:=true')
    assert run.wait(timeout=30) == 1, run.text
    assert "parameter 'start_offset': 99 s is outside the bag" in run.text
    assert 'replay exited unexpectedly with code 2; stopping the graph' in run.text


def test_bad_launcher_arguments(tmp_path: Path) -> None:
    run = Launcher('run', '--bag', str(tmp_path / 'missing'))
    assert run.wait(timeout=20) == 2
    assert 'srm run: error: --bag:' in run.text and 'not found' in run.text
    run = Launcher('run', '--params-file', str(tmp_path / 'nope.yaml'))
    assert run.wait(timeout=20) == 2
    assert 'srm run: error: --params-file:' in run.text


# Ctrl-C lands while the launcher checks which node modules import (before any node starts).
_CTRL_C_DURING_STARTUP = """
import os, signal, sys
from srm_stand import launcher
_check = launcher._check_modules
def check(modules, notes):
    ok = _check(modules, notes)
    os.kill(os.getpid(), signal.SIGINT)
    return ok
launcher._check_modules = check
sys.exit(launcher.main(sys.argv[1:]))
"""


def test_ctrl_c_during_startup_exits_cleanly(tmp_path: Path) -> None:
    source = _make_bag(tmp_path / 'source', seconds=0.2)
    args = ['--bag', str(source), '--no-analysis', '--no-flight', '--record', str(tmp_path / 'rec')]
    proc = subprocess.run([sys.executable, '-c', _CTRL_C_DURING_STARTUP, *args],
                          capture_output=True, text=True, timeout=30, check=False)
    assert proc.returncode == 130, proc.stderr
    assert 'srm run: interrupted before any node started' in proc.stderr
    assert 'Traceback' not in proc.stderr + proc.stdout
    assert not (tmp_path / 'rec').exists()


def test_run_with_foxglove_serves_the_replayed_blocks(tmp_path: Path) -> None:
    import socket

    from _ws_client import FoxgloveClient

    with socket.socket() as probe:  # a port free right now
        probe.bind(('127.0.0.1', 0))
        port = probe.getsockname()[1]
    source = _make_bag(tmp_path / 'source', seconds=20.0)
    run = Launcher('run', '--bag', str(source), '--rate', '1', '--no-record', '--no-analysis', '--no-flight',
                   '--foxglove', '--foxglove-port', str(port))
    client = None
    try:
        run.wait_line('[foxglove', 30)
        deadline = time.monotonic() + 30
        while client is None:
            try:
                client = FoxgloveClient('127.0.0.1', port)
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        channel = client.wait_for_topics({bag_io.PRESSURE_BLOCK_TOPIC}, 30.0)[bag_io.PRESSURE_BLOCK_TOPIC]
        assert (channel['encoding'], channel['schemaEncoding']) == ('cdr', 'ros2msg')
        client.subscribe({1: channel['id']})
        frames = client.messages(5, 30.0)
    finally:
        if client is not None:
            client.close()
        run.proc.send_signal(signal.SIGINT)
        try:
            assert run.wait(timeout=40) == 0, run.text
        finally:
            run.kill()
    source_blocks = {b.first_index: b for b in
                     (decode_block(raw) for raw in _block_messages(source, bag_io.PRESSURE_BLOCK_TOPIC))}
    for _, _, payload in frames:
        got = decode_block(payload)
        np.testing.assert_array_equal(got.samples, source_blocks[got.first_index].samples)


# -- issue 9: the live graph loses nothing and never reports a wrong result as a good one ---------

ROOT = Path(__file__).resolve().parents[2]
VIOLENT = ROOT / 'bags' / 'sprm01_233K_violent'
EXTERNAL = ROOT.parent / 'shared' / 'external' / 'rosbag2'
#: the flight node's post-burnout dispersion (issue 13) takes seconds; these tests are about the graph
NO_DISPERSION = ('--', '-p', 'dispersion_samples:=0')


def _node_pids(lines: list[str]) -> list[int]:
    return [int(m.group(1)) for ln in lines if (m := re.search(r'\] started \S+ \(pid (\d+)\)', ln))]


def _flight_summaries(path: Path) -> list:
    ts = bag_io.typestore()
    reader = bag_io.open_reader(path)
    try:
        conns = [c for c in reader.connections if c.topic == '/flight/summary']
        return [ts.deserialize_cdr(raw, c.msgtype) for c, _, raw in reader.messages(connections=conns)]
    finally:
        reader.close()


def _thrust_bag(path: Path, *, pre: float) -> Path:
    """A 40 kN, 1 s burn preceded by ``pre`` s of quiet (pre = 0: the record starts burning)."""
    n_pre, n_burn, n_post = round(FS * pre), round(FS * 1.0), round(FS * 0.3)
    rng = np.random.default_rng(5)
    thrust = np.concatenate([np.zeros(n_pre), np.full(n_burn, 4e4), np.zeros(n_post)])
    thrust += rng.normal(0, 5, thrust.size)
    pressure = 5e6 * (thrust > 1e3) + 1e5 + rng.normal(0, 1e4, thrust.size)
    chans = [bag_io.Channel('p_head', 'head_end', 'pressure', 'Pa', FS, 10**9, pressure),
             bag_io.Channel('thrust', 'load_cell', 'force', 'N', FS, 10**9, thrust)]
    return bag_io.write_canonical_bag(path, chans, firing=bag_io.FiringInfo(motor='sprm01'))


def test_run_accounts_every_topic_and_keeps_run_stats(tmp_path: Path) -> None:
    source = _make_bag(tmp_path / 'source', seconds=1.0)
    record = tmp_path / 'rec'
    run = Launcher('run', '--bag', str(source), '--rate', '0', '--record', str(record), '--no-flight',
                   '--stop-when-done')
    try:
        assert run.wait(timeout=120) == 0, run.text
    finally:
        run.kill()
    assert 'start-up barrier passed' in run.text
    stats = json.loads((record / 'run_stats.json').read_text())
    assert stats['ok'] and stats['problems'] == [], stats['problems']
    rows = {r['topic']: r for r in stats['topics']}
    block = rows['/stand/pressure/block']
    assert block['published'] == block['recorded'] == 100 and block['consumed'] == {'analysis': 100}
    for topic in ('/stand/thrust/block', '/stand/pressure', '/stand/thrust', '/stand/firing', '/clock',
                  '/stand/replay/status', '/analysis/status', '/analysis/spectrum',
                  '/analysis/mean_pressure'):
        assert rows[topic]['published'] == rows[topic]['recorded'] > 0, (topic, rows[topic])
    # the table, one line per topic, is the end of the output
    assert any(ln.startswith('[srm     ] /stand/pressure/block') and ln.endswith('ok') for ln in run.lines)
    with ReplayBag(record) as bag:  # nothing recorded that was not published (no empty topics either)
        assert {t for t, i in bag.topics.items() if i.count} >= {t for t, r in rows.items() if r['published']}


def test_flight_whose_record_begins_after_ignition_is_incomplete(tmp_path: Path) -> None:
    source = _thrust_bag(tmp_path / 'late', pre=0.0)
    record = tmp_path / 'rec'
    run = Launcher('run', '--bag', str(source), '--rate', '0', '--record', str(record), '--no-analysis',
                   '--stop-when-done', *NO_DISPERSION)
    try:
        assert run.wait(timeout=120) == 1, run.text
    finally:
        run.kill()
    assert 'srm run: error: flight: flight INCOMPLETE: thrust record began after ignition' in run.text
    assert 'Traceback' not in run.text
    (summary,) = _flight_summaries(record)
    assert summary.status == 1 and 'began after ignition' in summary.status_reason
    stats = json.loads((record / 'run_stats.json').read_text())
    assert not stats['ok'] and stats['results']['flight']['status'] == 'INCOMPLETE'


def test_complete_flight_is_complete(tmp_path: Path) -> None:
    source = _thrust_bag(tmp_path / 'good', pre=0.2)
    record = tmp_path / 'rec'
    run = Launcher('run', '--bag', str(source), '--rate', '0', '--record', str(record), '--no-analysis',
                   '--stop-when-done', *NO_DISPERSION)
    try:
        assert run.wait(timeout=120) == 0, run.text
    finally:
        run.kill()
    (summary,) = _flight_summaries(record)
    assert summary.status == 0 and summary.status_reason == '' and summary.range > 0


def test_sighup_stops_the_graph_recorder_last_and_reports_the_cut_flight(tmp_path: Path) -> None:
    record = tmp_path / 'rec'
    run = Launcher('run', '--bag', str(VIOLENT), '--record', str(record))
    try:
        run.wait_line('ignition at stamp', 90)
        time.sleep(0.6)  # mid-burn, off the launch rail
        run.proc.send_signal(signal.SIGHUP)
        rc = run.wait(timeout=60)
    finally:
        run.kill()
    assert rc == 1, run.text  # not 129: stopped cleanly, but the flight was cut short
    assert 'SIGHUP: stopping the nodes (recorder last)' in run.text
    assert 'flight INCOMPLETE (the graph stopped' in run.text
    assert 'Traceback' not in run.text
    assert wait_pids_gone(_node_pids(run.lines), 5) == []
    (summary,) = _flight_summaries(record)  # the MCAP was closed: readable, with the cut flight in it
    assert summary.status == 1 and 'the graph stopped' in summary.status_reason
    assert json.loads((record / 'run_stats.json').read_text())['ok'] is False


def test_sigkill_of_the_launcher_leaves_no_orphan(tmp_path: Path) -> None:
    run = Launcher('run', '--bag', str(VIOLENT), '--record', str(tmp_path / 'rec'), '--', '-p', 'loop:=true')
    try:
        run.wait_line('start-up barrier passed', 90)
        pids = _node_pids(run.lines)
        assert len(pids) == 4 and all(pid_alive(p) for p in pids)
        os.kill(run.proc.pid, signal.SIGKILL)
        run.proc.wait()
        assert wait_pids_gone(pids, 15) == [], 'nodes outlived the launcher'
    finally:
        run.kill()


def _catches_sigint(pid: int) -> bool:
    """True once the launcher has a handler of its own for SIGINT (/proc/PID/status SigCgt).

    Only once ``sh -c`` has exec'd Python: dash itself catches SIGINT until it runs the
    ``trap``, and a SIGINT sent then is swallowed by the shell, never reaching the launcher.
    """
    try:
        # an argument of its own: the shell's one argument, the -c script, contains it too
        if b'srm_stand.cli' not in Path(f'/proc/{pid}/cmdline').read_bytes().split(b'\0'):
            return False
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('SigCgt:'):
                return bool(int(line.split()[1], 16) & (1 << (signal.SIGINT - 1)))
    except OSError:
        pass
    return False


@pytest.mark.parametrize('when', ['launcher importing', 'nodes importing'])
def test_signal_during_startup_is_honoured_without_traceback(tmp_path: Path, when: str) -> None:
    # started from a script in the background: SIGINT arrives ignored (SIG_IGN) in the launcher,
    # so the signal is honoured only if the launcher installs its own handler first thing
    cmd = (f'trap "" INT; exec {sys.executable} -m srm_stand.cli run --bag {VIOLENT} '
           f'--record {tmp_path / "rec"} -- -p loop:=true')
    proc = subprocess.Popen(['sh', '-c', cmd], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
    reader.start()
    try:
        t_end = time.monotonic() + 30
        while time.monotonic() < t_end and not _catches_sigint(proc.pid):
            time.sleep(0.002)
        assert _catches_sigint(proc.pid), 'the launcher never installed its SIGINT handler'
        if when == 'nodes importing':
            while time.monotonic() < t_end and not any('started srm_stand.replay_node' in ln for ln in lines):
                time.sleep(0.01)
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=60)
        reader.join(timeout=5)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
            wait_pids_gone(_node_pids(list(lines)), 20)  # not left in the next test's domain
    out = ''.join(lines)
    assert 'Traceback' not in out and 'KeyboardInterrupt' not in out
    assert 'Ctrl-C: stopping the nodes' in out or 'interrupted before any node started' in out, out
    assert proc.returncode in (0, 1, 130), out
    assert wait_pids_gone(_node_pids(out.splitlines()), 5) == []


def test_a_node_of_another_graph_in_the_domain_is_named_not_waited_for(tmp_path: Path) -> None:
    # what a graph still shutting down (or a second srm run) leaves in the domain: the latched
    # readiness report of its flight node, whose /flight/path the recorder here would wait for
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    rclpy.init()
    node = rclpy.create_node('other_graph')
    try:
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
        pub = node.create_publisher(String, '/_srm/ready', qos)
        pub.publish(String(data=json.dumps({'node': 'flight', 'graph': 'another', 'heard': [],
                                            'pubs': {'/flight/path': 0}, 'subs': {}})))
        source = _make_bag(tmp_path / 'source', seconds=0.5)
        run = Launcher('run', '--bag', str(source), '--record', str(tmp_path / 'rec'), '--no-analysis',
                       '--no-flight', '--rate', '0', '--stop-when-done')
        try:
            assert run.wait(timeout=90) == 0, run.text
        finally:
            run.kill()
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    domain = os.environ.get('ROS_DOMAIN_ID', '0')
    assert (f'node flight of another launcher is in ROS domain {domain}: not waited for (not in '
            'graph_wait_nodes); two graphs in one domain share every topic: name it in graph_wait_nodes if '
            'it is part of this one, else give each graph its own ROS_DOMAIN_ID') in run.text
    assert 'start-up barrier passed' in run.text


@pytest.mark.skipif(not (EXTERNAL / 'talker_mcap').is_dir(), reason='../shared/external/rosbag2 not present')
def test_a_bag_without_sample_blocks_plays_through_the_graph(tmp_path: Path) -> None:
    bag = EXTERNAL / 'talker_mcap'
    record = tmp_path / 'rec'
    run = Launcher('run', '--bag', str(bag), '--record', str(record), '--rate', '0', '--stop-when-done')
    try:
        assert run.wait(timeout=90) == 0, run.text
    finally:
        run.kill()
    assert ('analysis: talker_mcap has no /stand/pressure/block: nothing for the analysis node, '
            'not started') in run.text
    assert ('flight: talker_mcap has no /stand/thrust/block: nothing for the flight node, '
            'not started') in run.text
    assert 'Traceback' not in run.text
    with ReplayBag(bag) as src, ReplayBag(record) as rec:
        for topic, info in src.topics.items():
            if topic not in ('/rosout', '/parameter_events'):
                assert rec.topics[topic].count == info.count > 0
    stats = json.loads((record / 'run_stats.json').read_text())
    assert stats['ok'], stats['problems']


@pytest.mark.parametrize(('remap', 'message'), [
    ('/stand/pressure/block:=/clock',
     'srm run: error: remap /stand/pressure/block:=/clock: /clock is already a '
     'topic of type rosgraph_msgs/msg/Clock, /stand/pressure/block is srm_interfaces/msg/SampleBlock'),
    ('/stand/pressure/block:=/stand/thrust/block',
     'srm run: error: remap onto /stand/thrust/block: '
     '/stand/pressure/block, /stand/thrust/block would be merged into one topic'),
    ('/stand/pressure:=/stand/thrust',
     'srm run: error: remap /stand/pressure:=/stand/thrust: /stand/thrust is '
     'already a topic of type geometry_msgs/msg/WrenchStamped'),
])
def test_bad_remap_is_one_line_before_anything_starts(tmp_path: Path, remap: str, message: str) -> None:
    run = Launcher('run', '--bag', str(VIOLENT), '--record', str(tmp_path / 'rec'), '--', '-r', remap)
    assert run.wait(timeout=30) == 2
    assert message in run.text and len(run.lines) == 1, run.text
    assert not (tmp_path / 'rec').exists()


def test_remap_of_a_topic_not_in_the_bag_is_a_warning(tmp_path: Path) -> None:
    source = _make_bag(tmp_path / 'source', seconds=0.2)
    run = Launcher('run', '--bag', str(source), '--no-record', '--no-analysis', '--no-flight', '--rate', '0',
                   '--stop-when-done', '--', '-r', '/not/there:=/x')
    assert run.wait(timeout=60) == 0, run.text
    assert '] warning: remap /not/there:=/x: no topic /not/there in the bag or the graph' in run.text


def test_srm_play_remap_onto_clock_is_one_line(tmp_path: Path) -> None:
    source = _make_bag(tmp_path / 'source', seconds=0.2)
    proc = subprocess.run([sys.executable, '-m', 'srm_stand.cli', 'play', str(source), '--ros-args', '-r',
                           '/stand/pressure/block:=/clock'],
                          capture_output=True, text=True, timeout=30, check=False)
    assert proc.returncode == 2
    assert proc.stderr.strip() == ('replay_node: error: /clock [rosgraph_msgs/msg/Clock]: would be published '
                                   'on /clock, which already carries another message type (check the remaps)')


def test_barrier_timeout_names_what_is_missing(tmp_path: Path) -> None:
    source = _make_bag(tmp_path / 'source', seconds=0.2)
    run = Launcher('run', '--bag', str(source), '--no-record', '--no-analysis', '--no-flight',
                   '--wait-for', '/stand/pressure=1', '--', '-p', 'graph_timeout:=2.0')
    assert run.wait(timeout=60) == 1, run.text
    assert ('replay stopped: ReplayError: start-up barrier: not ready after 2 s: '
            'replay_node: /stand/pressure matched 0 of 1 subscribers (1 extra)') in run.text


def test_soak_under_load_same_result_nothing_lost(tmp_path: Path) -> None:
    """A short version of bench/soak.py: 2 runs at rate 0 while two busy loops load both cores."""
    busy = [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(2)]
    runs = []
    try:
        for i in range(2):
            record = tmp_path / f'rec{i}'
            run = Launcher('run', '--bag', str(VIOLENT), '--rate', '0', '--record', str(record),
                           '--stop-when-done', *NO_DISPERSION)
            try:
                assert run.wait(timeout=240) == 0, run.text
            finally:
                run.kill()
            runs.append(json.loads((record / 'run_stats.json').read_text()))
    finally:
        for p in busy:
            p.kill()
            p.wait()
    ranges = [r['results']['flight']['range'] for r in runs]
    assert ranges[0] == ranges[1] > 20000.0 and all(r['ok'] for r in runs)
    from srm_flight.cli import fly  # the offline answer on the same bag (the demo's 45 deg)

    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        offline = fly(str(VIOLENT), 45.0).summary.range
    assert ranges[0] == pytest.approx(offline, rel=1e-6)
    timed = ('/clock', '/stand/replay/status', '/diagnostics', '/flight/path')
    counts = [{t['topic']: t['recorded'] for t in r['topics'] if t['topic'] not in timed} for r in runs]
    assert counts[0] == counts[1]
    assert all(t['published'] == t['recorded'] for r in runs for t in r['topics']
               if t['published'] is not None)


def test_replay_remap_parameter_of_a_topic_not_in_the_bag_is_a_warning(tmp_path: Path) -> None:
    source = _make_bag(tmp_path / 'source', seconds=0.2)
    proc = subprocess.run([sys.executable, '-m', 'srm_stand.cli', 'play', str(source), '--rate', '0',
                           '--ros-args', '-p', "remap:=['/not/there:=/x']"],
                          capture_output=True, text=True, timeout=60, check=False)
    assert proc.returncode == 0, proc.stderr
    assert "parameter 'remap': /not/there is not a topic of" in proc.stderr + proc.stdout
