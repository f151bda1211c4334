"""Bag integrity (srm_stand.integrity): a generated fault-injection set.

For each bag kind (a shipped bag, recorder-written zstd and uncompressed, imported, and a
real rosbag2 SQLite3 bag) the same damage is applied at 20+ random offsets: zeroed bytes,
random bytes, a cut, a duplicated range, a deleted metadata.yaml. Each case checks:

* ``verify_bag`` flags every damaged bag and no intact one;
* the reader ``srm analyze`` uses (``bag_io.iter_blocks``) either refuses with a BagError
  or returns exactly the blocks of the intact bag (never data from damaged bytes);
* so do ``srm fly``'s thrust loader, ``srm import``'s bag reader and ``srm play``'s
  ReplayBag; with ``--skip-damaged`` they return only intact samples (gaps where the
  damage was) and list the damaged spans;
* ``recover_bag`` keeps every intact message (independently located with the ``mcap``
  library and a record walk written here), adds none that was not recorded, keeps the
  original as ``.orig`` and leaves a bag that verifies.

The damaged bags are generated in tmp_path from seeded random offsets; nothing is shipped.
"""

from __future__ import annotations

import os
import shutil
import sqlite3
import struct
import subprocess
import sys
import zlib
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader

from srm_stand import bag_io
from srm_stand.errors import BagError, DamagedBagError, RecorderError
from srm_stand.integrity import verify_bag
from srm_stand.recorder import BagRecorder, recover_bag

REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / 'bags' / 'sprm01_233K_violent'
EXTERNAL = REPO.parent / 'shared' / 'external' / 'rosbag2'
needs_shared = pytest.mark.skipif(not EXTERNAL.is_dir(),
                                  reason=f'{EXTERNAL} absent (../shared is not next to the repository)')
OFFSETS = 20
KINDS = ('zero', 'random', 'cut', 'duplicate')
SB = 'srm_interfaces/msg/SampleBlock'


# --------------------------------------------------------------------------- bag kinds

def _recorder_bag(path: Path, compression: str) -> Path:
    """1.5 s of 20 kHz pressure + thrust blocks written by the recorder's writer."""
    rng = np.random.default_rng(3)
    ts = bag_io.typestore()
    with BagRecorder(path, compression=compression, chunk_size=64 * 1024) as rec:
        ids = {t: rec.add_topic(t, SB) for t in (bag_io.PRESSURE_BLOCK_TOPIC, bag_io.THRUST_BLOCK_TOPIC)}
        for k in range(150):
            for topic, sensor, qty, unit, level in (
                    (bag_io.PRESSURE_BLOCK_TOPIC, 'p_head', 'pressure', 'Pa', 7e6),
                    (bag_io.THRUST_BLOCK_TOPIC, 'thrust', 'force', 'N', 2e4)):
                block = bag_io.Block(stamp_ns=1_000_000_000 + k * 10_000_000, sensor_id=sensor, frame_id='',
                                     quantity=qty, unit=unit, sample_rate=20_000.0, first_index=200 * k,
                                     samples=level * (1 + 0.05 * rng.standard_normal(200)))
                rec.write(ids[topic], block.available_ns, ts.serialize_cdr(bag_io.block_to_msg(block), SB))
    return path


def _imported_bag(path: Path, tmp: Path) -> Path:
    from srm_stand.daq_import import import_source

    t = np.arange(12_000) / 10_000.0
    p = 5.0 + 0.3 * np.sin(2 * np.pi * 260 * t)
    csv = tmp / 'lab.csv'
    csv.write_text('t,p_head [MPa]\n' + ''.join(f'{a:.6f},{b:.6f}\n' for a, b in zip(t, p, strict=True)))
    return import_source(csv, path)


@pytest.fixture(scope='module')
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp('kinds')
    out = {'shipped': root / 'shipped'}
    shutil.copytree(SHIPPED, out['shipped'])
    out['recorder_zstd'] = _recorder_bag(root / 'rz', 'zstd')
    out['recorder_none'] = _recorder_bag(root / 'rn', 'none')
    out['imported'] = _imported_bag(root / 'imp', root)
    return out


def _mcap(bag: Path) -> Path:
    (f,) = sorted(bag.glob('*.mcap'))
    return f


# --------------------------------------------------------------------------- an independent oracle

def _walk(data: bytes) -> list[dict]:
    """Chunks of an intact MCAP file, with the file offsets of their message records
    (uncompressed) and their messages (topic resolved later), walked here from the spec."""
    chunks, pos = [], 8
    while pos + 9 <= len(data):
        op, length = struct.unpack_from('<BQ', data, pos)
        if op == 0x06:
            _, _, usize, crc, clen = struct.unpack_from('<QQQII', data, pos + 9)
            comp = data[pos + 41:pos + 41 + clen].decode()
            (rlen,) = struct.unpack_from('<Q', data, pos + 41 + clen)
            off = pos + 49 + clen
            raw = data[off:off + rlen]
            if comp == 'zstd':
                import zstandard

                raw = zstandard.ZstdDecompressor().decompress(raw, max_output_size=usize)
            assert zlib.crc32(raw) == crc
            msgs, p = [], 0
            while p < len(raw):
                rop, rl = struct.unpack_from('<BQ', raw, p)
                if rop == 0x05:
                    cid, _, log, _ = struct.unpack_from('<HIQQ', raw, p + 9)
                    msgs.append({'cid': cid, 'log': log, 'data': bytes(raw[p + 31:p + 9 + rl]),
                                 'end': off + p + 9 + rl if comp == '' else None})
                p += 9 + rl
            chunks.append({'offset': pos, 'end': pos + 9 + length, 'compression': comp, 'messages': msgs,
                           'bytes': data[pos:pos + 9 + length]})
        if op == 0x0F:
            break
        pos += 9 + length
    return chunks


def _messages(bag: Path) -> Counter:
    """(topic, log time, data) of every message, read with the mcap library (CRCs validated)."""
    out: Counter = Counter()
    with _mcap(bag).open('rb') as f:
        for _, channel, message in make_reader(f, validate_crcs=True).iter_messages(log_time_order=False):
            out[(channel.topic, message.log_time, message.data)] += 1
    return out


def _topics(data: bytes) -> dict[int, str]:
    """Channel id -> topic from the channel records of an intact file."""
    import io

    from mcap.reader import make_reader as mk

    summary = mk(io.BytesIO(data)).get_summary()
    return {cid: ch.topic for cid, ch in summary.channels.items()}


def _intact_messages(original: bytes, damaged: bytes, kind: str, a: int, b: int) -> Counter:
    """Messages whose bytes are intact in the damaged file: in a chunk whose record bytes are
    still in the file unchanged, or (cut) whole message records before the cut of an
    uncompressed chunk."""
    topics = _topics(original)
    out: Counter = Counter()
    for ch in _walk(original):
        if kind == 'cut':
            ok = ch['end'] <= a
        elif kind == 'duplicate':
            ok = ch['bytes'] in damaged
        else:
            ok = ch['end'] <= a or ch['offset'] >= b
        for m in ch['messages']:
            partial = kind == 'cut' and not ok and ch['compression'] == '' and m['end'] is not None \
                and m['end'] <= a and ch['offset'] < a
            if ok or partial:
                out[(topics[m['cid']], m['log'], m['data'])] = 1
    return out


# --------------------------------------------------------------------------- damage

def _damage(src: Bag, dst: Path, kind: str, rng: np.random.Generator) -> tuple[bytes, bytes, int, int]:
    shutil.copytree(src, dst)
    f = _mcap(dst) if any(dst.glob('*.mcap')) else next(dst.glob('*.db3'))
    data = f.read_bytes()
    while True:
        o = int(rng.integers(8, len(data) - 64))
        if kind == 'zero':
            n = 64
            new = data[:o] + bytes(n) + data[o + n:]
        elif kind == 'random':
            n = min(4096, len(data) - o)
            new = data[:o] + rng.bytes(n) + data[o + n:]
        elif kind == 'cut':
            n = len(data) - o
            new = data[:o]
        else:
            n = int(rng.integers(16, 8192))
            n = min(n, len(data) - o)
            new = data[:o + n] + data[o:o + n] + data[o + n:]
        if new != data:
            break
    f.write_bytes(new)
    return data, new, o, o + n


Bag = Path


def _blocks(bag: Path) -> list[tuple[str, int, bytes]]:
    return [(b.sensor_id, b.first_index, b.samples.tobytes()) for b in bag_io.iter_blocks(bag)]


def _one_line_with_fix(text: str, case: Path, where: str) -> None:
    assert '\n' not in text and str(case) in text, (where, text)
    assert 'srm verify' in text or 'srm record --recover' in text, (where, text)


def _curve(bag: Path, damaged: list | None = None) -> object:
    import warnings

    from srm_flight.thrust import load_thrust

    with warnings.catch_warnings():
        warnings.simplefilter('ignore')        # bridged gaps, no burnout: ThrustDataWarning
        return load_thrust(bag, damaged=damaged)


def _same_samples(got: dict, ref: dict, where: str) -> None:
    """Every sample read (outside the gaps) is the intact bag's sample at the same index."""
    for sid, ch in got.items():
        r = ref[sid]
        idx = ch.first_index + np.arange(len(ch.samples))
        keep = np.ones(len(idx), dtype=bool)
        for index, missing in ch.gaps:
            keep[index - ch.first_index:index - ch.first_index + missing] = False
        k = idx[keep] - r.first_index
        assert k.min() >= 0 and k.max() < len(r.samples), where
        assert np.array_equal(ch.samples[keep], r.samples[k], equal_nan=True), f'samples differ: {where}'


def _check_fly_and_import(case: Path, src: Path, where: str) -> None:
    """``srm fly`` (load_thrust) and ``srm import`` (read_bag) on a damaged bag: without
    --skip-damaged a one-line refusal or exactly the intact result; with it, only intact
    samples, the damaged spans listed."""
    from srm_flight.errors import ThrustDataError
    from srm_stand.errors import DaqImportError
    from srm_stand.importers.bags import read_bag
    from srm_stand.importers.common import ImportOptions

    ref_curve, ref_channels = _curve(src), bag_io.read_channels(src)
    try:
        curve = _curve(case)
    except ThrustDataError as exc:
        _one_line_with_fix(str(exc), case, where)
    else:
        assert np.array_equal(curve.F, ref_curve.F) and np.array_equal(curve.t, ref_curve.t), where
    spans: list = []
    try:
        curve = _curve(case, spans)
    except ThrustDataError as exc:        # not even openable (cut, damaged summary): recover first
        assert 'srm record --recover' in str(exc), (where, str(exc))
    else:
        if spans:
            assert curve.damage is not None and len(curve.damage.spans) == len(spans), where
        else:
            assert np.array_equal(curve.F, ref_curve.F), where
    try:
        channels, _ = read_bag(case, ImportOptions())
    except DaqImportError as exc:
        _one_line_with_fix(str(exc), case, where)
    else:
        _same_samples({c.sensor_id: c for c in channels}, ref_channels, where)
        assert all(not c.gaps for c in channels), where
    spans = []
    try:
        channels, _ = read_bag(case, ImportOptions(), damaged=spans)
    except DaqImportError as exc:
        assert 'srm record --recover' in str(exc), (where, str(exc))
    else:
        _same_samples({c.sensor_id: c for c in channels}, ref_channels, where)
        assert bool(spans) == any(c.gaps for c in channels) or spans, where
    _check_replay(case, src, where)


def _replayed(bag: Path, **kwargs: object) -> Counter:
    from srm_stand.replay import ReplayBag

    with ReplayBag(bag, **kwargs) as replay:
        return Counter((m.topic, m.log_ns, m.raw) for m in replay.messages())


def _check_replay(case: Path, src: Path, where: str) -> None:
    """``srm play`` (ReplayBag): refuses, or plays exactly the intact bag; with skip_damaged
    plays nothing that was not recorded."""
    from srm_stand.errors import ReplayError

    every = _replayed(src)
    try:
        got = _replayed(case)
    except ReplayError as exc:
        _one_line_with_fix(str(exc), case, where)
    else:
        assert got == every, f'replay played data from damaged bytes: {where}'
    try:
        got = _replayed(case, skip_damaged=True)
    except ReplayError as exc:
        assert 'srm record --recover' in str(exc), (where, str(exc))
    else:
        assert not got - every, f'replay (skip_damaged) played data from damaged bytes: {where}'


# --------------------------------------------------------------------------- the fault-injection set

@pytest.mark.parametrize('kind', KINDS)
@pytest.mark.parametrize('name', ['shipped', 'recorder_zstd', 'recorder_none', 'imported'])
def test_fault_injection_mcap(bags: dict[str, Path], tmp_path: Path, name: str, kind: str) -> None:
    src = bags[name]
    assert verify_bag(src).ok, 'the intact bag must verify'
    reference = _blocks(src)
    rng = np.random.default_rng([11, KINDS.index(kind), sorted(bags).index(name)])
    refused = 0
    for k in range(OFFSETS):
        case = tmp_path / f'{k}'
        original, damaged, a, b = _damage(src, case, kind, rng)
        where = f'{name} {kind} at bytes {a}-{b} (case {k})'
        report = verify_bag(case)
        assert not report.ok, f'verify missed {where}'
        assert all(s.reason for s in report.spans)
        try:
            got = _blocks(case)
        except BagError as exc:
            refused += 1
            assert '\n' not in str(exc)
            assert str(case) in str(exc)
            assert 'srm verify' in str(exc) or 'srm record --recover' in str(exc), str(exc)
        else:   # damage outside every message (an index or metadata record): same data as intact
            assert got == reference, f'reader returned data from damaged bytes: {where}'
        _check_fly_and_import(case, src, where)
        intact = _intact_messages(original, damaged, kind, a, b)
        rec = recover_bag(case)
        kept = _messages(case)
        missing = intact - kept
        assert not missing, f'recover lost {sum(missing.values())} intact messages: {where}'
        assert not (kept - _messages(src)), f'recover kept a message that was never recorded: {where}'
        assert rec.backups and Path(rec.backups[0]).read_bytes() == damaged
        assert verify_bag(case).ok, f'recovered bag does not verify: {where}'
    assert refused >= OFFSETS // 2   # most damage hits message data: the readers refuse


@pytest.mark.parametrize('name', ['shipped', 'recorder_zstd', 'recorder_none', 'imported'])
def test_deleted_metadata_is_named_and_rebuilt(bags: dict[str, Path], tmp_path: Path, name: str) -> None:
    case = tmp_path / 'm'
    shutil.copytree(bags[name], case)
    (case / 'metadata.yaml').unlink()
    report = verify_bag(case)
    assert not report.ok and 'metadata.yaml missing' in report.spans[0].reason
    with pytest.raises(BagError, match=rf'{case}/metadata.yaml: missing .*srm record --recover {case}'):
        list(bag_io.iter_blocks(case))
    recover_bag(case)
    assert _messages(case) == _messages(bags[name])
    assert verify_bag(case).ok
    assert _blocks(case) == _blocks(bags[name])


@needs_shared
@pytest.mark.parametrize('kind', KINDS)
def test_fault_injection_sqlite3(tmp_path: Path, kind: str) -> None:
    """SQLite3 has no checksums: verification is SQLite's integrity check plus decoding every
    message. Damage that leaves every row and the b-tree intact (unused page space) is
    harmless and may pass; every other damage must be flagged."""
    src = EXTERNAL / 'talker_sqlite3'
    assert verify_bag(src).ok
    rows = _sqlite_rows(src / 'talker.db3')
    rng = np.random.default_rng([13, KINDS.index(kind)])
    flagged = harmless = 0
    for k in range(OFFSETS):
        case = tmp_path / f'{k}'
        _damage(src, case, kind, rng)
        report = verify_bag(case)
        if report.ok:
            assert _sqlite_rows(case / 'talker.db3') == rows, f'verify missed changed rows: {kind} case {k}'
            harmless += 1
        else:
            flagged += 1
        with pytest.raises(RecorderError, match=r'no \.mcap file to recover \(SQLite3 bags'):
            recover_bag(case)
    assert flagged + harmless == OFFSETS


def _sqlite_rows(db: Path) -> list | None:
    try:
        con = sqlite3.connect(f'file:{db}?mode=ro&immutable=1', uri=True)
        try:
            return con.execute('SELECT topic_id, timestamp, data FROM messages ORDER BY id').fetchall()
        finally:
            con.close()
    except sqlite3.Error:
        return None


@needs_shared
@pytest.mark.parametrize('name', ['talker_mcap', 'talker_sqlite3', 'test_bag_for_seek'])
def test_real_rosbag2_bags_verify(name: str) -> None:
    assert verify_bag(EXTERNAL / name).ok


# --------------------------------------------------------------------------- named cases

def test_zeroed_pressure_block_is_refused_then_skipped(bags: dict[str, Path], tmp_path: Path) -> None:
    """The issue's first finding: 64 zero bytes inside a pressure block of a shipped bag."""
    from srm_analysis.cli import analyze_bag

    case = tmp_path / 'z'
    shutil.copytree(bags['shipped'], case)
    f = _mcap(case)
    data = bytearray(f.read_bytes())
    chunk = _walk(bytes(data))[3]
    o = chunk['offset'] + 5000
    data[o:o + 64] = bytes(64)
    f.write_bytes(bytes(data))
    expected = (r'z: damaged data at record time \d\.\d{3}-\d\.\d{3} s, bytes '
                rf'{chunk["offset"]}-{chunk["end"]} of sprm01_233K_violent.mcap \(chunk CRC mismatch\); '
                r"'srm verify .*' lists every damaged span")
    with pytest.raises(DamagedBagError, match=expected):
        analyze_bag(case)
    summary = analyze_bag(case, skip_damaged=True)
    (span,) = summary['damaged']
    assert span['offset'] == chunk['offset'] and span['reason'] == 'chunk CRC mismatch'
    assert 0 < span['start_s'] < span['end_s'] <= span['start_s'] + 0.25 + 1e-9   # one bounded chunk
    assert summary['sensors']['p_head']['counts']['gaps'] == 1        # the analysis restarted there
    intact = analyze_bag(bags['shipped'])
    assert summary['sensors']['p_head']['max_amplitude_ratio'] == pytest.approx(
        intact['sensors']['p_head']['max_amplitude_ratio'], rel=0.05)


def test_recover_truncated_shipped_bag_keeps_everything_before_the_cut(bags: dict[str, Path],
                                                                       tmp_path: Path) -> None:
    case = tmp_path / 't'
    shutil.copytree(bags['shipped'], case)
    f = _mcap(case)
    data = f.read_bytes()
    f.write_bytes(data[:int(len(data) * 0.9)])
    before = _intact_messages(data, data[:int(len(data) * 0.9)], 'cut', int(len(data) * 0.9), len(data))
    rec = recover_bag(case)
    assert (case / f'{f.name}.orig').read_bytes() == data[:int(len(data) * 0.9)]
    assert rec.message_count == sum(before.values()) >= 0.85 * 367
    assert not before - _messages(case)
    text = rec.text()
    assert '/stand/pressure/block' in text and 'lost' in text and 'original kept as' in text
    info = yaml.safe_load((case / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == rec.message_count


def test_recover_without_backup_and_backup_in_the_way(bags: dict[str, Path], tmp_path: Path) -> None:
    case = tmp_path / 'b'
    shutil.copytree(bags['recorder_none'], case)
    f = _mcap(case)
    f.write_bytes(f.read_bytes()[:-5000])
    recover_bag(case, backup=False)
    assert not list(case.glob('*.orig')) and verify_bag(case).ok
    f.write_bytes(f.read_bytes()[:-3000])
    (case / f'{f.name}.orig').write_bytes(b'earlier')
    with pytest.raises(RecorderError, match=r'\.mcap\.orig: a backup from an earlier recovery exists'):
        recover_bag(case)
    assert (case / f'{f.name}.orig').read_bytes() == b'earlier'     # nothing overwritten


def test_empty_file_and_missing_bag_messages(tmp_path: Path) -> None:
    case = tmp_path / 'e'
    shutil.copytree(SHIPPED, case)
    _mcap(case).write_bytes(b'')
    with pytest.raises(BagError, match=r'sprm01_233K_violent.mcap: empty file \(0 bytes'):
        bag_io.read_channels(case)
    assert not verify_bag(case).ok
    recover_bag(case)
    with pytest.raises(BagError, match=r'no srm_interfaces/msg/SampleBlock'):
        bag_io.read_channels(case)


def test_kill_9_in_the_first_second_replays_after_recover(tmp_path: Path) -> None:
    """A recording killed 0.7 s after it started: one chunk (flush_interval 0.5 s) is on disk."""
    from srm_stand.errors import ReplayError
    from srm_stand.replay import ReplayBag

    bag = tmp_path / 'k'
    script = f'''
import sys, time
sys.path.insert(0, {str(Path(__file__).parent)!r})
import numpy as np
from srm_stand import bag_io
from srm_stand.recorder import BagRecorder
ts = bag_io.typestore()
rec = BagRecorder({str(bag)!r}, flush_interval=0.5)
tid = rec.add_topic('/stand/pressure/block', {SB!r})
t0 = time.monotonic()
k = 0
while True:
    b = bag_io.Block(stamp_ns=k * 10_000_000, sensor_id='p_head', frame_id='', quantity='pressure', unit='Pa',
                     sample_rate=20000.0, first_index=200 * k, samples=np.full(200, 7e6))
    rec.write(tid, b.available_ns, ts.serialize_cdr(bag_io.block_to_msg(b), {SB!r}))
    k += 1
    if k == 60:
        print('ready', flush=True)
    time.sleep(0.01)
'''
    proc = subprocess.Popen([sys.executable, '-c', script], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == 'ready'
        import time

        time.sleep(0.1)
        os.kill(proc.pid, 9)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stdout.close()
    with pytest.raises(ReplayError, match=rf"{bag}: cannot be read as it is: .*file cut at byte \d+.*"
                       rf"'srm record --recover {bag}'"):
        ReplayBag(bag)
    rec = recover_bag(bag)
    assert rec.message_count >= 40
    with ReplayBag(bag) as replay:
        got = list(replay.messages())
    assert [bag_io.msg_to_block(bag_io.typestore().deserialize_cdr(m.raw, SB)).first_index for m in got] == \
        [200 * k for k in range(len(got))]


# --------------------------------------------------------------------------- commands (no traceback)

def _srm(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'srm_stand.cli', *args], capture_output=True, text=True,
                          timeout=120, check=False)


def test_commands_on_a_damaged_bag_one_line_no_traceback(bags: dict[str, Path], tmp_path: Path) -> None:
    case = tmp_path / 'r'
    shutil.copytree(bags['shipped'], case)
    f = _mcap(case)
    data = bytearray(f.read_bytes())
    data[300_000:304_096] = np.random.default_rng(5).bytes(4096)     # the 4 KiB of random bytes
    f.write_bytes(bytes(data))
    for args in (('analyze', str(case)), ('report', str(case), '-o', str(tmp_path / 'rep'), '-q'),
                 ('fly', '--thrust', str(case), '--elevation', '45'),
                 ('import', str(case), '-o', str(tmp_path / 'imported'))):
        res = _srm(*args)
        assert res.returncode == 1, (args, res.stderr)
        assert 'Traceback' not in res.stderr
        lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1
        assert 'damaged data at record time' in lines[0] and 'srm record --recover' in lines[0]
    res = _srm('verify', str(case), str(bags['shipped']), '--json')
    assert res.returncode == 1 and 'Traceback' not in res.stderr
    import json

    data_json = json.loads(res.stdout)
    assert data_json[str(bags['shipped'])]['ok'] is True
    damaged = data_json[str(case)]['damaged']
    assert damaged and damaged[0]['reason'] == 'chunk CRC mismatch' and damaged[0]['offset'] <= 300_000
    res = _srm('info', str(bags['shipped']))
    assert res.returncode == 0 and "not verified" in res.stdout and 'srm verify' in res.stdout
    assert not (tmp_path / 'imported').exists()           # a refused import leaves nothing behind
    res = _srm('fly', '--thrust', str(case), '--elevation', '45', '--skip-damaged')
    assert res.returncode == 3 and 'Traceback' not in res.stderr, res.stderr    # flown, INCOMPLETE
    assert 'INCOMPLETE: damaged thrust data inside the burn' in res.stdout
    assert 'DAMAGED, skipped: record time' in res.stdout and 'chunk CRC mismatch' in res.stdout
    res = _srm('record', '--recover', str(case))
    assert res.returncode == 0 and 'original kept as' in res.stdout and 'Traceback' not in res.stderr
    assert _srm('verify', str(case)).returncode == 0


def _zero_chunk(src: Path, dst: Path, k: int) -> dict:
    """A copy of ``src`` with 64 zero bytes inside its k-th chunk; returns that chunk."""
    shutil.copytree(src, dst)
    f = _mcap(dst)
    data = bytearray(f.read_bytes())
    chunk = _walk(bytes(data))[k]
    o = (chunk['offset'] + chunk['end']) // 2
    data[o:o + 64] = bytes(64)
    f.write_bytes(bytes(data))
    return chunk


def test_fly_skip_damaged_inside_and_outside_the_burn(bags: dict[str, Path], tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    """Damage inside the burn: flown with the hole bridged, INCOMPLETE (exit 3), the bridged
    impulse stated. Damage after burnout (the shipped firing burns until 1.6 s; its last chunk
    holds 1.75-1.83 s): the thrust curve is the intact one, the flight complete (exit 0)."""
    import json

    from srm_flight.cli import main as fly_main

    assert fly_main(['--thrust', str(bags['shipped']), '--elevation', '45', '--json']) == 0
    intact = json.loads(capsys.readouterr().out)['summary']['range_m']
    inside, outside = tmp_path / 'in', tmp_path / 'out'
    _zero_chunk(bags['shipped'], inside, 3)
    _zero_chunk(bags['shipped'], outside, -1)
    assert fly_main(['--thrust', str(inside), '--elevation', '45', '--json', '--skip-damaged']) == 3
    doc = json.loads(capsys.readouterr().out)
    dmg = doc['damaged']
    assert dmg['complete'] is False and len(dmg['spans']) == 1 and 'chunk CRC mismatch' in dmg['spans'][0]
    assert 0.2 <= dmg['bridged_s'] <= 0.26                       # one 0.25 s chunk of the burn
    impulse = doc['summary']['total_impulse_Ns']
    assert 0 < dmg['bridged_impulse_Ns'] < 0.5 * impulse
    assert doc['summary']['range_m'] != intact                    # an estimate, said to be one
    assert fly_main(['--thrust', str(outside), '--elevation', '45', '--json', '--skip-damaged']) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc['damaged']['complete'] is True and doc['damaged']['bridged_s'] == 0.0
    assert doc['summary']['range_m'] == intact
    assert fly_main(['--thrust', str(outside), '--elevation', '45', '--skip-damaged']) == 0
    assert 'damaged data outside the burn skipped' in capsys.readouterr().out
    assert fly_main(['--thrust', str(outside), '--elevation', '45']) == 1     # without it: refused
    err = capsys.readouterr().err
    assert "'srm record --recover" in err and 'or add --skip-damaged' in err
    from srm_flight.dispersion_cli import dispersion_main  # no --skip-damaged there: not offered
    assert dispersion_main(['--thrust', str(inside), '--elevation', '45', '--n', '4']) == 1
    err = capsys.readouterr().err
    assert 'damaged data at record time' in err and '--skip-damaged' not in err


def test_import_skip_damaged_writes_the_gap_and_says_so(bags: dict[str, Path], tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    from srm_stand.daq_import import main as import_main

    case = tmp_path / 'src'
    _zero_chunk(bags['recorder_zstd'], case, 2)
    out = tmp_path / 'imported'
    assert import_main([str(case), '-o', str(out), '-q']) == 1
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'damaged data at record time' in err and not out.exists()
    assert import_main([str(case), '-o', str(out), '-q', '--skip-damaged']) == 0
    text = capsys.readouterr().out
    assert 'DAMAGED, skipped (a gap in the output): record time' in text and f'wrote {out}' in text
    assert verify_bag(out).ok                       # the output itself is intact: the gap is a gap
    got = bag_io.read_channels(out)
    ref = bag_io.read_channels(bags['recorder_zstd'])
    for sid in ('p_head', 'thrust'):
        (gap,) = got[sid].gaps                      # the damaged chunk, as a jump in first_index
        assert gap[1] > 0 and len(got[sid].samples) == len(ref[sid].samples)
    info = bag_io.read_firing_info(out)
    assert info is not None and 'damaged, skipped as gaps: record time' in info.description


def test_replay_refuses_damage_or_plays_around_it(bags: dict[str, Path], tmp_path: Path) -> None:
    from srm_stand.errors import ReplayError
    from srm_stand.replay import ReplayBag

    case = tmp_path / 'r'
    chunk = _zero_chunk(bags['shipped'], case, 2)
    with pytest.raises(ReplayError, match=rf"{case}: damaged data at record time .*bytes {chunk['offset']}-"
                       rf"{chunk['end']} .*chunk CRC mismatch.*--skip-damaged"):
        ReplayBag(case)
    with ReplayBag(bags['shipped']) as intact:
        every = Counter((m.topic, m.log_ns, m.raw) for m in intact.messages())
    with ReplayBag(case, skip_damaged=True) as replay:
        got = Counter((m.topic, m.log_ns, m.raw) for m in replay.messages())
        (span,) = replay.damaged
    assert not got - every                                       # nothing that was not recorded
    assert sum((every - got).values()) == len(chunk['messages'])  # exactly the damaged chunk skipped
    assert span.offset == chunk['offset']


@pytest.mark.parametrize(('value', 'ok'), [(np.nan, True), (np.inf, False), (-np.inf, False)])
def test_sample_block_invariants_in_chunks_without_crc(tmp_path: Path, value: float, ok: bool) -> None:
    """Without CRCs (foreign writers) the per-message checks are what stands between damaged
    bytes and the analysis: an infinite sample is damage, a NaN (flagged invalid) is not."""
    from mcap.writer import Writer

    from srm_stand.recorder import message_definition

    ts = bag_io.typestore()
    bag = tmp_path / 'nocrc'
    bag.mkdir()
    with (bag / 'nocrc.mcap').open('wb') as f:
        w = Writer(f, enable_crcs=False)
        w.start(profile='ros2')
        sid = w.register_schema(SB, 'ros2msg', message_definition(SB).encode())
        cid = w.register_channel(bag_io.PRESSURE_BLOCK_TOPIC, 'cdr', sid)
        for k in range(30):
            samples = np.full(200, 7e6)
            if k == 17:
                samples[42] = value
            b = bag_io.Block(stamp_ns=k * 10_000_000, sensor_id='p_head', frame_id='', quantity='pressure',
                             unit='Pa', sample_rate=20_000.0, first_index=200 * k, samples=samples)
            raw = bytes(ts.serialize_cdr(bag_io.block_to_msg(b), SB))
            w.add_message(cid, b.available_ns, raw, b.stamp_ns)
        w.finish()
    report = verify_bag(bag / 'nocrc.mcap')
    assert report.ok is ok
    assert report.files[0].chunks_without_crc == (1 if ok else 0)
    if not ok:
        assert 'SampleBlock: infinite sample' in report.spans[0].reason


def test_crc32_combine_matches_zlib() -> None:
    from srm_stand.integrity import crc32_combine

    rng = np.random.default_rng(2)
    for n1, n2 in ((1, 1), (1000, 12345), (70_000, 3), (5, 0)):
        a, b = rng.bytes(n1), rng.bytes(n2)
        assert crc32_combine(zlib.crc32(a), zlib.crc32(b), len(b)) == zlib.crc32(a + b)


def test_parallel_verification_agrees_with_one_process(bags: dict[str, Path], tmp_path: Path) -> None:
    from srm_stand.integrity import verify_mcap_file

    for name in ('shipped', 'recorder_none', 'recorder_zstd'):
        f = _mcap(bags[name])
        one = verify_mcap_file(f)
        two = verify_mcap_file(f, jobs=2, parallel_min=0)
        assert (one.messages, one.chunks, one.spans) == (two.messages, two.chunks, two.spans)
        assert one.notes == two.notes
    case = tmp_path / 'p'
    shutil.copytree(bags['recorder_none'], case)
    f = _mcap(case)
    data = bytearray(f.read_bytes())
    chunk = _walk(bytes(data))[-2]
    data[chunk['end'] + 12] ^= 0x40          # a message index record: outside every chunk
    f.write_bytes(bytes(data))
    one, two = verify_mcap_file(f), verify_mcap_file(f, jobs=2, parallel_min=0)
    assert [s.reason for s in one.spans] == [s.reason for s in two.spans] == [
        'data-section CRC mismatch outside the chunks (index or metadata records)']


def test_verify_several_bags_progress_bar_on_a_terminal_only(bags: dict[str, Path]) -> None:
    from term_util import run_on_pty

    names = [str(bags[k]) for k in ('shipped', 'recorder_none', 'imported')]
    code, out = run_on_pty([sys.executable, '-m', 'srm_stand.cli', 'verify', *names])
    assert code == 0, out
    assert 'verify:' in out and '/3 [' in out and out.count(': OK') == 3   # the tqdm bar over bags
    piped = _srm('verify', *names)
    assert piped.returncode == 0 and piped.stderr == '' and piped.stdout.count(': OK') == 3


def test_every_shipped_bag_verifies_with_crcs(capsys: pytest.CaptureFixture[str]) -> None:
    from srm_stand.integrity import verify_main

    assert verify_main([str(REPO / 'bags'), '-j', '1']) == 0    # a directory stands for the bags in it
    out = capsys.readouterr().out
    assert out.count(': OK') == len([d for d in (REPO / 'bags').iterdir() if d.is_dir()]) >= 4
    assert 'without CRC' not in out


def test_recording_with_an_older_message_definition_verifies_against_its_own_schema(
        tmp_path: Path) -> None:
    """A run recorded before a message gained fields decodes against the schema it carries."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    name = 'srm_interfaces/msg/InstabilityEvent'
    old = 'std_msgs/Header header\nstring sensor_id\nuint32 event_id\nfloat64 start\nfloat64 end\n'
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(old, name))
    cls = store.types[name]
    header = store.types['std_msgs/msg/Header'](
        stamp=store.types['builtin_interfaces/msg/Time'](sec=1, nanosec=0), frame_id='')
    bag = tmp_path / 'old_run'
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/analysis/events', name, typestore=store)
        for k in range(5):
            msg = cls(header=header, sensor_id='p_head', event_id=k, start=0.1 * k, end=0.1 * k + 0.05)
            writer.write(conn, 1_000_000_000 + k, store.serialize_cdr(msg, name))
    result = verify_bag(bag)
    assert result.ok, result
    # the same bytes under today's (longer) definition do not decode: the check is real
    with pytest.raises(Exception):  # noqa: B017 - rosbags raises its own serde errors
        bag_io.typestore().deserialize_cdr(store.serialize_cdr(msg, name), name)


def test_report_skip_damaged_shades_the_span_and_marks_the_flight_incomplete(bags: dict[str, Path],
                                                                             tmp_path: Path) -> None:
    from srm_analysis.errors import ReportError
    from srm_analysis.report import make_report

    case = tmp_path / 'rep'
    _zero_chunk(bags['shipped'], case, 3)
    with pytest.raises(ReportError, match=rf"{case}: damaged data at record time .*'srm verify {case}'"):
        make_report(case, tmp_path / 'refused')
    page = make_report(case, tmp_path / 'out', skip_damaged=True).read_text()
    assert 'DAMAGED, skipped (a gap, shaded grey): record time' in page
    assert 'INCOMPLETE: damaged thrust data inside the burn, bridged linearly' in page
    assert 'must not be taken for a measured flight' in page


def test_import_skip_damaged_per_sample_topic(tmp_path: Path) -> None:
    """FluidPressure (one message per sample, no index): the rate comes from the intact runs
    around the hole, which becomes a gap of the right length; every other sample is kept."""
    from srm_stand.daq_import import import_source
    from srm_stand.errors import DaqImportError

    ts = bag_io.typestore()
    fp, hdr, stamp_t = (ts.types[n] for n in ('sensor_msgs/msg/FluidPressure', 'std_msgs/msg/Header',
                                                'builtin_interfaces/msg/Time'))
    rate, n = 2000.0, 3000
    values = 5e6 + 1e5 * np.sin(np.arange(n) / 7.0)
    src = tmp_path / 'fp'
    with BagRecorder(src, chunk_size=16 * 1024) as rec:
        tid = rec.add_topic('/stand/pressure', 'sensor_msgs/msg/FluidPressure')
        for k in range(n):
            t = 1_000_000_000 + round(k * 1e9 / rate)
            m = fp(header=hdr(stamp=stamp_t(sec=t // 10**9, nanosec=t % 10**9), frame_id='head_end'),
                   fluid_pressure=float(values[k]), variance=0.0)
            rec.write(tid, t, ts.serialize_cdr(m, 'sensor_msgs/msg/FluidPressure'))
    case = tmp_path / 'case'
    chunk = _zero_chunk(src, case, 3)
    lost = len(chunk['messages'])
    with pytest.raises(DaqImportError, match=rf"{case}: damaged data at record time .*srm record --recover"):
        import_source(case, tmp_path / 'refused')
    spans: list = []
    out = import_source(case, tmp_path / 'imported', damaged=spans)
    assert len(spans) == 1
    (ch,) = bag_io.read_channels(out).values()
    assert ch.sample_rate == pytest.approx(rate, rel=1e-9)
    assert ch.gaps == [(ch.gaps[0][0], lost)] and len(ch.samples) == n
    keep = ~np.isnan(ch.samples)
    assert np.count_nonzero(keep) == n - lost
    assert np.array_equal(ch.samples[keep], np.delete(values, np.arange(ch.gaps[0][0], ch.gaps[0][0] + lost)))


def test_mapped_file_keeps_the_error_that_ends_its_block(tmp_path: Path) -> None:
    """A numpy view of the map still alive in the traceback (as when a damaged chunk stops a
    walk) must not turn the real error into mmap's BufferError at close (seen in a campaign:
    'srm verify failed (BufferError: cannot close exported pointers exist)')."""
    from srm_stand.integrity import _Mapped

    path = tmp_path / 'f.bin'
    path.write_bytes(bytes(range(64)))
    with pytest.raises(DamagedBagError, match='the real damage'), _Mapped(path) as mm:
        view = np.frombuffer(mm, dtype=np.uint8)
        assert view[3] == 3
        raise DamagedBagError('the real damage')
