"""srm import: every format round-trips through real writers; every bad input fails clearly."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from srm_stand import bag_io
from srm_stand.daq_import import import_source, main
from srm_stand.errors import DaqImportError
from srm_stand.importers.common import ImportOptions

RATE = 20_000.0
N = 2000
TALKER = Path('/work/shared/external/rosbag2/talker_mcap')


def _pressure_mpa(n: int = N) -> np.ndarray:
    """A plausible chamber-pressure trace, MPa (rise to ~7 MPa with a small oscillation)."""
    t = np.arange(n) / RATE
    return 7.0 * (1 - np.exp(-t / 0.01)) + 0.05 * np.sin(2 * np.pi * 260 * t) + 0.1


def _write_csv(path: Path, header: str, rows: list[str]) -> Path:
    path.write_text(header + '\n' + '\n'.join(rows) + '\n')
    return path


def _csv_rows(p: np.ndarray, f: np.ndarray | None = None, t_scale: float = 1.0, sep: str = ',') -> list[str]:
    rows = []
    for i, v in enumerate(p):
        cells = [f'{i / RATE * t_scale:.9f}', repr(float(v))]
        if f is not None:
            cells.append(repr(float(f[i])))
        rows.append(sep.join(cells))
    return rows


def _no_leftovers(tmp_path: Path) -> None:
    assert not [p for p in tmp_path.iterdir() if p.name.startswith('.') and 'importing' in p.name]


# ----------------------------------------------------------------------------- round trips

def test_csv_with_time_units_in_header(tmp_path):
    p = _pressure_mpa()
    f = np.linspace(0, 2.5, N)
    src = _write_csv(tmp_path / 'run.csv', 't [s],p_head [MPa],thrust [kN]', _csv_rows(p, f))
    out = import_source(src, tmp_path / 'bag')
    channels = bag_io.read_channels(out)
    np.testing.assert_allclose(channels['p_head'].samples, p * 1e6, rtol=1e-12)
    np.testing.assert_allclose(channels['thrust'].samples, f * 1e3, rtol=1e-12, atol=1e-9)
    assert channels['p_head'].sample_rate == pytest.approx(RATE, rel=1e-9)
    assert channels['thrust'].quantity == 'force' and channels['thrust'].unit == 'N'
    assert bag_io.read_firing_info(out).description == 'imported from run.csv'
    _no_leftovers(tmp_path)


def test_tsv_without_time_column_needs_rate_and_unit(tmp_path):
    p_bar = _pressure_mpa() * 10
    src = tmp_path / 'run.tsv'
    src.write_text('p_head\n' + '\n'.join(repr(float(v)) for v in p_bar) + '\n')
    out = import_source(src, tmp_path / 'bag', ImportOptions(sample_rate=RATE, unit='bar'))
    ch = bag_io.read_channels(out)['p_head']
    np.testing.assert_allclose(ch.samples, p_bar * 1e5, rtol=1e-12)
    assert ch.sample_rate == RATE and ch.t0_ns == 0


def test_csv_semicolon_ms_psi_preamble(tmp_path):
    p_psi = _pressure_mpa() * 1e6 / 6894.757293168
    rows = _csv_rows(p_psi, t_scale=1e3, sep=';')
    src = _write_csv(tmp_path / 'lab.csv', '# DAQ export\n# operator: x\ntime [ms];p_aft (psi)', rows)
    out = import_source(src, tmp_path / 'bag', ImportOptions(t0=1_700_000_000.0))
    ch = bag_io.read_channels(out)['p_aft']
    np.testing.assert_allclose(ch.samples, _pressure_mpa() * 1e6, rtol=1e-9)
    assert ch.t0_ns == 1_700_000_000 * 10**9


def test_csv_with_byte_order_mark(tmp_path):
    src = tmp_path / 'excel.csv'
    text = 't,p_head [kPa]\n' + '\n'.join(_csv_rows(_pressure_mpa() * 1e3)) + '\n'
    src.write_text(text, encoding='utf-8-sig')
    ch = bag_io.read_channels(import_source(src, tmp_path / 'bag'))['p_head']
    np.testing.assert_allclose(ch.samples, _pressure_mpa() * 1e6, rtol=1e-9)


def test_killed_recording_hints_at_recover(tmp_path):
    from srm_stand.recorder import BagRecorder, recover_bag

    rec = BagRecorder(tmp_path / 'killed', chunk_size=1024)
    tid = rec.add_topic('/stand/pressure', 'sensor_msgs/msg/FluidPressure')
    ts = bag_io.typestore()
    for i, v in enumerate(_pressure_mpa(100)):
        msg = ts.types['sensor_msgs/msg/FluidPressure'](
            header=ts.types['std_msgs/msg/Header'](
                stamp=ts.types['builtin_interfaces/msg/Time'](sec=1, nanosec=i * 1_000_000), frame_id=''),
            fluid_pressure=v * 1e6, variance=0.0)
        rec.write(tid, 10**9 + i * 1_000_000, bytes(ts.serialize_cdr(msg, 'sensor_msgs/msg/FluidPressure')))
    rec._sink.close()                    # as after kill -9: no summary, no footer
    with pytest.raises(DaqImportError, match=r"killed: cannot be read as it is: .*file cut at byte \d+.*"
                       r"'srm record --recover .*killed' salvages the intact messages"):
        import_source(tmp_path / 'killed', tmp_path / 'bag')
    recover_bag(tmp_path / 'killed')
    ch = bag_io.read_channels(import_source(tmp_path / 'killed', tmp_path / 'bag'))['/stand/pressure']
    assert ch.sample_rate == pytest.approx(1000.0) and 90 <= len(ch.samples) < 100


def test_isolated_nan_is_kept(tmp_path):
    rows = _csv_rows(_pressure_mpa())
    rows[10] = rows[10].split(',')[0] + ','          # empty cell
    rows[20] = rows[20].split(',')[0] + ',nan'
    src = _write_csv(tmp_path / 'r.csv', 't,p_head [MPa]', rows)
    ch = bag_io.read_channels(import_source(src, tmp_path / 'bag'))['p_head']
    assert np.flatnonzero(np.isnan(ch.samples)).tolist() == [10, 20]


def test_tdms(tmp_path):
    from nptdms import ChannelObject, TdmsWriter

    p = _pressure_mpa()
    f_lbf = np.linspace(0, 500, N)
    props = {'unit_string': 'MPa', 'wf_increment': 1 / RATE,
             'wf_start_time': np.datetime64('2024-05-01T12:00:00', 'us')}
    src = tmp_path / 'daq.tdms'
    with TdmsWriter(src) as w:
        w.write_segment([ChannelObject('Stand', 'p_head', p, properties=props),
                         ChannelObject('Stand', 'load', f_lbf,
                                       properties={**props, 'unit_string': 'lbf'}),
                         ChannelObject('Stand', 'temp', np.full(N, 20.0),
                                       properties={**props, 'unit_string': 'degC'})])
    out = import_source(src, tmp_path / 'bag')
    channels = bag_io.read_channels(out)
    assert set(channels) == {'p_head', 'thrust'}
    np.testing.assert_allclose(channels['p_head'].samples, p * 1e6, rtol=1e-12)
    np.testing.assert_allclose(channels['thrust'].samples, f_lbf * 4.4482216152605, rtol=1e-12)
    assert channels['p_head'].sample_rate == pytest.approx(RATE)
    assert channels['p_head'].t0_ns == int(np.datetime64('2024-05-01T12:00:00', 'ns').astype(np.int64))
    # channel selection by GROUP/CHANNEL, unit from the option when the property is absent
    src2 = tmp_path / 'plain.tdms'
    with TdmsWriter(src2) as w:
        w.write_segment([ChannelObject('G', 'ch0', p * 1e3)])
    out2 = import_source(src2, tmp_path / 'bag2', ImportOptions(pressure=('G/ch0',), unit='kPa',
                                                                sample_rate=RATE))
    np.testing.assert_allclose(bag_io.read_channels(out2)['ch0'].samples, p * 1e6, rtol=1e-12)


def _ros2_fluid_bag(path: Path, storage: str, *, jitter_at: int | None = None, n: int = 500) -> Path:
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = bag_io.typestore()
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    t0 = 1_700_000_000_000_000_000
    with Writer(path, version=9, storage_plugin=plugin) as w:
        conn = w.add_connection('/chamber/pressure', 'sensor_msgs/msg/FluidPressure', typestore=ts)
        other = w.add_connection('/topic', 'std_msgs/msg/String', typestore=ts)
        hello = ts.types['std_msgs/msg/String'](data='hi')
        w.write(other, t0, ts.serialize_cdr(hello, 'std_msgs/msg/String'))
        for i, v in enumerate(_pressure_mpa(n)):
            t = t0 + i * 1_000_000 + (400_000 if i == jitter_at else 0)       # 1 kHz
            sec, nsec = divmod(t, 10**9)
            hdr = ts.types['std_msgs/msg/Header'](
                stamp=ts.types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec), frame_id='head')
            msg = ts.types['sensor_msgs/msg/FluidPressure'](header=hdr, fluid_pressure=v * 1e6, variance=0.0)
            w.write(conn, t + 5000, ts.serialize_cdr(msg, 'sensor_msgs/msg/FluidPressure'))
    return path


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_ros2_fluid_pressure(tmp_path, storage):
    src = _ros2_fluid_bag(tmp_path / 'src', storage)
    out = import_source(src, tmp_path / 'bag')
    ch = bag_io.read_channels(out)['/chamber/pressure:head']  # topic and frame_id name the sensor
    assert ch.frame_id == 'head'
    np.testing.assert_allclose(ch.samples, _pressure_mpa(500) * 1e6, rtol=1e-12)
    assert ch.sample_rate == pytest.approx(1000.0)
    assert ch.t0_ns == 1_700_000_000_000_000_000


def test_ros2_old_type_names(tmp_path):
    """Old rosbag2 versions store ``sensor_msgs/FluidPressure`` (no ``/msg/``) as the type name."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = bag_io.typestore()
    fp = 'sensor_msgs/msg/FluidPressure'
    src = tmp_path / 'old'
    t0 = 1_700_000_000_000_000_000
    with Writer(src, version=9, storage_plugin=StoragePlugin.SQLITE3) as w:
        msgdef = ts.generate_msgdef(fp, ros_version=2)[0]
        conn = w.add_connection('/p', 'sensor_msgs/FluidPressure', msgdef=msgdef, rihs01=ts.hash_rihs01(fp))
        for i, v in enumerate(_pressure_mpa(200)):
            sec, nsec = divmod(t0 + i * 1_000_000, 10**9)
            hdr = ts.types['std_msgs/msg/Header'](
                stamp=ts.types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec), frame_id='head')
            msg = ts.types[fp](header=hdr, fluid_pressure=v * 1e6, variance=0.0)
            w.write(conn, t0 + i * 1_000_000, ts.serialize_cdr(msg, fp))
    ch = bag_io.read_channels(import_source(src, tmp_path / 'bag'))['/p:head']
    np.testing.assert_allclose(ch.samples, _pressure_mpa(200) * 1e6, rtol=1e-12)
    assert ch.sample_rate == pytest.approx(1000.0)


def test_ros2_float64_needs_unit(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = bag_io.typestore()
    src = tmp_path / 'f64'
    with Writer(src, version=9, storage_plugin=StoragePlugin.SQLITE3) as w:
        conn = w.add_connection('/p', 'std_msgs/msg/Float64', typestore=ts)
        for i, v in enumerate(_pressure_mpa(200)):
            w.write(conn, 10**9 + i * 500_000,
                    ts.serialize_cdr(ts.types['std_msgs/msg/Float64'](data=v * 1e3), 'std_msgs/msg/Float64'))
    with pytest.raises(DaqImportError, match=r'f64: topic /p: std_msgs/Float64 carries no unit; give --unit'):
        import_source(src, tmp_path / 'bag', ImportOptions(topic='/p'))
    with pytest.raises(DaqImportError, match=r'f64: no pressure topic .*topics: /p \[std_msgs/msg/Float64\]'):
        import_source(src, tmp_path / 'bag')
    out = import_source(src, tmp_path / 'bag', ImportOptions(unit='kPa', sensor_id='p_aft'))
    ch = bag_io.read_channels(out)['p_aft']
    np.testing.assert_allclose(ch.samples, _pressure_mpa(200) * 1e6, rtol=1e-12)
    assert ch.sample_rate == pytest.approx(2000.0)


def test_ros1_fluid_pressure(tmp_path):
    from rosbags.rosbag1 import Writer

    ts1 = get_typestore(Stores.ROS1_NOETIC)
    src = tmp_path / 'old.bag'
    with Writer(src) as w:
        conn = w.add_connection('/pressure', 'sensor_msgs/msg/FluidPressure', typestore=ts1)
        for i, v in enumerate(_pressure_mpa(300)):
            t = 1_600_000_000_000_000_000 + i * 1_000_000
            sec, nsec = divmod(t, 10**9)
            hdr = ts1.types['std_msgs/msg/Header'](
                seq=i, stamp=ts1.types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec), frame_id='')
            msg = ts1.types['sensor_msgs/msg/FluidPressure'](header=hdr, fluid_pressure=v * 1e6, variance=0.0)
            w.write(conn, t, ts1.serialize_ros1(msg, 'sensor_msgs/msg/FluidPressure'))
    ch = bag_io.read_channels(import_source(src, tmp_path / 'bag'))['/pressure']  # no frame_id
    np.testing.assert_allclose(ch.samples, _pressure_mpa(300) * 1e6, rtol=1e-12)
    assert ch.sample_rate == pytest.approx(1000.0)
    assert ch.t0_ns == 1_600_000_000_000_000_000


def test_canonical_sample_block_bag_round_trip(tmp_path):
    p = bag_io.Channel(sensor_id='p_head', frame_id='head_end', quantity='pressure', unit='Pa',
                       sample_rate=RATE, t0_ns=123_000, samples=_pressure_mpa() * 1e6)
    f = bag_io.Channel(sensor_id='thrust', frame_id='aft', quantity='force', unit='N',
                       sample_rate=RATE, t0_ns=123_000, samples=np.linspace(0, 3e3, N))
    src = bag_io.write_canonical_bag(tmp_path / 'canon', [p, f], firing=bag_io.FiringInfo(motor='sprm01'))
    out = import_source(src, tmp_path / 'bag')
    channels = bag_io.read_channels(out)
    np.testing.assert_array_equal(channels['p_head'].samples, p.samples)
    np.testing.assert_array_equal(channels['thrust'].samples, f.samples)
    assert bag_io.read_firing_info(out).motor == 'sprm01'


def test_talker_bag_fails_clearly_but_pressure_bag_converts(tmp_path):
    with pytest.raises(DaqImportError,
                       match=r'talker_mcap: no pressure topic .*/topic \[std_msgs/msg/String\]'):
        import_source(TALKER, tmp_path / 'bag')
    assert not (tmp_path / 'bag').exists()
    src = _ros2_fluid_bag(tmp_path / 'src', 'mcap')
    out = import_source(src, tmp_path / 'bag', ImportOptions(sensor_id='p_head'))
    assert bag_io.read_channels(out)['p_head'].samples.size == 500


def test_cli(tmp_path, capsys):
    src = _write_csv(tmp_path / 'run.csv', 't,p_head [MPa]', _csv_rows(_pressure_mpa()))
    assert main([str(src), '-o', str(tmp_path / 'bag'), '--motor', 'sprm01', '--grain-temperature', '288',
                 '--storage', 'sqlite3']) == 0
    assert bag_io.read_firing_info(tmp_path / 'bag').grain_temperature == 288.0
    assert main([str(src), '-o', str(tmp_path / 'bag')]) == 1
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'bag: output already exists' in err


def test_progress_bar_on_a_terminal_only(tmp_path):
    """A bar over the steps on a pseudo-terminal; nothing with --quiet or through a pipe."""
    import subprocess
    import sys

    from term_util import run_on_pty

    src = _write_csv(tmp_path / 'run.csv', 't,p_head [MPa]', _csv_rows(_pressure_mpa()))
    cmd = [sys.executable, '-m', 'srm_stand.daq_import', str(src)]

    def on_pty(*argv: str) -> str:
        code, out = run_on_pty([*cmd, *argv])
        assert code == 0, out
        return out

    shown = on_pty('-o', str(tmp_path / 'a'))
    assert 'step' in shown and '/3' in shown and 'write mcap' in shown and 'wrote ' in shown
    quiet = on_pty('-o', str(tmp_path / 'b'), '--quiet')
    assert 'step' not in quiet and quiet.strip() == f'wrote {tmp_path / "b"}'
    piped = subprocess.run([*cmd, '-o', str(tmp_path / 'c')], capture_output=True, text=True, timeout=60,
                           check=True)
    assert piped.stderr == '' and piped.stdout == f'wrote {tmp_path / "c"}\n'
    assert bag_io.read_channels(tmp_path / 'a')['p_head'].samples.size == N


# ----------------------------------------------------------------------------- bad input

def _csv(tmp_path: Path, header: str, rows: list[str], name: str = 'bad.csv') -> Path:
    return _write_csv(tmp_path / name, header, rows)


@pytest.mark.parametrize(('header', 'edit', 'options', 'match'), [
    ('t,p_head [atm]', None, {'pressure': ('p_head',)},
     r"bad.csv: column 'p_head \[atm\]': unknown pressure unit 'atm'"),
    ('t,p_head [atm]', None, {}, r"bad.csv: no pressure column .*unrecognised units: 'p_head \[atm\]'"),
    ('t,p_head [kPa]', None, {'unit': 'MPa'},
     r"column 'p_head \[kPa\]': header unit kPa contradicts --unit MPa"),
    ('t,p_head', None, {'pressure': ('p_head',)},
     r"column 'p_head': no pressure unit in the header; give --unit"),
    ('t,p_head', None, {}, r'bad.csv: no pressure column'),
    ('t,p_head [MPa]', None, {'pressure': ('p_aft',)}, r"bad.csv: no pressure column 'p_aft'"),
    ('x,p_head [MPa]', None, {}, r'bad.csv: no time column \(t, time, ...\) and no --sample-rate'),
    ('t [h],p_head [MPa]', None, {}, r"time column 't \[h\]': unknown time unit 'h'"),
    ('t,p_head [MPa]', ('swap', 3), {},
     r'bad.csv: line 6: time is not increasing \(0.0002 s then 0.00015 s\)'),
    ('t,p_head [MPa]', ('jitter', 7), {}, r'bad.csv: line 9: non-uniform time step'),
    ('t,p_head [MPa]', ('nanrun', 50), {},
     r"bad.csv: column 'p_head \[MPa\]': line 52: 5 consecutive NaN/empty values \(more than 3"),
    ('t,p_head [MPa]', ('text', 30), {}, r"bad.csv: line 32: column 'p_head \[MPa\]': not a number: 'abc'"),
    ('t,p_head [MPa]', ('fields', 12), {}, r'bad.csv: line 14: 3 fields, the header has 2'),
    ('t,p_head [MPa]', ('scale', 1e3), {},
     r'implausible pressure: peak 4485.95 MPa = 4.48595e\+09 Pa.*did you mean --unit kPa'),
    ('t,p_head [Pa]', None, {}, r'implausible pressure: peak 4.48595 Pa.*did you mean --unit MPa'),
    ('t,p_head [MPa]', None, {'sample_rate': 1000.0},
     r'time column gives 20000 Hz, --sample-rate says 1000 Hz'),
    ('t,thrust [kgf],p_head [MPa]', ('thrust', 0), {}, r"column 'thrust \[kgf\]': unknown force unit 'kgf'"),
])
def test_bad_table(tmp_path, header, edit, options, match):
    p = _pressure_mpa(200)
    rows = _csv_rows(p)
    if edit is not None:
        kind, k = edit
        if kind == 'swap':
            rows[k], rows[k + 1] = rows[k + 1], rows[k]
        elif kind == 'jitter':
            rows[k] = f'{(k + 0.3) / RATE:.9f},' + rows[k].split(',')[1]
        elif kind == 'nanrun':
            for j in range(k, k + 5):
                rows[j] = rows[j].split(',')[0] + ',nan'
        elif kind == 'text':
            rows[k] = rows[k].split(',')[0] + ',abc'
        elif kind == 'fields':
            rows[k] += ',1'
        elif kind == 'scale':
            rows = _csv_rows(p * k)
        elif kind == 'thrust':
            rows = [f'{r.split(",")[0]},1.0,{r.split(",")[1]}' for r in rows]
    src = _csv(tmp_path, header, rows)
    with pytest.raises(DaqImportError, match=match):
        import_source(src, tmp_path / 'out', ImportOptions(**options))
    assert not (tmp_path / 'out').exists()
    _no_leftovers(tmp_path)


def test_bad_tdms(tmp_path):
    from nptdms import ChannelObject, TdmsWriter

    src = tmp_path / 'b.tdms'
    with TdmsWriter(src) as w:
        w.write_segment([ChannelObject('G', 'p', _pressure_mpa(100), properties={'unit_string': 'MPa'}),
                         ChannelObject('G', 'q', _pressure_mpa(100))])
    with pytest.raises(DaqImportError,
                       match=r"b.tdms: channel 'G/p': no wf_increment property and no --sample-rate"):
        import_source(src, tmp_path / 'out')
    with pytest.raises(DaqImportError, match=r"b.tdms: no pressure channel 'x' \(channels: G/p, G/q\)"):
        import_source(src, tmp_path / 'out', ImportOptions(pressure=('x',)))
    with pytest.raises(DaqImportError, match=r"b.tdms: channel 'G/q': no unit_string property; give --unit"):
        import_source(src, tmp_path / 'out', ImportOptions(pressure=('q',), sample_rate=RATE))
    with pytest.raises(DaqImportError, match=r"channel 'G/p': unit_string MPa contradicts --unit bar"):
        import_source(src, tmp_path / 'out', ImportOptions(pressure=('p',), unit='bar', sample_rate=RATE))
    with pytest.raises(DaqImportError, match=r'junk.tdms: (cannot read TDMS|no channel)'):
        (tmp_path / 'junk.tdms').write_bytes(b'not a tdms file at all')
        import_source(tmp_path / 'junk.tdms', tmp_path / 'out')
    assert not (tmp_path / 'out').exists()


def test_bad_bag_and_paths(tmp_path):
    src = _ros2_fluid_bag(tmp_path / 'jit', 'mcap', jitter_at=40)
    with pytest.raises(DaqImportError,
                       match=r'jit: topic /chamber/pressure: message 40: non-uniform time step'):
        import_source(src, tmp_path / 'out')
    with pytest.raises(DaqImportError, match=r"jit: no topic '/nope'"):
        import_source(src, tmp_path / 'out', ImportOptions(topic='/nope'))
    not_pressure = r'jit: topic /topic is std_msgs/msg/String, not a pressure type'
    with pytest.raises(DaqImportError, match=not_pressure):
        import_source(src, tmp_path / 'out', ImportOptions(topic='/topic'))
    good = _ros2_fluid_bag(tmp_path / 'good', 'mcap')
    with pytest.raises(DaqImportError, match=r'good: topic /chamber/pressure: FluidPressure is in Pa by '
                       r'definition, --unit says MPa'):
        import_source(good, tmp_path / 'out', ImportOptions(unit='MPa'))
    with pytest.raises(DaqImportError, match=r'missing.csv: source not found'):
        import_source(tmp_path / 'missing.csv', tmp_path / 'out')
    (tmp_path / 'x.xlsx').write_text('')
    with pytest.raises(DaqImportError, match=r"x.xlsx: unknown file type '.xlsx'"):
        import_source(tmp_path / 'x.xlsx', tmp_path / 'out')
    (tmp_path / 'broken.bag').write_bytes(b'#ROSBAG V2.0\ngarbage')
    with pytest.raises(DaqImportError, match=r'broken.bag: cannot open bag'):
        import_source(tmp_path / 'broken.bag', tmp_path / 'out')
    with pytest.raises(DaqImportError, match=r'--max-nan-run must be >= 0, got -1'):
        import_source(src, tmp_path / 'out', ImportOptions(max_nan_run=-1))
    with pytest.raises(DaqImportError, match=r'--sample-rate must be > 0 Hz, got 0'):
        import_source(src, tmp_path / 'out', ImportOptions(sample_rate=0.0))
    with pytest.raises(DaqImportError, match=r'--time-tolerance must be in \(0, 1\), got 2'):
        import_source(src, tmp_path / 'out', ImportOptions(time_tolerance=2.0))
    assert not (tmp_path / 'out').exists()
    _no_leftovers(tmp_path)


# ----------------------------------------------------------------------------- lab dialects (issue 10)


def test_underscore_units_several_pressure_channels_and_thrust(tmp_path):
    p = _pressure_mpa()
    rows = [f'{i / RATE * 1e3:.6f},{v * 1e3:.9g},{v * 0.9e3:.9g},{i * 1e-3:.9g}' for i, v in enumerate(p)]
    src = _write_csv(tmp_path / 'lv.csv', 'time_ms,p_head_kPa,p_aft_kPa,thrust_kN', rows)
    channels = bag_io.read_channels(import_source(src, tmp_path / 'bag'))
    assert set(channels) == {'p_head', 'p_aft', 'thrust'}
    np.testing.assert_allclose(channels['p_aft'].samples, p * 0.9e6, rtol=1e-8)
    np.testing.assert_allclose(channels['thrust'].samples, np.arange(N) * 1.0, rtol=1e-9)
    assert channels['p_head'].sample_rate == pytest.approx(RATE, rel=1e-6)


def test_semicolon_decimal_comma_and_in_unit_headers(tmp_path, capsys):
    p = _pressure_mpa()
    rows = [f'{i / RATE:.7f};{v * 10:.6f}'.replace('.', ',') for i, v in enumerate(p)]
    src = _write_csv(tmp_path / 'dewe.csv', 'Zeit in s;Druck in bar', rows)
    assert main([str(src), '-o', str(tmp_path / 'bag'), '-q']) == 0
    assert capsys.readouterr().out.splitlines() == [
        f"note: {src}: delimiter ';' with decimal commas",
        f'wrote {tmp_path / "bag"}',
    ]
    ch = bag_io.read_channels(tmp_path / 'bag')['Druck']
    np.testing.assert_allclose(ch.samples, p * 1e6, rtol=1e-6)
    assert ch.sample_rate == pytest.approx(RATE, rel=1e-5)


def test_iso_timestamps_give_rate_and_t0(tmp_path):
    start = np.datetime64('2024-05-14T12:00:00', 'ns')
    rows = [f'{start + np.timedelta64(i * 50_000, "ns")},{v:.9g}' for i, v in enumerate(_pressure_mpa())]
    src = _write_csv(tmp_path / 'iso.csv', 'timestamp,p_head [MPa]', rows)
    ch = bag_io.read_channels(import_source(src, tmp_path / 'bag'))['p_head']
    assert ch.sample_rate == pytest.approx(RATE) and ch.t0_ns == int(start.astype(np.int64))


def test_time_unit_option_and_low_rate_refusal(tmp_path):
    rows = _csv_rows(_pressure_mpa(), t_scale=1e3)  # milliseconds, header without a unit
    src = _write_csv(tmp_path / 'ms.csv', 'time,p_head [MPa]', rows)
    with pytest.raises(
        DaqImportError,
        match=r"^\S*ms.csv: column 'p_head \[MPa\]': implied sample rate 20 Hz \(time column 'time' read "
        r'in s '
        r'\(no unit: --time-unit\)\) is below 1000 Hz for a piezoelectric chamber-pressure record; check the '
        r'time unit \(--time-unit ms or us\) or pass --allow-low-rate$',
    ):
        import_source(src, tmp_path / 'bad')
    ch = bag_io.read_channels(import_source(src, tmp_path / 'ok', ImportOptions(time_unit='ms')))['p_head']
    assert ch.sample_rate == pytest.approx(RATE, rel=1e-6)
    low = import_source(src, tmp_path / 'low', ImportOptions(allow_low_rate=True))
    assert bag_io.read_channels(low)['p_head'].sample_rate == pytest.approx(20.0, rel=1e-6)
    src2 = _write_csv(tmp_path / 'c.csv', 'time [s],p_head [MPa]', _csv_rows(_pressure_mpa()))
    with pytest.raises(
        DaqImportError, match=r"time column 'time \[s\]': header unit s contradicts --time-unit ms"
    ):
        import_source(src2, tmp_path / 'c', ImportOptions(time_unit='ms'))
    # an unrecognised time column name with --time-column: its _ms suffix is still the unit
    src3 = _write_csv(tmp_path / 'd.csv', 'stamp_ms,p_head [MPa]', rows)
    ch = bag_io.read_channels(import_source(src3, tmp_path / 'd', ImportOptions(time_column='stamp_ms')))[
        'p_head'
    ]
    assert ch.sample_rate == pytest.approx(RATE, rel=1e-6)


def test_time_column_is_not_a_pressure_channel_with_unit(tmp_path):
    src = _write_csv(tmp_path / 't.csv', 'time_ms,p', _csv_rows(_pressure_mpa(), t_scale=1e3))
    assert set(bag_io.read_channels(import_source(src, tmp_path / 'bag', ImportOptions(unit='MPa')))) == {'p'}


def test_psi_label_on_kpa_values_is_refused(tmp_path):
    src = _write_csv(tmp_path / 'psi.csv', 't,p_head [psi]', _csv_rows(_pressure_mpa() * 1e3 + 4000.0))
    with pytest.raises(
        DaqImportError,
        match=r"column 'p_head \[psi\]': implausible pressure: peak 11\d\d\d.\d+ psi = 7\.\d+e\+07 Pa, "
        r'outside '
        r'1e\+03\.\.6e\+07 Pa for a motor record; did you mean --unit kPa\? \(or --no-plausibility\)$',
    ):
        import_source(src, tmp_path / 'bag')


def test_latin1_read_with_a_note_and_binary_refused(tmp_path, capsys):
    src = tmp_path / 'lat.csv'
    text = '# Prüfstand 3, 23 °C\nt,p_head [MPa]\n' + '\n'.join(_csv_rows(_pressure_mpa())) + '\n'
    src.write_bytes(text.encode('latin-1'))
    assert main([str(src), '-o', str(tmp_path / 'bag'), '-q']) == 0
    assert capsys.readouterr().out.startswith(f'note: {src}: not UTF-8 (byte 4): read as Latin-1\n')
    binary = tmp_path / 'u16.csv'
    binary.write_bytes('t,p\n0,1\n'.encode('utf-16'))
    with pytest.raises(
        DaqImportError,
        match=r'^\S*u16.csv: not a text table \(NUL byte at offset 3: binary or UTF-16\); export it as CSV '
        r'text$',
    ):
        import_source(binary, tmp_path / 'b2')


def test_finished_bag_file_is_named_after_the_bag_and_leftovers_are_cleaned(tmp_path):
    from srm_analysis.report import find_runs

    left = tmp_path / '.old.importing-999999999'  # a killed import (no such process)
    (left / 'old').mkdir(parents=True)
    (left / 'old' / 'metadata.yaml').write_text('x')
    alive = tmp_path / f'.busy.importing-{os.getppid()}'  # a running import: kept
    alive.mkdir()
    src = _write_csv(tmp_path / 'run.csv', 't,p_head [MPa]', _csv_rows(_pressure_mpa()))
    out = import_source(src, tmp_path / 'run1')
    assert sorted(p.name for p in out.iterdir()) == ['metadata.yaml', 'run1.mcap']
    assert 'importing' not in (out / 'metadata.yaml').read_text()
    assert not left.exists() and alive.exists()
    assert find_runs([tmp_path]) == [out]  # hidden directories are not runs
