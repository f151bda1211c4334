"""``srm report``: pages from a raw canonical bag and from a recorded run, checked in headless Chromium."""

from __future__ import annotations

import csv
import dataclasses
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from _chromium import chromium_path, render

from srm_analysis.errors import ReportError
from srm_analysis.report import find_runs, load_run, main, make_report
from srm_stand.bag_io import (
    PRESSURE_BLOCK_TOPIC,
    SAMPLE_BLOCK_TYPE,
    Channel,
    FiringInfo,
    block_to_msg,
    split_blocks,
    typestore,
    write_canonical_bag,
)

FS = 20000.0
ROOT = Path(__file__).resolve().parents[2]
FIRING = FiringInfo(motor='sprm01', propellant='dbp01', grain_temperature=233.0, scenario='report-test')


def _pressure(seconds: float = 2.0, *, tone: tuple[float, float, float] = (0.8, 1.3, 0.08)) -> Channel:
    """6 MPa plateau with ramps; a 520 Hz tone of p2p/p_mean ``tone[2]`` between tone[0] and tone[1] s."""
    t = np.arange(round(seconds * FS)) / FS
    mean = 6e6 * np.clip(np.minimum(t / 0.1, (seconds - t) / 0.1), 0.0, 1.0) + 1e5
    start, end, ratio = tone
    on = (t >= start) & (t < end)
    p = mean + on * 0.5 * ratio * mean * np.sin(2 * np.pi * 520.0 * t)
    p += np.random.default_rng(1).normal(0.0, 2e3, t.size)
    return Channel(
        sensor_id='p_head',
        frame_id='head_end',
        quantity='pressure',
        unit='Pa',
        sample_rate=FS,
        t0_ns=1_000_000_000,
        samples=p,
    )


@pytest.fixture(scope='module')
def raw_bag(tmp_path_factory) -> Path:
    return write_canonical_bag(tmp_path_factory.mktemp('raw') / 'firing', [_pressure()], firing=FIRING)


@pytest.fixture(scope='module')
def raw_report(raw_bag: Path, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp('raw_out') / 'report'
    assert main([str(raw_bag), '-o', str(out), '--quiet', '--no-flight']) == 0
    return out


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def test_raw_bag_is_analysed_offline(raw_report: Path):
    page = (raw_report / 'report.html').read_text()
    assert 'computed offline here with srm_analysis.pipeline.Analyzer' in page
    for stem in ('pressure', 'pressure_detail', 'spectrogram', 'timeline', 'response'):
        assert (raw_report / f'{stem}.png').stat().st_size > 1000
        assert (raw_report / f'{stem}.csv').is_file()
        assert f'id="fig-{stem}"' in page
    events = _rows(raw_report / 'events.csv')
    assert len(events) == 1
    e = events[0]
    assert int(e['level']) == 2  # 8 % p2p: UNSTABLE
    assert 0.75 < float(e['start']) < 0.95 and 1.2 < float(e['end']) < 1.45
    assert abs(float(e['peak_frequency']) - 520.0) < 5.0
    assert abs(float(e['peak_amplitude_ratio']) - 0.08) < 0.01
    p = _rows(raw_report / 'pressure.csv')
    plateau = [float(r['p_mean_Pa']) for r in p if 0.3 < float(r['t_s']) < 0.7]
    assert abs(np.mean(plateau) - 6.1e6) < 2e4  # smoothed mean follows the plateau
    assert 'offline trajectory disabled by --no-flight' in page  # degraded section says why
    assert 'id="fig-l_star"' in page and 'The 150 is read in inches (3.81 m)' in page
    assert 'L* below the limit at a very low grain temperature (233 K)' in page
    lstar = _rows(raw_report / 'l_star.csv')
    assert 2.7 < float(lstar[0]['l_star_m']) < 2.9 and float(lstar[-1]['l_star_m']) > 7.0
    assert e['mode_kind'] == 'axial' and int(e['nearest_mode']) == 2  # 520 Hz: f_2 of SPRM-01
    assert '<script' not in page and 'http://' not in page and 'https://' not in page  # self-contained


def _recorded_run(path: Path) -> Path:
    """A run as the main command records it: pressure blocks plus analysis and flight topics."""
    from rosbags.rosbag2 import Writer

    ts = typestore()
    T = ts.types
    ch = _pressure(tone=(0.0, 0.0, 0.0))

    def header(t: float) -> object:
        ns = ch.t0_ns + round(t * 1e9)
        return T['std_msgs/msg/Header'](
            stamp=T['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9), frame_id=''
        )

    with Writer(path, version=9) as w:
        c_block = w.add_connection(PRESSURE_BLOCK_TOPIC, SAMPLE_BLOCK_TYPE, typestore=ts)
        for b in split_blocks(ch, 200):
            w.write(c_block, b.available_ns, ts.serialize_cdr(block_to_msg(b), SAMPLE_BLOCK_TYPE))
        c_st = w.add_connection('/analysis/status', 'srm_interfaces/msg/InstabilityStatus', typestore=ts)
        for k, t in enumerate(np.arange(0.2, 1.8, 0.05)):
            level = 1 if 0.9 <= t < 1.1 else 0
            msg = T['srm_interfaces/msg/InstabilityStatus'](
                header=header(t),
                sensor_id='p_head',
                frame_index=k,
                time=float(t),
                level=level,
                flags=0,
                dominant_frequency=300.0,
                dominant_amplitude=1e4,
                amplitude_ratio=0.03 if level else 0.005,
                peak_to_peak=2e5,
                rms=5e4,
                mean_pressure=6.1e6,
                reference_pressure=6.0e6,
                dc_shift=1e5,
                dc_shift_relative=1 / 60,
                nearest_mode=1,
                nearest_mode_frequency=260.0,
                armed=True,
            )
            w.write(
                c_st, ch.t0_ns + round(t * 1e9), ts.serialize_cdr(msg, 'srm_interfaces/msg/InstabilityStatus')
            )
        c_ev = w.add_connection('/analysis/events', 'srm_interfaces/msg/InstabilityEvent', typestore=ts)
        ev = T['srm_interfaces/msg/InstabilityEvent'](
            header=header(1.1),
            sensor_id='p_head',
            event_id=7,
            level=1,
            start=0.9,
            end=1.1,
            start_stamp=header(0.9).stamp,
            end_stamp=header(1.1).stamp,
            peak_amplitude_ratio=0.031,
            peak_time=1.0,
            peak_frequency=301.0,
            peak_to_peak=1.9e5,
            mean_pressure_at_peak=6.1e6,
            median_frequency=300.0,
            max_dc_shift=1e5,
            max_dc_shift_relative=1 / 60,
            nearest_mode=1,
            nearest_mode_frequency=260.0,
            flags=0,
            frames=4,
            close_reason='level',
            edge_method='envelope',
            edge_threshold=0.02,
            detect_start=0.88,
            detect_end=1.15,
            growth_rate=80.0,
            decay_rate=60.0,
            limit_amplitude_ratio=0.03,
            frequency_drift=0.0,
            mode_kind='unidentified',
        )
        w.write(c_ev, ch.t0_ns + 1_100_000_000, ts.serialize_cdr(ev, 'srm_interfaces/msg/InstabilityEvent'))
        c_fl = w.add_connection('/flight/state', 'srm_interfaces/msg/FlightState', typestore=ts)
        for t in np.linspace(0.0, 10.0, 101):
            msg = T['srm_interfaces/msg/FlightState'](
                header=header(t),
                phase=1,
                t=float(t),
                x=100.0 * t,
                y=50.0 * t - 4.9 * t * t,
                v=120.0,
                mach=0.35,
                alpha=0.01 * np.exp(-t),
                omega=0.0,
                phi=0.7,
                theta=0.69,
                mass=30.0,
                thrust=0.0,
            )
            w.write(c_fl, ch.t0_ns + round(t * 1e9), ts.serialize_cdr(msg, 'srm_interfaces/msg/FlightState'))
        c_sum = w.add_connection('/flight/summary', 'srm_interfaces/msg/FlightSummary', typestore=ts)
        summary_type = T['srm_interfaces/msg/FlightSummary']
        # fields appended to FlightSummary since (status, periods, dispersion): zero values
        zero = {'float': 0.0, 'int': 0, 'bool': False, 'str': ''}
        later = {f.name: zero[f.type] for f in dataclasses.fields(summary_type) if f.type in zero}
        summ = summary_type(
            **{
                **later,
                **dict(
                    header=header(2.0),
                    elevation=0.785,
                    range=1000.0,
                    apogee=127.0,
                    burnout_speed=300.0,
                    burnout_time=1.5,
                    max_alpha=0.01,
                    flight_time=10.0,
                    rail_exit_speed=30.0,
                    rail_exit_time=0.1,
                    total_impulse=1e4,
                    statically_stable=True,
                    has_reference=True,
                    d_range=-80.0,
                    d_apogee=0.0,
                    d_burnout_speed=0.0,
                    d_max_alpha=0.0,
                    d_flight_time=0.0,
                    d_rail_exit_speed=0.0,
                    rocket='r127',
                    thrust_source='/stand/thrust',
                    reference_source='nominal',
                ),
            }
        )
        w.write(c_sum, ch.t0_ns + 2_000_000_000, ts.serialize_cdr(summ, 'srm_interfaces/msg/FlightSummary'))
    return path


def test_recorded_run_uses_its_topics(tmp_path: Path):
    run_dir = _recorded_run(tmp_path / 'run')
    run = load_run(run_dir)
    assert run.analysis_source == 'recorded' and run.flight_source == 'recorded'
    assert len(run.status['time']) == 32 and run.events[0]['event_id'] == 7
    out = tmp_path / 'out'
    assert main([str(run_dir), '-o', str(out), '--quiet']) == 0
    page = (out / 'report.html').read_text()
    assert 'computed offline' not in page
    ev = _rows(out / 'events.csv')
    assert [(r['event_id'], r['peak_frequency']) for r in ev] == [('7', '301.0')]
    traj = _rows(out / 'trajectory.csv')
    assert len(traj) == 101 and float(traj[-1]['x']) == pytest.approx(1000.0)
    assert _rows(out / 'range.csv') == [
        {'case': 'nominal', 'range_m': '1080.0'},
        {'case': 'this_run', 'range_m': '1000.0'},
    ]
    assert 'no /stand/firing message' in page and 'Section not available: no operating point' in page


def test_several_runs_in_parallel(raw_bag: Path, tmp_path: Path, capsys):
    runs = tmp_path / 'runs'
    runs.mkdir()
    for name in ('a', 'b'):
        shutil.copytree(raw_bag, runs / name)
    assert find_runs([runs]) == [runs / 'a', runs / 'b']
    # not --quiet, but stderr is not a terminal here: no progress bar either
    assert main([str(runs), '-o', str(tmp_path / 'out'), '--no-flight', '--jobs', '2']) == 0
    captured = capsys.readouterr()
    assert captured.err == ''
    printed = captured.out.split()
    assert printed == [
        str(tmp_path / 'out' / 'a' / 'report.html'),
        str(tmp_path / 'out' / 'b' / 'report.html'),
    ]


def test_errors(tmp_path: Path, capsys):
    with pytest.raises(ReportError, match='nothing: run not found'):
        find_runs([tmp_path / 'nothing'])
    (tmp_path / 'empty').mkdir()
    with pytest.raises(ReportError, match='empty: not a bag directory and holds no bag'):
        find_runs([tmp_path / 'empty'])
    assert main([str(tmp_path / 'empty'), '--quiet']) == 1
    assert 'srm report: ' in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([str(tmp_path), '--elevation', '95'])
    thrust_only = write_canonical_bag(
        tmp_path / 'thrust_only',
        [
            Channel(
                sensor_id='thrust',
                frame_id='',
                quantity='force',
                unit='N',
                sample_rate=FS,
                t0_ns=0,
                samples=np.ones(2000),
            )
        ],
    )
    with pytest.raises(
        ReportError,
        match=r'thrust_only: no FluidPressure, .* and no pressure channel on /stand/pressure/block$',
    ):
        load_run(thrust_only)


def test_no_response_operating_point_for_a_run_that_never_burned(tmp_path: Path):
    from srm_analysis.report import RunData, fig_response

    n = 40
    run = RunData(
        path=tmp_path / 'cold', firing=FiringInfo(motor='sprm01', propellant='dbp01', grain_temperature=288.0)
    )
    run.status = {
        'armed': np.zeros(n, dtype=bool),
        'mean_pressure': np.linspace(500.0, 2e3, n),  # sensor offset only: p_mean ~ 0
        'amplitude_ratio': np.full(n, 0.5),
        'dominant_frequency': np.full(n, 260.0),
    }
    with pytest.raises(ReportError, match='no operating point'):
        fig_response(run, tmp_path)


# CI installs Chromium (.ci/run): there a missing browser is a failure, not a skip.
@pytest.mark.skipif(
    chromium_path() is None and not os.environ.get('CI'),
    reason='chromium not installed (apt-get install chromium)',
)
@pytest.mark.timeout(120)
def test_page_renders_in_headless_chromium(raw_report: Path, tmp_path: Path):
    # the checker itself must see a broken figure and a console error
    bad = tmp_path / 'bad.html'
    bad.write_text(
        '<html><body><img alt="x" src="data:image/png;base64,AAAA">'
        '<script>console.error("boom")</script></body></html>'
    )
    seen = render(bad)
    assert seen['images'][0][2] == 0 and 'boom' in seen['errors']
    shot = tmp_path / 'shot.png'
    result = render(raw_report / 'report.html', screenshot=shot)
    assert len(result['images']) == 6  # with the L* figure
    assert all(complete and w > 0 and h > 0 for _, complete, w, h in result['images']), result['images']
    assert result['errors'] == []
    assert shot.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    docs_shot = ROOT / 'docs' / 'report_screenshot.png'
    if not docs_shot.exists():  # kept under docs/ (refresh: delete it and rerun this test)
        shutil.copyfile(shot, docs_shot)


def _run_on_pty(argv: list[str]) -> str:
    """Run ``srm report`` with stdout/stderr on a 120-column pseudo-terminal; everything it printed."""
    import sys

    from term_util import run_on_pty

    code, out = run_on_pty([sys.executable, '-m', 'srm_analysis.report', *argv])
    assert code == 0, out
    return out


def test_progress_bar_on_a_terminal_only(raw_bag: Path, tmp_path: Path):
    shown = _run_on_pty([str(raw_bag), '-o', str(tmp_path / 'a'), '--no-flight'])
    assert 'step/s' in shown and '/8' in shown and 'spectrum' in shown
    quiet = _run_on_pty([str(raw_bag), '-o', str(tmp_path / 'b'), '--no-flight', '--quiet'])
    assert 'step' not in quiet and quiet.strip() == str(tmp_path / 'b' / 'report.html')


def test_flight_note_says_the_thrust_was_derived_from_pressure(raw_bag: Path, tmp_path: Path):
    page = make_report(raw_bag, tmp_path / 'fly').read_text()  # the bag has no thrust channel
    assert 'no thrust channel: trajectory computed offline with srm_flight from a thrust derived from' in page
    assert 'computed offline from its thrust' not in page


def test_run_recorded_with_older_message_definitions_reports(tmp_path: Path):
    """A run recorded before fields were appended to FlightSummary (critical/pitch periods,
    dispersion: the definition before they were added) and to SampleBlock (here: a writer
    whose SampleBlock carries one more trailing field) decodes with the schemas it carries."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from srm_stand.bag_io import interface_definitions

    fs_name = 'srm_interfaces/msg/FlightSummary'
    text = interface_definitions()[fs_name]
    old_fs = text[: text.index('float64 critical_period')]          # as recorded before the append
    other_sb = interface_definitions()[SAMPLE_BLOCK_TYPE] + '\nfloat64 gain\n'
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(old_fs, fs_name) | get_types_from_msg(other_sb, SAMPLE_BLOCK_TYPE))
    T = store.types
    ch = _pressure()
    bag = tmp_path / 'old_run'
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c_block = w.add_connection(PRESSURE_BLOCK_TOPIC, SAMPLE_BLOCK_TYPE, typestore=store)
        for b in split_blocks(ch, 200):
            m = block_to_msg(b)
            stamp = T['builtin_interfaces/msg/Time'](sec=m.header.stamp.sec, nanosec=m.header.stamp.nanosec)
            old = T[SAMPLE_BLOCK_TYPE](
                header=T['std_msgs/msg/Header'](stamp=stamp, frame_id=m.header.frame_id),
                sensor_id=m.sensor_id, quantity=m.quantity, unit=m.unit,
                sample_rate=m.sample_rate, first_index=m.first_index, samples=m.samples, gain=1.0)
            w.write(c_block, b.available_ns, store.serialize_cdr(old, SAMPLE_BLOCK_TYPE))
        c_fs = w.add_connection('/flight/summary', fs_name, typestore=store)
        fields = {n: 0.0 for n in T[fs_name].__dataclass_fields__ if n != 'header'}
        fields |= {'range': 21608.3, 'apogee': 7400.0, 'statically_stable': True, 'has_reference': False,
                   'rocket': 'r127', 'thrust_source': 'old', 'reference_source': '', 'status': 0,
                   'status_reason': ''}
        msg = T[fs_name](header=T['std_msgs/msg/Header'](
            stamp=T['builtin_interfaces/msg/Time'](sec=3, nanosec=0), frame_id=''), **fields)
        w.write(c_fs, ch.t0_ns + 2_100_000_000, store.serialize_cdr(msg, fs_name))
    # the check is real: today's definitions cannot decode these bytes
    with pytest.raises(Exception):  # noqa: B017 - rosbags raises its own serde errors
        typestore().deserialize_cdr(store.serialize_cdr(msg, fs_name), fs_name)
    run = load_run(bag)
    assert not [n for n in run.notes if 'reading stopped early' in n], run.notes
    assert run.flight_summary['range'] == 21608.3 and 'critical_period' not in run.flight_summary
    assert np.array_equal(run.channels['p_head'].samples, ch.samples)
    out = tmp_path / 'out'
    assert main([str(bag), '-o', str(out), '--quiet', '--no-flight']) == 0
    assert 'reading stopped early' not in (out / 'report.html').read_text()
