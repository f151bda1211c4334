"""Canonical bag read/write without ROS (srm_stand.bag_io)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from srm_stand import bag_io
from srm_stand.errors import BagError

EXTERNAL = Path(__file__).resolve().parents[3] / 'shared' / 'external' / 'rosbag2'
needs_shared = pytest.mark.skipif(
    not EXTERNAL.is_dir(), reason=f'{EXTERNAL} absent (real rosbag2 bags are in ../shared, not in a clone)')


def _channel(n: int = 1000, *, sensor: str = 'p_head', quantity: str = 'pressure',
             unit: str = 'Pa', fs: float = 20_000.0, seed: int = 0) -> bag_io.Channel:
    rng = np.random.default_rng(seed)
    return bag_io.Channel(sensor_id=sensor, frame_id='head_end', quantity=quantity, unit=unit,
                          sample_rate=fs, t0_ns=1_700_000_000_000_000_000,
                          samples=1e7 + rng.normal(0.0, 1e4, n))


def test_round_trip_preserves_samples_and_info(tmp_path: Path) -> None:
    p = _channel(1234)
    f = _channel(1234, sensor='thrust', quantity='force', unit='N', seed=1)
    info = bag_io.FiringInfo(motor='sprm01', propellant='dbp01', grain_temperature=233.0,
                             scenario='unit-test')
    bag_io.write_canonical_bag(tmp_path / 'bag', [p, f], firing=info)
    channels = bag_io.read_channels(tmp_path / 'bag')
    assert set(channels) == {'p_head', 'thrust'}
    np.testing.assert_array_equal(channels['p_head'].samples, p.samples)
    np.testing.assert_array_equal(channels['thrust'].samples, f.samples)
    assert channels['thrust'].unit == 'N'
    assert channels['p_head'].t0_ns == p.t0_ns
    assert channels['p_head'].gaps == []
    assert bag_io.read_firing_info(tmp_path / 'bag') == info


def test_blocks_are_10ms_and_stamped_at_first_sample(tmp_path: Path) -> None:
    p = _channel(1000)
    blocks = list(bag_io.split_blocks(p, 200))
    assert [b.first_index for b in blocks] == [0, 200, 400, 600, 800]
    assert blocks[1].stamp_ns - blocks[0].stamp_ns == 10_000_000
    assert blocks[0].available_ns == p.t0_ns + 10_000_000


def test_sqlite3_storage_reads_back(tmp_path: Path) -> None:
    p = _channel(500)
    bag_io.write_canonical_bag(tmp_path / 'db', [p], storage='sqlite3')
    assert any(x.suffix == '.db3' for x in (tmp_path / 'db').iterdir())
    np.testing.assert_array_equal(bag_io.read_channels(tmp_path / 'db')['p_head'].samples, p.samples)


def test_written_mcap_decodes_with_mcap_ros2(tmp_path: Path) -> None:
    bag_io.write_canonical_bag(tmp_path / 'bag', [_channel(400)])
    (mcap_file,) = (tmp_path / 'bag').glob('*.mcap')
    with mcap_file.open('rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        decoded = [m for _, _, _, m in reader.iter_decoded_messages()]
    assert len(decoded) == 2
    assert list(decoded[0].samples[:3]) == pytest.approx(list(_channel(400).samples[:3]))


def test_gap_and_duplicate_blocks_are_resolved(tmp_path: Path) -> None:
    p = _channel(1000)
    blocks = list(bag_io.split_blocks(p, 100))
    kept = blocks[:3] + blocks[2:3] + blocks[5:]  # a duplicate, then 200 samples missing
    reader_blocks = sorted(kept, key=lambda b: b.first_index)
    channel = bag_io._concatenate(tmp_path, list(reader_blocks))
    assert channel.gaps == [(300, 200)]
    assert len(channel.samples) == 1000
    assert np.isnan(channel.samples[300:500]).all()
    np.testing.assert_array_equal(channel.samples[500:], p.samples[500:])


def test_rate_change_mid_record_is_an_error(tmp_path: Path) -> None:
    a = list(bag_io.split_blocks(_channel(200), 100))
    b = list(bag_io.split_blocks(_channel(200, fs=10_000.0), 100))
    bad = [a[0], dataclasses.replace(b[1], first_index=100)]
    expected = r"sensor 'p_head' changes from 20000 Hz Pa to 10000 Hz Pa at sample 100"
    with pytest.raises(BagError, match=expected):
        bag_io._concatenate(tmp_path / 'x', bad)


@needs_shared
def test_real_rosbag2_bags_open() -> None:
    for name in ('talker_mcap', 'talker_sqlite3'):
        reader = bag_io.open_reader(EXTERNAL / name)
        try:
            assert {c.topic for c in reader.connections} >= {'/topic', '/rosout'}
        finally:
            reader.close()


@needs_shared
def test_bag_without_blocks_is_a_clear_error() -> None:
    expected = r'talker_mcap: no srm_interfaces/msg/SampleBlock on /stand/pressure/block'
    with pytest.raises(BagError, match=expected):
        bag_io.read_channels(EXTERNAL / 'talker_mcap')


def test_missing_and_corrupt_bags(tmp_path: Path) -> None:
    with pytest.raises(BagError, match=r'nope: bag not found'):
        bag_io.read_channels(tmp_path / 'nope')
    bad = tmp_path / 'bad'
    bad.mkdir()
    (bad / 'metadata.yaml').write_text('rosbag2_bagfile_information: [oops')
    with pytest.raises(BagError, match=r'bad: cannot open bag'):
        bag_io.read_channels(bad)
    (bad / 'metadata.yaml').write_text('rosbag2_bagfile_information:\n  version: [9\n  foo: : :\n')
    with pytest.raises(BagError, match=r'bad: cannot open bag \(ReaderError: Could not load YAML') as err:
        bag_io.read_channels(bad)
    assert '\n' not in str(err.value)  # the YAML parser's multi-line report is cut to its first line


def test_existing_output_is_refused(tmp_path: Path) -> None:
    with pytest.raises(BagError, match=r'output bag already exists'):
        bag_io.write_canonical_bag(tmp_path, [_channel(10)])
    with pytest.raises(BagError, match=r'no channel to write'):
        bag_io.write_canonical_bag(tmp_path / 'empty', [])


def test_typestore_knows_every_interface() -> None:
    store = bag_io.typestore()
    for name in bag_io.interface_definitions():
        assert name in store.types


@needs_shared
@pytest.mark.parametrize('name', ['talker_mcap', 'talker_sqlite3'])
def test_iter_raw_reads_real_rosbag2_bags(name: str) -> None:
    # rosbags' Reader.messages() yields nothing for these (QoS text mismatch): iter_raw must.
    reader = bag_io.open_reader(EXTERNAL / name)
    try:
        got = [(c.topic, t) for c, t, _ in bag_io.iter_raw(reader, ['/topic'])]
        store = bag_io.typestore()
        texts = [store.deserialize_cdr(raw, 'std_msgs/msg/String').data
                 for _, _, raw in bag_io.iter_raw(reader, ['/topic'])]
    finally:
        reader.close()
    assert len(got) == 10
    assert [t for _, t in got] == sorted(t for _, t in got)
    assert all(text == f'Hello, world! {k}' for k, text in enumerate(texts))


def test_message_class_imports_generated_types() -> None:
    from sensor_msgs.msg import FluidPressure

    from srm_interfaces.msg import SampleBlock

    assert bag_io.message_class('sensor_msgs/msg/FluidPressure') is FluidPressure
    assert bag_io.message_class('srm_interfaces/SampleBlock') is SampleBlock  # old rosbag2 names
    with pytest.raises(ImportError):
        bag_io.message_class('no_such_pkg/msg/Thing')


def test_written_mcap_has_crcs_and_bounded_chunks(tmp_path: Path) -> None:
    from mcap.records import Chunk, DataEnd
    from mcap.stream_reader import StreamReader

    bag_io.write_canonical_bag(tmp_path / 'bag', [_channel(20_000 * 2)], chunk_duration=0.25)
    (mcap_file,) = (tmp_path / 'bag').glob('*.mcap')
    with mcap_file.open('rb') as f:
        records = list(StreamReader(f, emit_chunks=True).records)
    chunks = [r for r in records if isinstance(r, Chunk)]
    assert len(chunks) >= 8       # 2 s of record time in chunks of at most 0.25 s
    assert all(c.uncompressed_crc != 0 for c in chunks)
    assert all(c.message_end_time - c.message_start_time < 250_000_000 for c in chunks)
    (end,) = [r for r in records if isinstance(r, DataEnd)]
    assert end.data_section_crc != 0


def test_damaged_chunk_is_a_damaged_bag_error_or_a_listed_gap(tmp_path: Path) -> None:
    from srm_stand.errors import DamagedBagError

    p = _channel(20_000)
    bag_io.write_canonical_bag(tmp_path / 'bag', [p])
    (f,) = (tmp_path / 'bag').glob('*.mcap')
    data = bytearray(f.read_bytes())
    data[len(data) // 2:len(data) // 2 + 64] = bytes(64)
    f.write_bytes(bytes(data))
    expected = (r'bag: damaged data at record time 0\.\d{3}-0\.\d{3} s, bytes \d+-\d+ of bag\.mcap '
                r'\(chunk CRC mismatch\); .srm verify .*srm record --recover')
    with pytest.raises(DamagedBagError, match=expected):
        bag_io.read_channels(tmp_path / 'bag')
    damaged: list = []
    ch = bag_io.read_channels(tmp_path / 'bag', damaged=damaged)['p_head']
    assert len(damaged) == 1 and len(ch.gaps) == 1
    index, missing = ch.gaps[0]
    np.testing.assert_array_equal(ch.samples[:index], p.samples[:index])
    assert np.isnan(ch.samples[index:index + missing]).all()
    np.testing.assert_array_equal(ch.samples[index + missing:], p.samples[index + missing:len(ch.samples)])


def test_info_says_not_verified(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    bag_io.write_canonical_bag(tmp_path / 'bag', [_channel(100)])
    assert bag_io.info_main([str(tmp_path / 'bag')]) == 0
    assert "integrity: not verified" in capsys.readouterr().out
