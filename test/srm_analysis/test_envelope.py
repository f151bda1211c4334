"""Time-exact zone edges, growth and decay rates: synthetic envelopes and the same physical
signal at 5-200 kHz through the whole Analyzer.

Signals come from ``srm_stand.acoustics`` (the shipped firings' generator): logistic growth
from ``initial_ptp`` to the limit cycle at ``growth_rate``, hold, exponential decay at
``decay_rate``; the truth (edges) is where its envelope crosses the threshold.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from srm_analysis.envelope import SampleHistory, analyse_event, threshold_crossings
from srm_analysis.pipeline import AnalysisConfig, Analyzer
from srm_analysis.smoothing import smooth_series
from srm_stand.acoustics import OscillationZone, amplitude_envelope, combustion_noise, fluctuation
from srm_stand.bag_io import Channel, split_blocks


def edge_tolerance(f0: float, fs: float) -> float:
    """The issue's targets: max(10 ms, one period) at >= 10 kHz, 20 ms at 5 kHz."""
    return max(0.01, 1.0 / f0) if fs >= 10_000 else 0.02


def truth_edges(zone: OscillationZone, thr: float, t0: float = 0.0) -> tuple[float, float]:
    t = np.arange(0.0, zone.end + 1.0, 1e-5)
    env = amplitude_envelope(t, zone)
    above = np.flatnonzero(env >= thr)
    return float(t[above[0]] + t0), float(t[above[-1]] + t0)


def plateau(fs: float, duration: float, p0: float = 1e7) -> tuple[np.ndarray, np.ndarray]:
    """Times and mean pressure: 50 ms ignition ramp, slow regressive plateau, 100 ms tail-off."""
    t = np.arange(round(duration * fs)) / fs
    p = p0 * (1 + 0.05 * t) * np.clip(t / 0.05, 0, 1) * np.clip((duration - 0.02 - t) / 0.1, 0, 1)
    return t, p


# (frequency Hz, growth 1/s, decay 1/s, limit p2p/mean): rates up to about 2 per Hz of f0 (the
# narrow band around f0 cannot follow an envelope that e-folds in a fraction of a period)
CASES = [
    (30.0, 60.0, 40.0, 0.07),
    (48.0, 90.0, 60.0, 0.07),
    (100.0, 150.0, 80.0, 0.3),
    (260.0, 150.0, 80.0, 0.3),
    (260.0, 80.0, 60.0, 0.07),
    (700.0, 150.0, 80.0, 0.07),
    (2000.0, 300.0, 200.0, 0.3),
]


@pytest.mark.parametrize('fs', [5000.0, 20000.0, 100000.0])
@pytest.mark.parametrize(('f0', 'alpha', 'delta', 'lim'), CASES)
def test_synthetic_envelope_edges_rates_and_frequency(f0, alpha, delta, lim, fs):
    if f0 > 0.2 * fs:
        pytest.skip('frequency above 0.2 fs')
    rng = np.random.default_rng(round(f0 * 7 + fs))
    zone = OscillationZone(
        name='z',
        start=0.4,
        end=0.8,
        limit_ptp=lim,
        initial_ptp=0.002,
        growth_rate=alpha,
        decay_rate=delta,
        mode=None,
        frequency=f0,
    )
    t, p = plateau(fs, 1.4)
    p = np.maximum(p, 1e7)  # the envelope test itself: no ignition
    x = p + fluctuation(t, p, [zone], f_1=260.0)
    x += p * combustion_noise(t.size, sample_rate=fs, rms=0.001, band=(20.0, min(3000.0, 0.4 * fs)), rng=rng)
    x += 0.002 * p * np.sin(2 * np.pi * (2.7 * f0 + 13.0) * t)  # a second, small tone
    thr = 0.05
    res = analyse_event(x, fs=fs, t0=0.0, f0=f0, threshold=thr, mean=smooth_series(x, sigma=0.02, fs=fs))
    start, end = truth_edges(zone, thr)
    tol = edge_tolerance(f0, fs)
    assert abs(res.start - start) <= tol and abs(res.end - end) <= tol, (res.start, start, res.end, end)
    assert res.growth_rate == pytest.approx(alpha, rel=0.10)
    assert res.decay_rate == pytest.approx(delta, rel=0.10)
    assert res.limit_amplitude_ratio == pytest.approx(lim, rel=0.05)
    assert res.frequency == pytest.approx(f0, rel=0.01)
    assert not res.notes


def test_frequency_drift_and_steepened_waveform():
    fs = 20000.0
    zone = OscillationZone(
        name='z',
        start=0.3,
        end=0.9,
        limit_ptp=0.1,
        initial_ptp=0.002,
        growth_rate=90.0,
        decay_rate=60.0,
        mode=None,
        frequency=62.0,
        frequency_end=58.0,
        harmonics=2,
        steepening=0.5,
    )
    t, p = plateau(fs, 1.3)
    p = np.maximum(p, 1e7)
    x = p + fluctuation(t, p, [zone], f_1=260.0)
    res = analyse_event(x, fs=fs, t0=0.0, f0=60.0, threshold=0.05, mean=smooth_series(x, sigma=0.02, fs=fs))
    assert res.frequency_drift == pytest.approx(-4.0 / 0.6, rel=0.15)
    assert res.waveform_factor > 1.05  # harmonics: the waveform's p2p exceeds its fundamental's
    start, end = truth_edges(zone, 0.05)
    assert abs(res.start - start) < 0.017 and abs(res.end - end) < 0.017


def test_an_envelope_below_the_threshold_keeps_the_frame_edges():
    fs = 10000.0
    t = np.arange(10000) / fs
    x = 1e7 + 0.005e7 * np.sin(2 * np.pi * 100 * t)
    res = analyse_event(x, fs=fs, t0=0.0, f0=100.0, threshold=0.05, mean=np.full(t.size, 1e7))
    assert math.isnan(res.start)
    assert len(res.notes) == 1
    assert re.fullmatch(
        r'envelope of the 100.0 Hz oscillation peaks at 0.01\d\d, below the threshold 0.05: zone edges from '
        r'the frames',
        res.notes[0],
    )


def test_threshold_crossings_interpolate_and_clip():
    t = np.arange(6.0)
    r = np.array([0.0, 1.0, 3.0, 3.0, 1.0, 0.0])
    assert threshold_crossings(t, r, 2, 2.0) == (1.5, 3.5, False, False)
    assert threshold_crossings(t, np.full(6, 3.0), 2, 2.0) == (0.0, 5.0, True, True)


def test_sample_history_keeps_the_last_seconds_decimated():
    h = SampleHistory(100_000.0, 0.01)  # 1 ms = 100 samples; decimated by 8 to 12.5 kHz
    assert h.decimation == 8 and h.capacity == 125
    x = np.arange(3000, dtype=float)
    for a in range(0, 3000, 7):  # odd pieces: the carried remainder
        h.push(x[a : a + 7])
    got, t0 = h.get(0.0, 1.0)
    assert got.size == 125 and got[-1] == pytest.approx(np.mean(x[2992:3000]))
    assert t0 == pytest.approx((3000 - 125 * 8 + 3.5) / 100_000.0)
    h.reset(50)
    assert h.get(0.0, 1.0)[0].size == 0


# ------------------------------------------------------------------ the whole analyzer, any rate

ZONES = (
    # an axial-mode zone (UNSTABLE) and a bulk one (UNSTABLE), one after the other
    OscillationZone(
        name='axial',
        start=0.30,
        end=0.62,
        limit_ptp=0.12,
        initial_ptp=0.002,
        growth_rate=150.0,
        decay_rate=80.0,
        mode=None,
        frequency=259.7,
        harmonics=2,
        steepening=0.3,
    ),
    OscillationZone(
        name='bulk',
        start=0.85,
        end=1.20,
        limit_ptp=0.07,
        initial_ptp=0.002,
        growth_rate=90.0,
        decay_rate=60.0,
        mode=None,
        frequency=48.0,
    ),
)
MODES = 259.7 * np.arange(1, 7)


def firing(fs: float, seed: int = 3) -> Channel:
    rng = np.random.default_rng(seed)
    t, p = plateau(fs, 1.6)
    x = p + fluctuation(t, p, ZONES, f_1=259.7)
    x += p * combustion_noise(t.size, sample_rate=fs, rms=0.001, band=(20.0, 0.4 * min(fs, 7500.0)), rng=rng)
    x += 0.002 * p * np.sin(2 * np.pi * 779.1 * t)  # a small third-mode tone throughout
    return Channel('p_head', 'head_end', 'pressure', 'Pa', fs, 0, x)


def analyse(ch: Channel, block: float = 0.01) -> dict:
    an = Analyzer(AnalysisConfig(), modes=MODES, keep_statuses=False)
    for b in split_blocks(ch, max(1, round(block * ch.sample_rate))):
        an.feed(b)
    an.finish()
    return an.summary()['sensors']['p_head']


@pytest.fixture(scope='module')
def at_rates():
    return {fs: analyse(firing(fs)) for fs in (5000.0, 10000.0, 20000.0, 50000.0, 100000.0, 200000.0)}


@pytest.mark.slow
@pytest.mark.parametrize('fs', [5000.0, 10000.0, 20000.0, 50000.0, 100000.0, 200000.0])
def test_the_same_physical_signal_gives_the_same_events_at_any_rate(at_rates, fs):
    s = at_rates[fs]
    assert s['status'] == 'analysed'
    assert s['settings']['window_duration'] == pytest.approx(0.2048, rel=0.02)
    assert s['settings']['hop_duration'] == pytest.approx(0.0512, rel=0.02)
    ev = s['events']
    assert [e['level_name'] for e in ev] == ['UNSTABLE', 'UNSTABLE']
    assert [e['mode_kind'] for e in ev] == ['axial', 'bulk']
    assert [e['nearest_mode'] for e in ev] == [1, 0]
    for e, z in zip(ev, ZONES, strict=True):
        assert e['edge_method'] == 'envelope'
        start, end = truth_edges(z, 0.05)
        tol = edge_tolerance(z.frequency, fs)
        assert abs(e['start'] - start) <= tol and abs(e['end'] - end) <= tol, (
            fs,
            e['start'],
            start,
            e['end'],
            end,
        )
        assert e['median_frequency'] == pytest.approx(z.frequency, abs=2.0)
        assert e['growth_rate'] == pytest.approx(z.growth_rate, rel=0.10)
        assert e['decay_rate'] == pytest.approx(z.decay_rate, rel=0.10)
        assert e['limit_amplitude_ratio'] == pytest.approx(z.limit_ptp, rel=0.05)
    ref = at_rates[20000.0]['events']
    for e, r in zip(ev, ref, strict=True):  # the same numbers as at 20 kHz
        assert e['start'] == pytest.approx(r['start'], abs=0.01)
        assert e['end'] == pytest.approx(r['end'], abs=0.01)
        assert e['peak_amplitude_ratio'] == pytest.approx(r['peak_amplitude_ratio'], rel=0.1)


def test_a_record_shorter_than_the_window_is_analysed_with_a_stated_fallback():
    fs = 20000.0
    t = np.arange(round(0.15 * fs)) / fs
    x = 1e7 + 0.02e7 * np.sin(2 * np.pi * 260 * t)
    an = Analyzer(AnalysisConfig(settle_time=0.0), modes=MODES, keep_statuses=False)
    for b in split_blocks(Channel('p', '', 'pressure', 'Pa', fs, 0, x), 200):
        an.feed(b)
    an.finish()
    s = an.summary()['sensors']['p']
    assert s['status'] == 'analysed'
    assert s['notes'][0] == (
        'p: record of 0.15 s is shorter than the 0.2048 s window: analysed with one 0.15 s window '
        '(6.67 Hz bins; fallback)'
    )
    assert s['max_amplitude_ratio_frequency'] == pytest.approx(260.0, abs=3.5)


def test_a_sensor_that_cannot_be_analysed_says_why():
    an = Analyzer(keep_statuses=False)
    an.feed(split_blocks(Channel('p', '', 'pressure', 'Pa', 30.0, 0, np.ones(100)), 100).__next__())
    an.finish()
    assert an.summary()['sensors']['p']['status'] == (
        'not analysed: cannot analyse at 30 Hz: bandpass_low 20 Hz is not below 0.45 fs = 13.5 Hz at 30 Hz'
    )
