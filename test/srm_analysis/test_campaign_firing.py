"""The per-firing campaign task: a good firing's row, and a row with the reason for each bad bag."""

from __future__ import annotations

import math
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from srm_analysis.campaign_firing import action_time, plateau_pressure, summarise_firing
from srm_stand import ballistics
from srm_stand.bag_io import Channel, FiringInfo, read_channels, write_canonical_bag
from srm_stand.synthetic_campaign import campaign_scenarios, write_campaign

ROOT = Path(__file__).resolve().parents[2]
EXTERNAL = ROOT.parent / 'shared' / 'external' / 'rosbag2'


@pytest.fixture(scope='module')
def firings(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp('firings')
    plans = campaign_scenarios(temperatures=[233.0, 288.0], propellants=['dbp01'], seed=300)
    bags, errors = write_campaign(plans, out, jobs=1)
    assert not errors
    return {b.name: b for b in bags}


def test_row_of_a_violent_firing(firings: dict[str, Path]):
    bag = firings['sprm01_dbp01_233K_r00']
    row = summarise_firing(bag)
    assert row['status'] == 'ok' and row['verify'] == 'ok' and row['reason'] == ''
    assert (row['motor'], row['propellant'], row['grain_temperature'], row['kn']) == (
        'sprm01',
        'dbp01',
        233.0,
        335.14,
    )
    assert row['verdict'] == 'UNSTABLE' and row['n_events'] >= 1
    worst = max(row['events'], key=lambda e: e['peak_amplitude_ratio'])
    f1 = float(
        ballistics.axial_mode_frequencies(
            ballistics.load_motor('sprm01'), ballistics.load_propellant('dbp01'), 1
        )[0]
    )
    assert abs(worst['median_frequency'] - f1) < 5.0 and worst['nearest_mode'] == 1
    assert worst['max_dc_shift_relative'] > 0.1  # the zone's mean-pressure shift
    # the plateau is the equilibrium pressure with the gas-density term, not the shifted zone
    p_eq = float(
        ballistics.equilibrium_pressure(
            ballistics.load_motor('sprm01'), ballistics.load_propellant('dbp01'), T_i=233.0
        )
    )
    assert abs(row['plateau_pressure'] / p_eq - 1) < 1e-3
    assert row['peak_pressure'] > 1.2 * row['plateau_pressure']
    # action time and impulse against the thrust channel / ballistics
    ch = read_channels(bag)
    assert 1.0 < row['action_time'] < ch['p_head'].duration
    thrust = ch['thrust']
    assert (
        abs(row['total_impulse'] - np.nansum(thrust.samples) / thrust.sample_rate)
        < 0.01 * row['total_impulse']
    )
    assert row['range_45deg'] > row['range_20deg'] > 1000.0


def test_plateau_leaves_out_the_events_and_their_shift():
    t = np.arange(0.0256, 2.0, 0.0512)  # frame times (hop 1024 at 20 kHz)
    base = 1e7 * np.clip(np.minimum(t / 0.15, (2.0 - t) / 0.15), 0.0, 1.0)  # ignition, plateau, tail-off
    shift = np.where(t < 0.8, 0.0, 0.3 * np.exp(-np.maximum(t - 1.1, 0.0) / 0.08))  # +30 %, slow decay
    mean = base * (1.0 + shift)
    armed = (t > 0.3) & (t < 1.8)
    events = [{'start': 0.85, 'end': 1.1, 'detect_start': 0.8, 'detect_end': 1.15}]
    p, _, n = plateau_pressure(t, mean, armed, events, guard=0.15)
    assert abs(p / 1e7 - 1.0) < 5e-4 and n >= 5
    # a fixed guard alone would average part of the decaying shift in
    fixed = armed & ((t < 0.8 - 0.15) | (t > 1.15 + 0.15))
    assert mean[fixed].mean() / 1e7 - 1.0 > 2e-3 and fixed.sum() > n
    # the settled plateau before the detection arms (t <= 0.3) counts; the ramps do not
    p_early, _, n_early = plateau_pressure(t, mean, np.zeros_like(armed), events, guard=0.15)
    assert abs(p_early / 1e7 - 1.0) < 1e-3 and n_early > 0
    open_event = [{'start': 0.85, 'end': float('nan')}]  # still open at the end of data
    p2, _, n2 = plateau_pressure(t, mean, armed, open_event, guard=0.15)
    assert abs(p2 / 1e7 - 1.0) < 1e-9 and np.all(t[: n2 + 3] < 0.85)
    p3, std3, n3 = plateau_pressure(t, np.full_like(t, np.nan), armed, [])
    assert math.isnan(p3) and math.isnan(std3) and n3 == 0


def test_action_time_crossings():
    t = np.linspace(0.0, 3.0, 3001)
    p = np.interp(t, [0.0, 0.5, 1.0, 2.0, 2.5, 3.0], [0.0, 0.0, 1e7, 1e7, 0.0, 0.0])
    start, end = action_time(t, p)
    assert abs(start - 0.55) < 1e-9 and abs(end - 2.45) < 1e-9
    assert all(math.isnan(v) for v in action_time(t, np.zeros_like(t)))


def _pressure(samples: np.ndarray, quantity: str = 'pressure') -> Channel:
    return Channel(
        sensor_id='p_head' if quantity == 'pressure' else 'thrust',
        frame_id='x',
        quantity=quantity,
        unit='Pa' if quantity == 'pressure' else 'N',
        sample_rate=10000.0,
        t0_ns=10**18,
        samples=samples,
    )


def test_bad_bags_give_a_row_with_the_reason(firings: dict[str, Path], tmp_path: Path):
    good = firings['sprm01_dbp01_288K_r00']
    cut = tmp_path / 'cut'
    shutil.copytree(good, cut)
    (mcap,) = cut.glob('*.mcap')
    os.truncate(mcap, mcap.stat().st_size // 2)
    row = summarise_firing(cut, elevations=())
    assert row['status'] == 'damaged' and row['verify'] == 'damaged'
    assert row['reason'].startswith(f'{cut}: DAMAGED') and 'cut' in row['reason']

    flipped = tmp_path / 'flipped'
    shutil.copytree(good, flipped)
    (mcap,) = flipped.glob('*.mcap')
    data = bytearray(mcap.read_bytes())
    data[len(data) // 2] ^= 0xFF  # inside a chunk: its CRC no longer matches
    mcap.write_bytes(bytes(data))
    row = summarise_firing(flipped, elevations=())
    assert row['status'] == 'damaged' and 'DAMAGED' in row['reason']

    cold = write_canonical_bag(
        tmp_path / 'cold',
        [_pressure(np.full(20000, 1.013e5))],
        firing=FiringInfo(motor='sprm01', propellant='dbp01', grain_temperature=288.0),
    )
    row = summarise_firing(cold, elevations=())
    assert row['status'] == 'not_a_firing'
    assert 'not a firing: pressure never reaches' in row['reason']

    thrust_only = write_canonical_bag(tmp_path / 'thrust', [_pressure(np.full(5000, 10.0), 'force')])
    row = summarise_firing(thrust_only, elevations=())
    assert row['status'] == 'not_a_firing' and row['reason'].endswith(
        'no pressure channel on /stand/pressure/block'
    )

    row = summarise_firing(tmp_path / 'missing', elevations=())
    assert row['status'] == 'damaged' and row['reason'] == f'{tmp_path / "missing"}: bag not found'

    # no /stand/firing: analysed, but motor, propellant and T_i unknown (it cannot enter a fit)
    p = read_channels(good)['p_head']
    anonymous = write_canonical_bag(tmp_path / 'anonymous', [p])
    row = summarise_firing(anonymous, elevations=())
    assert row['status'] == 'ok' and row['motor'] == '' and math.isnan(row['grain_temperature'])
    assert any('no /stand/firing' in n for n in row['notes'])
    assert math.isfinite(row['plateau_pressure'])


@pytest.mark.skipif(not EXTERNAL.is_dir(), reason='../shared/external/rosbag2 not present (CI provides it)')
def test_real_rosbag2_bags_of_other_data_are_listed():
    for name in ('talker_mcap', 'talker_sqlite3'):
        row = summarise_firing(EXTERNAL / name, elevations=())
        assert row['status'] == 'empty', row
        assert 'no srm_interfaces/msg/SampleBlock' in row['reason']


def _bag_with_extra(path: Path, channel: Channel, topic: str, msgtype: str, payload: bytes) -> Path:
    """A pressure channel plus one message of ``msgtype`` whose bytes do not decode (CRCs good)."""
    from srm_stand.bag_io import (
        PRESSURE_BLOCK_TOPIC,
        SAMPLE_BLOCK_TYPE,
        block_to_msg,
        split_blocks,
        typestore,
    )
    from srm_stand.recorder import BagRecorder

    ts = typestore()
    with BagRecorder(path, compression='none', file_name=f'{path.name}.mcap') as rec:
        pid = rec.add_topic(PRESSURE_BLOCK_TOPIC, SAMPLE_BLOCK_TYPE)
        xid = rec.add_topic(topic, msgtype)
        for b in split_blocks(channel, 200):
            rec.write(pid, b.available_ns, ts.serialize_cdr(block_to_msg(b), SAMPLE_BLOCK_TYPE))
        rec.write(xid, channel.t0_ns + 10**9, payload)
    return path


def test_other_topics_that_do_not_decode_leave_the_firing_usable(firings: dict[str, Path], tmp_path: Path):
    p = read_channels(firings['sprm01_dbp01_288K_r00'])['p_head']
    junk = b'\x00\x01\x00\x00' + b'\xff' * 7  # CDR header, then too few bytes for the message
    other = _bag_with_extra(
        tmp_path / 'other', p, '/analysis/events', 'srm_interfaces/msg/InstabilityEvent', junk
    )
    row = summarise_firing(other, elevations=())
    assert row['status'] == 'ok' and row['verify'] == 'partial'
    assert (
        'other topics damaged' in row['verify_detail']
        and 'InstabilityEvent does not decode' in row['verify_detail']
    )
    assert math.isfinite(row['plateau_pressure'])
    # a SampleBlock that does not decode is the firing's own data: damaged
    bad = _bag_with_extra(
        tmp_path / 'bad', p, '/stand/pressure/block', 'srm_interfaces/msg/SampleBlock', junk
    )
    row = summarise_firing(bad, elevations=())
    assert row['status'] == 'damaged' and 'SampleBlock' in row['reason']


def test_an_imported_lab_recording_at_another_rate(tmp_path: Path):
    """A CSV in bar with a time column in ms at 50 kHz, imported by srm import (not our generator)."""
    from srm_stand.daq_import import main as import_main

    fs = 50000.0
    t = np.arange(round(1.6 * fs)) / fs
    plateau_bar = 95.0
    p = np.interp(t, [0.0, 0.05, 0.15, 1.35, 1.5, 1.6], [1.0, 1.0, plateau_bar, plateau_bar, 1.0, 1.0])
    p = p + np.random.default_rng(7).normal(0.0, 0.05, t.size)
    csv = tmp_path / 'lab.csv'
    with csv.open('w') as f:
        f.write('time [ms],p_chamber [bar]\n')
        f.writelines(f'{1e3 * a:.5f},{b:.4f}\n' for a, b in zip(t, p, strict=True))
    out = tmp_path / 'lab_bag'
    args = [
        str(csv),
        '-o',
        str(out),
        '--motor',
        'sprm01',
        '--propellant',
        'dbp02',
        '--grain-temperature',
        '300',
    ]
    assert import_main([*args, '-q']) == 0
    row = summarise_firing(out, elevations=())
    assert row['status'] == 'ok' and row['verify'] == 'ok', row['reason']
    assert row['sample_rate'] == pytest.approx(fs) and (row['motor'], row['propellant']) == (
        'sprm01',
        'dbp02',
    )
    assert row['grain_temperature'] == 300.0 and row['verdict'] == 'STABLE'
    assert abs(row['plateau_pressure'] / (plateau_bar * 1e5) - 1) < 1e-3
    level = 0.1 * plateau_bar  # 10 % crossings of the two ramps
    start = 0.05 + 0.10 * (level - 1.0) / (plateau_bar - 1.0)
    end = 1.35 + 0.15 * (plateau_bar - level) / (plateau_bar - 1.0)
    assert abs(row['action_time'] - (end - start)) < 0.004
    assert math.isnan(row['total_impulse']) and any('no thrust channel' in n for n in row['notes'])
