"""The plain MCAP writer: rosbag2 layout, both readers, splits, compression, crash recovery."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from _recording_check import read_mcap_files, read_rosbags
from mcap.reader import make_reader
from rosbags.interfaces import QosDurability
from rosbags.rosbag2 import Reader

from srm_stand import bag_io
from srm_stand.errors import RecorderError
from srm_stand.recorder import BagRecorder, message_definition, qos_profile, recover_bag, type_hash

TS = bag_io.typestore()
SB = 'srm_interfaces/msg/SampleBlock'
FP = 'sensor_msgs/msg/FluidPressure'
WS = 'geometry_msgs/msg/WrenchStamped'
FI = 'srm_interfaces/msg/FiringInfo'


def _block(i: int, n: int = 200) -> bytes:
    block = bag_io.Block(stamp_ns=i * 10_000_000, sensor_id='p_head', frame_id='head_end',
                         quantity='pressure', unit='Pa', sample_rate=20_000.0, first_index=i * n,
                         samples=np.arange(n, dtype=np.float64) + 1000.0 * i)
    return bytes(TS.serialize_cdr(bag_io.block_to_msg(block), SB))


def _stamp(ns: int):
    sec, nsec = divmod(ns, 1_000_000_000)
    return TS.types['std_msgs/msg/Header'](
        stamp=TS.types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec), frame_id='stand')


def _pressure(i: int) -> bytes:
    msg = TS.types[FP](header=_stamp(i), fluid_pressure=1e6 + i, variance=0.0)
    return bytes(TS.serialize_cdr(msg, FP))


def _wrench(i: int) -> bytes:
    v = TS.types['geometry_msgs/msg/Vector3']
    msg = TS.types[WS](header=_stamp(i), wrench=TS.types['geometry_msgs/msg/Wrench'](
        force=v(x=100.0 + i, y=0.0, z=0.0), torque=v(x=0.0, y=0.0, z=0.0)))
    return bytes(TS.serialize_cdr(msg, WS))


def _firing() -> bytes:
    return bytes(TS.serialize_cdr(bag_io._firing_msg(bag_io.FiringInfo(
        motor='sprm01', propellant='dbp01', grain_temperature=288.0, scenario='nominal'), 0), FI))


def _record_all(path: Path, n: int = 60, **kwargs) -> BagRecorder:
    t0 = 1_700_000_000_000_000_000
    with BagRecorder(path, **kwargs) as rec:
        fi = rec.add_topic('/stand/firing', FI, offered_qos_profiles=[
            qos_profile(durability='transient_local', history='keep_last', depth=1)])
        sb = rec.add_topic('/stand/pressure/block', SB, offered_qos_profiles=[qos_profile()])
        fp = rec.add_topic('/stand/pressure', FP,
                           offered_qos_profiles=[qos_profile(reliability='best_effort')])
        ws = rec.add_topic('/stand/thrust', WS)
        rec.write(fi, t0, _firing())
        for i in range(n):
            t = t0 + (i + 1) * 10_000_000
            rec.write(sb, t, _block(i))
            rec.write(fp, t + 1, _pressure(i))
            rec.write(ws, t + 2, _wrench(i))
    return rec


def _check_messages(messages, n: int) -> None:
    by_topic: dict[str, list] = {}
    for topic, _, msg in messages:
        by_topic.setdefault(topic, []).append(msg)
    assert {k: len(v) for k, v in by_topic.items()} == {
        '/stand/firing': 1, '/stand/pressure/block': n, '/stand/pressure': n, '/stand/thrust': n}
    assert by_topic['/stand/firing'][0].motor == 'sprm01'
    assert by_topic['/stand/firing'][0].grain_temperature == 288.0
    for i, msg in enumerate(by_topic['/stand/pressure/block']):
        assert msg.sensor_id == 'p_head' and msg.first_index == i * 200
        np.testing.assert_array_equal(np.asarray(msg.samples), np.arange(200) + 1000.0 * i)
    for i, msg in enumerate(by_topic['/stand/pressure']):
        assert msg.fluid_pressure == 1e6 + i
    for i, msg in enumerate(by_topic['/stand/thrust']):
        assert msg.wrench.force.x == 100.0 + i


def test_round_trip_with_rosbags_and_mcap(tmp_path):
    bag = tmp_path / 'run'
    _record_all(bag)
    _check_messages(read_rosbags(bag), 60)
    messages, summaries = read_mcap_files(bag)
    _check_messages(messages, 60)
    # log times are kept exactly and come out in order
    times = [t for _, t, _ in read_rosbags(bag)]
    assert times == sorted(times) and times[0] == 1_700_000_000_000_000_000
    assert summaries[0].statistics.message_count == 181
    # the canonical-bag reader understands a recording
    channels = bag_io.read_channels(bag)
    assert len(channels['p_head'].samples) == 60 * 200
    assert bag_io.read_firing_info(bag).motor == 'sprm01'


def test_metadata_yaml_is_rosbag2_v9(tmp_path):
    bag = tmp_path / 'run'
    _record_all(bag, n=10)
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['relative_file_paths'] == ['run_0.mcap']
    assert info['message_count'] == 31
    assert info['starting_time']['nanoseconds_since_epoch'] == 1_700_000_000_000_000_000
    assert info['duration']['nanoseconds'] == 10 * 10_000_000 + 2
    counts = {t['topic_metadata']['name']: t['message_count'] for t in info['topics_with_message_count']}
    assert counts == {'/stand/firing': 1, '/stand/pressure/block': 10, '/stand/pressure': 10,
                      '/stand/thrust': 10}
    meta = {t['topic_metadata']['name']: t['topic_metadata'] for t in info['topics_with_message_count']}
    assert meta['/stand/pressure/block']['type'] == SB
    assert meta['/stand/pressure/block']['serialization_format'] == 'cdr'
    assert meta['/stand/thrust']['type_description_hash'] == TS.hash_rihs01(WS)
    assert info['files'][0]['message_count'] == 31
    with Reader(bag) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert conns['/stand/firing'].ext.offered_qos_profiles[0].durability == QosDurability.TRANSIENT_LOCAL
        assert reader.message_count == 31


def test_schemas_channels_and_rosbag2_record(tmp_path):
    bag = tmp_path / 'run'
    _record_all(bag, n=3)
    with (bag / 'run_0.mcap').open('rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        schemas = {s.name: s.data.decode() for s in summary.schemas.values()}
        channels = {c.topic: c for c in summary.channels.values()}
        record = next(m for m in reader.iter_metadata() if m.name == 'rosbag2')
    ws = schemas[WS]
    # top-level text first (with its comments), then each nested type once, rosbag2 style
    assert ws.startswith('# A wrench with reference coordinate frame and timestamp')
    for dep in ('std_msgs/msg/Header', 'builtin_interfaces/msg/Time', 'geometry_msgs/msg/Wrench',
                'geometry_msgs/msg/Vector3'):
        assert ws.count('=' * 80 + f'\nMSG: {dep}\n') == 1
    assert schemas[SB].startswith(bag_io.interface_definitions()[SB])
    assert 'MSG: std_msgs/msg/Header' in schemas[SB]
    assert yaml.safe_load(channels['/stand/firing'].metadata['offered_qos_profiles'])[0]['durability'] \
        == 'transient_local'
    assert channels['/stand/pressure/block'].metadata['topic_type_hash'] == TS.hash_rihs01(SB)
    serialized = yaml.safe_load(record.metadata['serialized_metadata'])
    assert serialized['version'] == 9 and serialized['storage_identifier'] == 'mcap'
    assert serialized['message_count'] == 10


def test_zstd_chunks(tmp_path):
    bag = tmp_path / 'z'
    _record_all(bag, n=200, compression='zstd', chunk_size=64 * 1024)
    with (bag / 'z_0.mcap').open('rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) > 3 and {c.compression for c in chunks} == {'zstd'}
    assert sum(c.compressed_size for c in chunks) < sum(c.uncompressed_size for c in chunks)
    _check_messages(read_rosbags(bag), 200)
    _check_messages(read_mcap_files(bag)[0], 200)


def test_chunk_indexes_are_kept_as_bytes_and_the_summary_is_whole(tmp_path):
    """A long recording's memory stays flat: the writer keeps each chunk index as its record's
    bytes (was a 1.3 kB object per chunk), and the summary still indexes every chunk."""
    import tracemalloc

    from srm_stand.integrity import verify_bag

    bag = tmp_path / 'c'
    rec = BagRecorder(bag, chunk_size=4096, flush_interval=60.0)
    sb = rec.add_topic('/stand/pressure/block', SB)
    fp = rec.add_topic('/stand/pressure', FP)
    data, small = _block(0), _pressure(0)
    t0 = 1_700_000_000_000_000_000
    for i in range(200):  # warm-up: the writer's own first allocations
        rec.write(sb, t0 + i, data)
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    n = 3000
    for i in range(200, 200 + n):
        rec.write(sb, t0 + 10 * i, data)
        rec.write(fp, t0 + 10 * i + 1, small)
    grown = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    rec.close()
    with (bag / 'c_0.mcap').open('rb') as f:
        summary = make_reader(f).get_summary()
    chunks = summary.chunk_indexes
    assert summary.statistics.chunk_count == len(chunks) > 1000  # 4 kB chunks of 1.7 kB blocks
    assert grown / len(chunks) < 300, f'{grown / len(chunks):.0f} B per chunk'
    assert all(set(c.message_index_offsets) <= {1, 2} for c in chunks)
    offsets = [c.chunk_start_offset for c in chunks]
    assert offsets == sorted(offsets) and len(set(offsets)) == len(offsets)
    assert verify_bag(bag).ok
    assert sum(1 for _ in read_rosbags(bag)) == 200 + 2 * n


def test_a_writer_without_the_chunk_index_list_is_refused():
    from srm_stand.recorder import _compact_chunk_indexes

    match = r'^mcap \S+: the writer has no empty chunk-index list to replace$'
    with pytest.raises(RecorderError, match=match):
        _compact_chunk_indexes(object())


def test_split_by_size(tmp_path):
    bag = tmp_path / 's'
    _record_all(bag, n=300, chunk_size=16 * 1024, split_size=100 * 1024)
    files = sorted(p.name for p in bag.glob('*.mcap'))
    assert len(files) >= 4
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['relative_file_paths'] == [f's_{k}.mcap' for k in range(len(files))]
    assert sum(f['message_count'] for f in info['files']) == info['message_count'] == 901
    for k in range(len(files) - 1):
        assert (bag / f's_{k}.mcap').stat().st_size < 100 * 1024 + 20 * 1024
    _check_messages(read_rosbags(bag), 300)
    messages, summaries = read_mcap_files(bag)
    _check_messages(messages, 300)
    # every file carries every channel, as rosbag2 writes them
    assert all(len(s.channels) == 4 for s in summaries)


def test_split_by_duration(tmp_path):
    bag = tmp_path / 'd'
    _record_all(bag, n=100, split_duration=0.25)   # 1 s of log time
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert len(info['files']) == 5
    for f in info['files']:
        assert f['duration']['nanoseconds'] < 250_000_000
    _check_messages(read_rosbags(bag), 100)
    _check_messages(read_mcap_files(bag)[0], 100)


def test_time_based_flush_puts_chunks_on_disk(tmp_path):
    rec = BagRecorder(tmp_path / 'f', flush_interval=0.05)
    tid = rec.add_topic('/stand/pressure', FP)
    rec.write(tid, 1, _pressure(0))
    size0 = (tmp_path / 'f' / 'f_0.mcap').stat().st_size
    time.sleep(0.1)
    rec.poll()
    assert (tmp_path / 'f' / 'f_0.mcap').stat().st_size > size0 + 50   # a chunk was written
    rec.close()
    assert len(read_rosbags(tmp_path / 'f')) == 1


_KILL_SCRIPT = textwrap.dedent('''
    import sys, time
    sys.path.insert(0, {testdir!r})
    from test_recorder import _block, _firing, FI, SB
    from srm_stand.recorder import BagRecorder, qos_profile
    rec = BagRecorder({bag!r}, chunk_size=8 * 1024, compression={compression!r}, flush_interval=60.0,
                      split_size={split})
    fi = rec.add_topic('/stand/firing', FI, offered_qos_profiles=[qos_profile(durability='transient_local')])
    sb = rec.add_topic('/stand/pressure/block', SB)
    rec.write(fi, 1, _firing())
    for i in range(500):
        rec.write(sb, 10 + i, _block(i))
    rec.flush()
    print('flushed', rec.message_count, flush=True)
    for i in range(500, 503):
        rec.write(sb, 10 + i, _block(i))        # stays in the pending chunk: lost on kill -9
    print('ready', flush=True)
    time.sleep(60)
''')


@pytest.mark.parametrize(('compression', 'split'), [('none', 0), ('zstd', 0), ('none', 200_000)])
def test_kill_9_then_recover(tmp_path, compression, split):
    bag = tmp_path / 'k'
    script = _KILL_SCRIPT.format(testdir=str(Path(__file__).parent), bag=str(bag),
                                 compression=compression, split=split)
    proc = subprocess.Popen([sys.executable, '-c', script], stdout=subprocess.PIPE, text=True)
    try:
        flushed = int(proc.stdout.readline().split()[1])
        assert proc.stdout.readline().strip() == 'ready'
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stdout.close()
    assert flushed == 501
    # a killed file has no summary/footer: rosbags refuses it as it is
    with pytest.raises(Exception, match=r'(?i)magic|footer|truncat'):
        read_rosbags(bag)
    report = recover_bag(bag)
    assert report.repaired and report.message_count == 501
    messages = read_rosbags(bag)
    assert len(messages) == 501
    assert [m.first_index for t, _, m in messages if t == '/stand/pressure/block'] == \
        [i * 200 for i in range(500)]
    assert len(read_mcap_files(bag)[0]) == 501
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == 501
    # recovering again finds everything intact and changes nothing
    again = recover_bag(bag)
    assert not again.repaired and again.message_count == 501


def test_recover_file_killed_before_first_chunk(tmp_path):
    rec = BagRecorder(tmp_path / 'e', flush_interval=60.0)
    rec.add_topic('/stand/pressure', FP)
    rec.write(0, 5, _pressure(0))        # pending only; simulate a kill: drop the object
    rec._sink.close()
    report = recover_bag(tmp_path / 'e')
    assert report.message_count == 0
    with Reader(tmp_path / 'e') as reader:
        assert [c.topic for c in reader.connections] == ['/stand/pressure']
        assert list(reader.messages()) == []


def test_recover_refuses_a_recording_in_progress(tmp_path):
    rec = BagRecorder(tmp_path / 'live')
    tid = rec.add_topic('/stand/pressure', FP)
    rec.write(tid, 1, _pressure(0))
    with pytest.raises(RecorderError, match=r'live_0.mcap: still being recorded \(stop the recorder first\)'):
        recover_bag(tmp_path / 'live')
    rec.close()
    assert recover_bag(tmp_path / 'live').intact == ['live_0.mcap']


@pytest.mark.skipif(not Path('/dev/full').exists(), reason='needs /dev/full')
def test_disk_full_is_a_one_line_error(tmp_path):
    rec = BagRecorder(tmp_path / 'full', chunk_size=4096)
    tid = rec.add_topic('/stand/pressure/block', SB)
    full = os.open('/dev/full', os.O_WRONLY)
    os.dup2(full, rec._sink._fd)            # the real ENOSPC of a full disk
    os.close(full)
    with pytest.raises(RecorderError, match=r'full_0.mcap: write failed \(No space left on device\)'):
        for i in range(10):
            rec.write(tid, i, _block(i))
    rec._sink.close()


def test_message_definition_and_hash():
    text = message_definition('geometry_msgs/WrenchStamped')
    assert text.count('MSG: geometry_msgs/msg/Vector3') == 1
    assert type_hash(SB) == TS.hash_rihs01(SB)
    with pytest.raises(RecorderError, match=r'nosuch_msgs/msg/Thing: no message definition found'):
        message_definition('nosuch_msgs/msg/Thing')


@pytest.mark.parametrize('msgtype', [
    'diagnostic_msgs/msg/DiagnosticArray', 'rcl_interfaces/msg/Log', 'rcl_interfaces/msg/ParameterEvent',
    'rosgraph_msgs/msg/Clock', 'srm_interfaces/msg/ReplayStatus', 'sensor_msgs/msg/Image',
    'geometry_msgs/msg/PoseWithCovarianceStamped', 'std_msgs/msg/String'])
def test_definitions_parse_in_both_toolchains(msgtype):
    from mcap_ros2._dynamic import generate_dynamic
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    text = message_definition(msgtype)
    assert msgtype in generate_dynamic(msgtype, text)          # mcap-ros2 builds a decoder
    store = get_typestore(Stores.EMPTY)                         # rosbags from the text alone
    types: dict = {}
    name = msgtype
    for block in text.split('=' * 80 + '\n'):
        body = block
        if block.startswith('MSG: '):
            name, body = block[5:].split('\n', 1)
        types.update(get_types_from_msg(body, name))
    store.register(types)
    assert store.hash_rihs01(msgtype) == TS.hash_rihs01(msgtype) == type_hash(msgtype)


def test_writer_errors(tmp_path):
    (tmp_path / 'exists').mkdir()
    with pytest.raises(RecorderError, match=r'exists: output bag already exists'):
        BagRecorder(tmp_path / 'exists')
    with pytest.raises(RecorderError, match=r"compression must be 'none' or 'zstd', got 'lz5'"):
        BagRecorder(tmp_path / 'a', compression='lz5')
    with pytest.raises(RecorderError, match=r'chunk_size must be >= 1024 bytes, got 10'):
        BagRecorder(tmp_path / 'a', chunk_size=10)
    with pytest.raises(RecorderError, match=r'split_size must be >= 0 bytes, got -1'):
        BagRecorder(tmp_path / 'a', split_size=-1)
    with pytest.raises(RecorderError, match=r'split_duration must be >= 0 s, got -1'):
        BagRecorder(tmp_path / 'a', split_duration=-1)
    with pytest.raises(RecorderError, match=r'flush_interval must be > 0 s, got 0'):
        BagRecorder(tmp_path / 'a', flush_interval=0)
    (tmp_path / 'file').write_text('x')
    with pytest.raises(RecorderError, match=r'cannot create bag directory'):
        BagRecorder(tmp_path / 'file' / 'bag')
    rec = BagRecorder(tmp_path / 'b')
    rec.add_topic('/x', FP)
    assert rec.add_topic('/x', FP) == 0
    with pytest.raises(RecorderError, match=r'/x: already recorded as sensor_msgs/msg/FluidPressure'):
        rec.add_topic('/x', WS)
    rec.close()
    with pytest.raises(RecorderError, match=r'b: recording already closed'):
        rec.add_topic('/y', FP)
    with pytest.raises(RecorderError, match=r'nobag: not a bag directory'):
        recover_bag(tmp_path / 'nobag')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(RecorderError, match=r'empty: no \.mcap file to recover'):
        recover_bag(tmp_path / 'empty')
