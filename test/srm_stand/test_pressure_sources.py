"""Standard-message pressure bags (FluidPressure per sample, Float64/Float32MultiArray blocks,
Float64) read as blocks and analysed directly, with the same events as the canonical bag."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from srm_stand.bag_io import Channel, typestore, write_canonical_bag
from srm_stand.pressure_sources import (
    PressureSourceError,
    check_pressure_unit,
    choose_pressure_topic,
    iter_pressure_blocks,
    read_pressure_channels,
)

FS = 5000.0


def _channel() -> Channel:
    """1.2 s at 5 kHz: plateau 8 MPa with a 260 Hz, 8 % zone from 0.5 to 0.8 s."""
    t = np.arange(round(1.2 * FS)) / FS
    p = 8e6 * np.clip(t / 0.05, 0, 1) * np.clip((1.18 - t) / 0.1, 0, 1) + 1e5
    on = (t >= 0.5) & (t < 0.8)
    x = p + on * 0.5 * 0.08 * p * np.sin(2 * np.pi * 260.0 * t)
    x += np.random.default_rng(4).normal(0.0, 5e3, t.size)
    return Channel('p_head', 'head_end', 'pressure', 'Pa', FS, 1_700_000_000_000_000_000, x)


def _write(
    path: Path, kind: str, ch: Channel, *, topic: str = '/chamber/pressure', extra: tuple = ()
) -> Path:
    from rosbags.rosbag2 import Writer

    ts = typestore()
    T = ts.types

    def header(ns: int, frame: str) -> object:
        return T['std_msgs/msg/Header'](
            stamp=T['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9), frame_id=frame
        )

    with Writer(path, version=9) as w:
        msgtype = {
            'fluid': 'sensor_msgs/msg/FluidPressure',
            'f64': 'std_msgs/msg/Float64',
            'a64': 'std_msgs/msg/Float64MultiArray',
            'a32': 'std_msgs/msg/Float32MultiArray',
        }[kind]
        conn = w.add_connection(topic, msgtype, typestore=ts)
        for other_topic, other_type in extra:
            w.add_connection(other_topic, other_type, typestore=ts)
        period = 1e9 / ch.sample_rate
        if kind in ('fluid', 'f64'):
            for k, v in enumerate(ch.samples):
                ns = ch.t0_ns + round(k * period)
                if kind == 'fluid':
                    msg = T[msgtype](header=header(ns, 'head_end'), fluid_pressure=float(v), variance=0.0)
                else:
                    msg = T[msgtype](data=float(v) / 1e6)  # MPa
                w.write(conn, ns, ts.serialize_cdr(msg, msgtype))
        else:
            layout = T['std_msgs/msg/MultiArrayLayout'](dim=[], data_offset=0)
            dtype = np.float64 if kind == 'a64' else np.float32
            for a in range(0, len(ch.samples), 50):
                data = (ch.samples[a : a + 50] / 1e3).astype(dtype)  # kPa
                ns = ch.t0_ns + round((a + 50) * period)
                w.write(conn, ns, ts.serialize_cdr(T[msgtype](layout=layout, data=data), msgtype))
    return path


@pytest.fixture(scope='module')
def ch() -> Channel:
    return _channel()


@pytest.fixture(scope='module')
def canonical(ch, tmp_path_factory):
    from srm_analysis.cli import analyze_bag

    bag = write_canonical_bag(tmp_path_factory.mktemp('can') / 'bag', [ch])
    return analyze_bag(bag, reference='none')['sensors']['p_head']


@pytest.mark.parametrize(('kind', 'unit'), [('fluid', 'Pa'), ('f64', 'MPa'), ('a64', 'kPa'), ('a32', 'kPa')])
def test_standard_message_bags_give_the_canonical_events(ch, canonical, tmp_path, kind, unit):
    from srm_analysis.cli import analyze_bag

    bag = _write(tmp_path / kind, kind, ch)
    s = analyze_bag(bag, reference='none', unit=unit)
    sid = '/chamber/pressure:head_end' if kind == 'fluid' else '/chamber/pressure'
    got = s['sensors'][sid]
    assert got['sample_rate'] == pytest.approx(FS)
    assert s['source'].startswith('/chamber/pressure [')
    assert len(got['events']) == len(canonical['events']) == 1
    e, c = got['events'][0], canonical['events'][0]
    tol = 1e-3 if kind != 'a32' else 5e-3  # float32 samples
    for k in ('start', 'end', 'peak_amplitude_ratio', 'median_frequency', 'growth_rate'):
        assert e[k] == pytest.approx(c[k], rel=tol, abs=1e-6), k


def test_fluid_pressure_keeps_frame_id_and_finds_gaps(ch, tmp_path):
    short = Channel(ch.sensor_id, ch.frame_id, ch.quantity, ch.unit, FS, ch.t0_ns, ch.samples[:3000])
    bag = _write(tmp_path / 'fp', 'fluid', short)
    chans = read_pressure_channels(bag)
    (c,) = chans.values()
    assert c.sensor_id == '/chamber/pressure:head_end' and c.frame_id == 'head_end'
    np.testing.assert_allclose(c.samples, short.samples)
    blocks = list(iter_pressure_blocks(bag))
    assert all(b.sample_rate == FS for b in blocks)
    assert blocks[0].first_index == 0 and blocks[-1].end_index == 3000


def test_topic_choice_and_its_errors(tmp_path):
    bag = Path('b')
    fp, f64 = 'sensor_msgs/msg/FluidPressure', 'std_msgs/msg/Float64'
    assert choose_pressure_topic(bag, {'/p': fp, '/rosout': 'rcl_interfaces/msg/Log'}).topic == '/p'
    assert choose_pressure_topic(bag, {'/x': f64, '/chamber_pressure': f64}).topic == '/chamber_pressure'
    with pytest.raises(
        PressureSourceError,
        match=r'^b: several pressure-like topics \(/a \[sensor_msgs/msg/FluidPressure\], /b '
        r'\[sensor_msgs/msg/FluidPressure\]\); choose one with --topic$',
    ):
        choose_pressure_topic(bag, {'/a': fp, '/b': fp})
    with pytest.raises(PressureSourceError, match=r"^b: no topic '/q' \(topics: /a\)$"):
        choose_pressure_topic(bag, {'/a': fp}, '/q')
    with pytest.raises(
        PressureSourceError, match=r'^b: topic /s is std_msgs/msg/String, not a pressure type \('
    ):
        choose_pressure_topic(bag, {'/s': 'std_msgs/msg/String'}, '/s')
    with pytest.raises(
        PressureSourceError, match=r'^b: no pressure topic \(no srm_interfaces/msg/SampleBlock'
    ):
        choose_pressure_topic(bag, {'/s': 'std_msgs/msg/String'})


def test_srm_analyze_asks_for_the_topic_in_one_line(ch, tmp_path, capsys):
    from srm_analysis.cli import analyze_main

    short = Channel(ch.sensor_id, ch.frame_id, ch.quantity, ch.unit, FS, ch.t0_ns, ch.samples[:500])
    bag = _write(tmp_path / 'two', 'fluid', short, extra=(('/other', 'sensor_msgs/msg/FluidPressure'),))
    assert analyze_main([str(bag)]) == 1
    err = capsys.readouterr().err
    assert err == (
        f'srm analyze: {bag}: several pressure-like topics '
        '(/chamber/pressure [sensor_msgs/msg/FluidPressure], /other [sensor_msgs/msg/FluidPressure]); '
        'choose one with --topic\n'
    )
    assert analyze_main([str(bag), '--topic', '/chamber/pressure', '--sample-rate', '5000']) == 0
    out = capsys.readouterr().out
    assert 'source: /chamber/pressure [sensor_msgs/msg/FluidPressure] (given; sample rate from given' in out


def test_srm_report_reads_a_fluid_pressure_bag(ch, tmp_path):
    from srm_analysis.report import make_report

    bag = _write(tmp_path / 'fp', 'fluid', ch)
    page = make_report(bag, tmp_path / 'out', offline_flight=False).read_text()
    assert (
        'pressure read from standard messages (srm_stand.pressure_sources): /chamber/pressure:head_end'
        in page
    )
    assert 'id="fig-timeline"' in page


@pytest.mark.parametrize(('kind', 'unit', 'unit_factor'), [('fluid', 'Pa', 1.0), ('a64', 'Pa', 1e3),
                                                      ('a64', 'kPa', 1.0)])
def test_replay_bag_plays_standard_pressure_as_sample_blocks(ch, tmp_path, kind, unit, unit_factor):
    """srm play / srm run: the replay reads such a bag with SampleBlocks on /stand/pressure/block."""
    from srm_stand.bag_io import PRESSURE_BLOCK_TOPIC, SAMPLE_BLOCK_TYPE
    from srm_stand.replay import ReplayBag, decode_block

    short = Channel(ch.sensor_id, ch.frame_id, ch.quantity, ch.unit, FS, ch.t0_ns, ch.samples[:2000])
    bag = _write(tmp_path / kind, kind, short)
    with ReplayBag(bag, pressure_unit=unit) as rb:
        assert rb.topics[PRESSURE_BLOCK_TOPIC].msgtype == SAMPLE_BLOCK_TYPE
        msgs = list(rb.messages())
        blocks = [decode_block(m.raw) for m in msgs if m.topic == PRESSURE_BLOCK_TOPIC]
        assert [m.log_ns for m in msgs] == sorted(m.log_ns for m in msgs)
        assert any(m.topic == '/chamber/pressure' for m in msgs)  # the recorded topic still plays
        got = np.concatenate([b.samples for b in blocks])
        # a64 is kPa and carries no unit: read as Pa (the replay's default; 8 MPa as 8 kPa is still
        # in the plausible range), 1e-3 of the value; with pressure_unit kPa, the value
        np.testing.assert_allclose(got * unit_factor, short.samples, rtol=1e-12)
        assert [b.first_index for b in blocks] == list(np.cumsum([0] + [b.samples.size for b in blocks[:-1]]))
        assert blocks[0].sample_rate == pytest.approx(FS)
        later = [
            decode_block(m.raw)
            for m in rb.messages(start_ns=msgs[len(msgs) // 2].log_ns)
            if m.topic == PRESSURE_BLOCK_TOPIC
        ]
        assert later and later[0].first_index > 0  # a seek keeps the record's indices


@pytest.mark.parametrize(
    ('peak', 'unit', 'said', 'fits'),
    [(8.1, 'pa', 'peak 8\\.1 Pa = 8\\.1 Pa', 'MPa'), (8e8, 'bar', 'peak 8000 bar = 8e\\+08 Pa', 'kPa')],
)
def test_pressure_unit_plausibility_messages(peak, unit, said, fits):
    """The one-line refusal: topic, peak in the declared unit and in Pa, the range, the fitting unit."""
    check_pressure_unit(8e6, unit='MPa', where='b: topic /p')  # plausible: no error
    name = unit if unit != 'pa' else 'Pa'
    with pytest.raises(
        PressureSourceError,
        match=rf'^b: topic /p: implausible pressure for --pressure-unit {name}: {said}, '
        rf'outside 1e\+03\.\.6e\+07 Pa for a motor record; did you mean --pressure-unit {fits}\? '
        r'\(or --no-plausibility\)$',
    ):
        check_pressure_unit(peak, unit=unit, where='b: topic /p')
    with pytest.raises(PressureSourceError, match=r'6e\+07 Pa for a motor record \(or X\)$'):
        check_pressure_unit(0.0, unit='Pa', where='b', flag='F', override='X')  # nothing fits: no hint


def test_srm_analyze_refuses_values_implausible_for_the_pressure_unit(ch, tmp_path, capsys):
    """A Float64 topic in MPa analysed as Pa (the default) or kPa data as bar: one line, exit 1."""
    from srm_analysis.cli import analyze_bag, analyze_main

    f64 = _write(tmp_path / 'f64', 'f64', ch)  # MPa values
    assert analyze_main([str(f64), '-q']) == 1
    err = capsys.readouterr().err
    peak = np.abs(ch.samples).max() / 1e6
    assert err == (
        f'srm analyze: {f64}: topic /chamber/pressure: implausible pressure for --pressure-unit Pa: '
        f'peak {peak:.6g} Pa = {peak:.6g} Pa, outside 1e+03..6e+07 Pa for a motor record; '
        'did you mean --pressure-unit MPa? (or --no-plausibility)\n'
    )
    assert analyze_main([str(f64), '-q', '--pressure-unit', 'MPa']) == 0
    assert 'read as MPa (--pressure-unit)' in capsys.readouterr().out
    a64 = _write(tmp_path / 'a64', 'a64', ch)  # kPa values declared as bar: too high at ignition
    with pytest.raises(
        PressureSourceError,
        match=r'topic /chamber/pressure: implausible pressure for --pressure-unit bar: peak .* bar = .* Pa, '
        r'outside 1e\+03\.\.6e\+07 Pa for a motor record; did you mean --pressure-unit kPa\?',
    ):
        analyze_bag(a64, reference='none', unit='bar')
    with pytest.raises(PressureSourceError, match=r"unknown --pressure-unit 'atm' \(use Pa, kPa, MPa, bar"):
        analyze_bag(a64, reference='none', unit='atm')
    # --no-plausibility: analysed as told (MPa numbers as Pa: no ignition, nothing analysable)
    s = analyze_bag(f64, reference='none', plausibility=False)
    assert s['sensors']['/chamber/pressure']['events'] == []
    # FluidPressure is Pa by definition: another unit is refused, its values are not checked
    fluid = _write(tmp_path / 'fluid', 'fluid', ch)
    with pytest.raises(PressureSourceError, match=r'FluidPressure is in Pa by definition, --pressure-unit'):
        analyze_bag(fluid, reference='none', unit='MPa')


def test_srm_report_and_replay_take_the_pressure_unit(ch, tmp_path, capsys):
    from srm_analysis.report import main as report_main
    from srm_analysis.report import make_report
    from srm_stand.errors import ReplayError
    from srm_stand.replay import ReplayBag

    f64 = _write(tmp_path / 'f64', 'f64', ch)
    assert report_main([str(f64), '-q', '--no-flight', '-o', str(tmp_path / 'r1')]) == 1
    assert 'implausible pressure for --pressure-unit Pa' in capsys.readouterr().err
    page = make_report(f64, tmp_path / 'r2', offline_flight=False, pressure_unit='MPa').read_text()
    assert 'id="fig-timeline"' in page
    short = Channel(ch.sensor_id, ch.frame_id, ch.quantity, ch.unit, FS, ch.t0_ns, ch.samples[:2000])
    a64 = _write(tmp_path / 'a64', 'a64', short)
    with pytest.raises(
        ReplayError,
        match=r'topic /chamber/pressure: implausible pressure for pressure_unit bar: .*did you mean '
        r'pressure_unit kPa\? \(or pressure_plausibility:=false; srm run: --pressure-unit, '
        r'--no-plausibility\)$',
    ):
        ReplayBag(a64, pressure_unit='bar')
    with pytest.raises(ReplayError, match=r"unknown pressure_unit 'atm'"):
        ReplayBag(a64, pressure_unit='atm')
    with ReplayBag(a64, pressure_unit='bar', pressure_plausibility=False) as rb:
        assert rb._std is not None and rb._std.factor == 1e5


def test_srm_run_analyses_a_standard_message_bag_and_passes_the_pressure_unit(ch, tmp_path):
    """srm run: the replay turns the numeric topic into SampleBlocks, so the analysis node runs."""
    from srm_stand import launcher

    short = Channel(ch.sensor_id, ch.frame_id, ch.quantity, ch.unit, FS, ch.t0_ns, ch.samples[:500])
    bag = _write(tmp_path / 'a64', 'a64', short, topic='/chamber/pressure')
    args = launcher._parser('srm run').parse_args(
        ['--bag', str(bag), '--no-record', '--pressure-unit', 'kPa', '--no-plausibility']
    )
    notes: list[str] = []
    specs = {s.name: s for s in launcher._build(args, None, notes)}
    assert 'analysis' in specs, notes
    assert not any('nothing for the analysis node' in n for n in notes)
    argv = specs['replay'].ros_args
    i = argv.index('pressure_unit:=kPa')
    assert argv[i - 1] == '-p' and argv[argv.index('pressure_plausibility:=false') - 1] == '-p'
