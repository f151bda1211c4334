"""Analyzer: block-size independence, events, and every bad-input case."""

from __future__ import annotations

import numpy as np
import pytest
from analysis_synth import FS, block, blocks, channel

from srm_analysis.detection import FLAG_GAP, FLAG_SENSOR_FAULT, FLAG_TRANSIENT, PERTURBED
from srm_analysis.errors import AnalysisConfigError
from srm_analysis.pipeline import AnalysisConfig, Analyzer, build_reference
from srm_analysis.smoothing import ModelReference

FIELDS = (
    'time',
    'stamp_ns',
    'level',
    'flags',
    'dominant_frequency',
    'dominant_amplitude',
    'amplitude_ratio',
    'peak_to_peak',
    'rms',
    'mean_pressure',
    'dc_shift',
)


def table(statuses, fields=FIELDS):
    return np.array([[getattr(s, f) for f in fields] for s in statuses if s.frame_index >= 0], dtype=float)


@pytest.fixture(scope='module')
def ch():
    return channel()


@pytest.fixture(scope='module')
def clean(ch):
    an = Analyzer(reference=ModelReference(p_eq=1e7), modes=[260.0, 520.0])
    res = an.feed_many(blocks(ch, 200))
    res.events += an.finish()
    return an, res


def test_event_on_a_known_zone(clean):
    an, res = clean
    assert not res.notices
    assert len(res.events) == 1
    ev = res.events[0]
    assert ev.level == PERTURBED
    assert 0.75 < ev.start < 0.85 and 1.25 < ev.end < 1.4
    assert ev.peak_frequency == pytest.approx(260.0, abs=0.5 * FS / 4096)
    assert ev.peak_amplitude_ratio == pytest.approx(0.04, rel=0.15)  # p2p includes the noise
    assert ev.nearest_mode == 1
    s = an.summary()['sensors']['p_head']
    assert s['max_amplitude_ratio'] == pytest.approx(ev.peak_amplitude_ratio)
    assert abs(s['max_dc_shift_relative']) < 0.01
    # ignition and tail-off are TRANSIENT, not events
    st = [x for x in res.statuses if x.frame_index >= 0]
    assert st[0].flags & FLAG_TRANSIENT and st[-1].flags & FLAG_TRANSIENT
    hop = 1024 / FS
    np.testing.assert_allclose(np.diff([x.time for x in st]), hop)
    assert st[0].time == pytest.approx(2048 / FS)


@pytest.mark.parametrize('size', [1, 37, 1024, 100_000])
def test_results_do_not_depend_on_block_boundaries(ch, clean, size):
    an = Analyzer(reference=ModelReference(p_eq=1e7), modes=[260.0, 520.0])
    bl = blocks(ch, size)
    if size == 1:  # single samples for a stretch, then normal blocks
        first = [block(i, ch.samples[i : i + 1], t0_ns=ch.t0_ns) for i in range(6000)]
        bl = first + [
            block(i, ch.samples[i : i + 200], t0_ns=ch.t0_ns) for i in range(6000, len(ch.samples), 200)
        ]
    res = an.feed_many(bl)
    np.testing.assert_allclose(
        table(res.statuses, FIELDS[2:]), table(clean[1].statuses, FIELDS[2:]), rtol=1e-12, atol=1e-6
    )
    np.testing.assert_allclose(
        table(res.statuses, FIELDS[:2]), table(clean[1].statuses, FIELDS[:2]), atol=1.0
    )


def _fresh_from(ch, start):
    an = Analyzer(reference=ModelReference(p_eq=1e7))
    res = an.feed_many(
        block(i, ch.samples[i : i + 200], t0_ns=ch.t0_ns) for i in range(start, len(ch.samples), 200)
    )
    return table(res.statuses, ('time', 'amplitude_ratio', 'mean_pressure', 'dominant_frequency'))


@pytest.mark.parametrize('bad', [np.nan, np.inf, -np.inf, 1e12, -5e7])
def test_invalid_samples_flag_fault_stay_out_and_recover(ch, bad):
    x = ch.samples.copy()
    x[10_050] = bad
    an = Analyzer(reference=ModelReference(p_eq=1e7))
    res = an.feed_many(block(i, x[i : i + 200], t0_ns=ch.t0_ns) for i in range(0, len(x), 200))
    assert any('1 invalid sample(s)' in n for n in res.notices)
    faults = [s for s in res.statuses if s.frame_index < 0]
    assert len(faults) == 1 and faults[0].flags & FLAG_SENSOR_FAULT
    frames = [s for s in res.statuses if s.frame_index >= 0]
    # no frame contains the bad sample
    for s in frames:
        centre = round(s.time * FS)
        assert not centre - 2048 <= 10_050 < centre + 2048
    assert all(np.isfinite([s.mean_pressure, s.amplitude_ratio]).all() for s in frames)
    after = [s for s in frames if s.time > 10_050 / FS]
    assert after[0].flags & FLAG_SENSOR_FAULT and not after[1].flags & FLAG_SENSOR_FAULT
    # later results equal those of an analyzer started after the bad sample: nothing poisoned
    ref = _fresh_from(ch, 10_051)
    got = table(after, ('time', 'amplitude_ratio', 'mean_pressure', 'dominant_frequency'))
    np.testing.assert_allclose(got, ref, rtol=1e-12)
    assert an.summary()['sensors']['p_head']['counts']['invalid_samples'] == 1


def test_fault_flag_goes_to_the_first_frame_after_the_bad_sample_not_before(ch):
    x = ch.samples.copy()
    # in the block [20_400, 20_600), whose clean prefix completes frame 16 (ends at 20_480)
    x[20_550] = np.nan
    an = Analyzer(reference=ModelReference(p_eq=1e7))
    res = an.feed_many(block(i, x[i : i + 200], t0_ns=ch.t0_ns) for i in range(0, len(x), 200))
    frames = [s for s in res.statuses if s.frame_index >= 0]
    before = [s for s in frames if s.time < 20_550 / FS]
    assert before[-1].frame_index == 16 and not before[-1].flags & FLAG_SENSOR_FAULT
    flagged = [s for s in frames if s.flags & FLAG_SENSOR_FAULT]
    assert len(flagged) == 1 and flagged[0].time > 20_550 / FS
    assert flagged[0] is next(s for s in frames if s.time > 20_550 / FS)


def test_gap_is_reported_and_restarts_the_window(ch):
    bl = blocks(ch, 200)
    del bl[50]
    an = Analyzer()
    res = an.feed_many(bl)
    assert any('gap of 200 samples (10.0 ms) before index 10200; window restarts' in n for n in res.notices)
    gaps = [s for s in res.statuses if s.flags & FLAG_GAP]
    assert len(gaps) == 1 and gaps[0].time == pytest.approx(10200 / FS)
    frames = [s for s in res.statuses if s.frame_index >= 0 and s.time > 0.5]
    assert frames[0].time == pytest.approx((10200 + 2048) / FS)
    assert an.summary()['sensors']['p_head']['counts']['missing_samples'] == 200


def test_duplicates_overlaps_and_out_of_order_blocks_are_dropped(ch, clean):
    bl = blocks(ch, 200)
    noisy = []
    for i, b in enumerate(bl):
        noisy.append(b)
        if i % 17 == 3:
            noisy.append(b)  # duplicate
        if i % 23 == 5 and i + 1 < len(bl):  # overlapping: half of this block plus the next
            nxt = bl[i + 1]
            noisy.append(
                block(b.first_index + 100, np.concatenate([b.samples[100:], nxt.samples]), t0_ns=ch.t0_ns)
            )
    an = Analyzer(reference=ModelReference(p_eq=1e7), modes=[260.0, 520.0])
    res = an.feed_many(noisy)
    assert any('duplicate or out-of-order block' in n for n in res.notices)
    np.testing.assert_allclose(
        table(res.statuses, FIELDS[2:]), table(clean[1].statuses, FIELDS[2:]), rtol=1e-12, atol=1e-6
    )
    counts = an.summary()['sensors']['p_head']['counts']
    assert counts['duplicates'] > 0 and counts['overlaps'] > 0
    # swapped pair: the later one makes a gap, the earlier one is then dropped
    swapped = [*bl[:60], bl[61], bl[60], *bl[62:]]
    res2 = Analyzer().feed_many(swapped)
    assert any('gap of 200 samples' in n for n in res2.notices)
    assert any('duplicate or out-of-order block at index 12000' in n for n in res2.notices)


def test_sample_rate_change_restarts_at_the_new_rate(ch):
    bl = blocks(ch, 200)[:100]
    x = ch.samples[20000:30000:2]
    res_an = Analyzer()
    res = res_an.feed_many(bl + [block(10000 + i, x[i : i + 100], fs=10000.0) for i in range(0, len(x), 100)])
    assert any(
        'sample rate changed from 20000 to 10000 Hz at index 10000; analysis restarts' in n
        for n in res.notices
    )
    late = [s for s in res.statuses if s.frame_index >= 0 and s.sample_rate == 10000.0]
    # the window is a duration (204.8 ms): the same 4.88 Hz bins at the new rate
    assert late and late[0].bin_spacing == pytest.approx(10000 / 2048)
    assert late[0].time == pytest.approx((10000 + 1024) / 10000)
    assert all(np.isfinite(s.mean_pressure) for s in late)


def test_new_record_when_the_index_jumps_back(ch):
    an = Analyzer()
    res = an.feed_many(blocks(ch, 200)[:110] + blocks(channel(zones=((0.5, 1.0, 260.0, 0.06),)), 200))
    res.events += an.finish()
    assert any('first_index jumped back from 22000 to 0; new record' in n for n in res.notices)
    assert an.summary()['sensors']['p_head']['counts']['new_records'] == 1
    assert [e.close_reason for e in res.events] == ['new_record', 'level']
    assert 0.45 < res.events[1].start < 0.6


def test_malformed_blocks_never_raise():
    import dataclasses

    an = Analyzer()
    res = an.feed(dataclasses.replace(block(0, np.ones(10)), sample_rate=0.0))
    assert res.notices == ['p_head: block at index 0 has sample_rate 0.0; ignored']
    assert an.feed(block(0, np.empty(0))).statuses == []
    res = an.feed(block(0, np.ones(10), fs=30.0))  # Nyquist below the 20 Hz band-pass edge
    assert any('cannot analyse at 30 Hz' in n and 'bandpass_low 20 Hz' in n for n in res.notices)
    assert Analyzer().feed(block(0, np.ones((3, 4)))).notices == []


def test_a_block_whose_index_overflows_is_rejected_and_the_sensor_recovers(ch):
    an = Analyzer()
    # first_index is uint64 on the wire: a corrupt 2^64 - 5000 cannot be mixed with int64 frame indices
    res = an.feed(block(2**64 - 5000, ch.samples[20_000:25_000]))
    assert len(res.notices) == 1
    assert res.notices[0].startswith(f'p_head: block at index {2**64 - 5000} rejected (OverflowError')
    res = an.feed_many(blocks(ch, 200))
    frames = [s for s in res.statuses if s.frame_index >= 0]
    assert frames and all(np.isfinite(s.mean_pressure) for s in frames)


def test_two_sensors_are_independent(ch):
    other = channel(sensor_id='p_aft', zones=())
    an = Analyzer()
    res = an.feed_many([b for pair in zip(blocks(ch), blocks(other), strict=True) for b in pair])
    res.events += an.finish()
    assert {e.sensor_id for e in res.events} == {'p_head'}
    assert sorted(an.sensors) == ['p_aft', 'p_head']


def test_reference_bag_and_errors(tmp_path, ch):
    from srm_stand.bag_io import write_canonical_bag

    bag = write_canonical_bag(tmp_path / 'nominal', [channel(zones=())])
    ref, notes = build_reference('bag', reference_bag=str(bag))
    assert not notes and ref.kind == 'bag'
    an = Analyzer(reference=ref)
    an.feed_many(blocks(ch))
    assert abs(an.summary()['sensors']['p_head']['max_dc_shift_relative']) < 0.01
    assert build_reference('model', motor='', grain_temperature=float('nan'))[0] is None
    ref, notes = build_reference('bag', reference_bag=str(tmp_path / 'nope'))
    assert ref is None and 'bag not found' in notes[0]
    with pytest.raises(AnalysisConfigError, match=r"reference must be 'model', 'bag' or 'none', got 'x'"):
        build_reference('x')
    with pytest.raises(AnalysisConfigError, match=r"reference 'bag' needs the reference_bag parameter"):
        build_reference('bag')


@pytest.mark.parametrize(
    ('values', 'match'),
    [
        ({'nosuch': 1}, r'unknown analysis parameter\(s\): nosuch'),
        ({'hop': -1}, r'hop must be an integer in \[0, 4194304\] samples'),
        ({'window_duration': 0.0}, r'window_duration must be in \[0.001, 60\] s, got 0.0'),
        ({'hop_duration': 0.5}, r'hop_duration must be in \[0.0001 s, window 0.2048 s\], got 0.5'),
        ({'band_low': 2000.0}, r'band_low/band_high must satisfy 0 <= low < high'),
        ({'smoothing_mode': 'x'}, r"smoothing_mode must be 'centred' or 'causal', got 'x'"),
        ({'valid_min': 1e9}, r'valid_min must be below valid_max'),
        ({'n_modes': 0}, r'n_modes must be in \[1, 50\], got 0'),
        ({'amplitude_window': float('inf')}, r'amplitude_window must be finite, got inf'),
        ({'band_high': float('inf')}, r'band_high must be finite, got inf'),
        ({'smoothing_sigma': float('inf')}, r'smoothing_sigma must be finite, got inf'),
    ],
)
def test_config_errors(values, match):
    with pytest.raises(AnalysisConfigError, match=match):
        AnalysisConfig.from_mapping(values)


def test_settings_that_cannot_be_met_fall_back_with_a_notice():
    cfg, notes = AnalysisConfig(smoothing_sigma=0.05, amplitude_window=0.5).for_rate(FS)
    assert notes == [
        'smoothing_sigma 0.05 s: kernel (+-4 sigma) exceeds the 0.2048 s window at 20000 Hz; using 0.02559 s',
        'amplitude_window 0.5 s exceeds the 0.2048 s window at 20000 Hz; using 0.2048 s',
    ]
    assert cfg.smoothing_sigma == pytest.approx(2047 / 80000)
    assert cfg.amplitude_window == pytest.approx(0.2048)
    cfg, notes = AnalysisConfig().for_rate(2000.0)
    assert notes == [
        'bandpass_high 1500 Hz is above 0.45 fs at 2000 Hz; using 900 Hz',
        'band_high 1500 Hz is above 0.45 fs at 2000 Hz; using 900 Hz',
    ]
    with pytest.raises(AnalysisConfigError, match=r'bandpass_low 20 Hz is not below 0.45 fs = 13.5 Hz at 30'):
        AnalysisConfig().for_rate(30.0)
    with pytest.raises(AnalysisConfigError, match=r'window 0.001 s is 10 samples at 10000 Hz \(at least 16'):
        AnalysisConfig(window_duration=0.001, hop_duration=0.0005).for_rate(1e4)


def test_causal_smoothing_mode(ch):
    an = Analyzer(AnalysisConfig(smoothing_mode='causal'))
    res = an.feed_many(blocks(ch))
    st = [s for s in res.statuses if s.frame_index >= 0 and 0.5 < s.time < 1.5]
    assert all(abs(s.mean_pressure / 1e7 - 1) < 0.01 for s in st)


def test_overpressure_flag_from_the_peak_sample(ch):
    from srm_analysis.detection import FLAG_OVERPRESSURE

    x = ch.samples.copy()
    x[20_000] = 25e6  # one sample above 20 MPa, in range (not a fault)
    res = Analyzer().feed_many(block(i, x[i : i + 200], t0_ns=ch.t0_ns) for i in range(0, len(x), 200))
    flagged = [s for s in res.statuses if s.flags & FLAG_OVERPRESSURE]
    assert flagged
    for s in flagged:  # only frames whose amplitude window (rounded to 12.8 ms segments) holds it
        assert abs(s.time - 1.0) <= 0.05 + 0.0128
    near = [s for s in res.statuses if s.frame_index >= 0 and abs(s.time - 1.0) < 0.04]
    assert near and all(s.flags & FLAG_OVERPRESSURE for s in near)
    high = channel(p0=21e6, zones=())
    res = Analyzer().feed_many(blocks(high))
    assert all(s.flags & FLAG_OVERPRESSURE for s in res.statuses if s.armed)
