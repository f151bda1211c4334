"""Analyzer.feed_group: the stacked pass over one burst gives what feed gives block by block."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from analysis_synth import block

from srm_analysis import pipeline
from srm_analysis.pipeline import AnalysisConfig, Analyzer
from srm_analysis.smoothing import BandPass, ModelReference


def _pressure(fs: float, seconds: float, *, seed: int, tone: float = 260.0, zone=(0.8, 1.4)) -> np.ndarray:
    """Ignition ramp, 7 MPa plateau, an oscillation zone (an event), noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(round(fs * seconds)) / fs
    p = 7e6 * np.clip((t - 0.02) / 0.05, 0, 1)
    m = (t >= zone[0]) & (t < zone[1])
    p[m] += 0.03 * 7e6 * np.sin(2 * np.pi * tone * t[m])
    return p + rng.normal(0, 2e4, t.size)


def _same(a, b) -> bool:
    """Equal, NaN equal to NaN, arrays element by element, dataclasses field by field."""
    if dataclasses.is_dataclass(a):
        return type(a) is type(b) and all(
            _same(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a)
        )
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return a is not None and b is not None and np.array_equal(a, b, equal_nan=True)
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def _run(rounds, *, group: bool, **kw):
    an = Analyzer(kw.pop('config', None), reference=ModelReference(p_eq=7e6), modes=[260.0, 520.0], **kw)
    out = []
    for blocks in rounds:
        out += an.feed_group(blocks) if group else [an.feed(b) for b in blocks]
    return out, an.finish(), an.summary()


def _check(rounds, **kw):
    serial = _run(rounds, group=False, **kw)
    grouped = _run(rounds, group=True, **kw)
    assert len(serial[0]) == len(grouped[0]) == sum(len(r) for r in rounds)
    for i, (a, b) in enumerate(zip(serial[0], grouped[0], strict=True)):
        assert _same(a.statuses, b.statuses), f'block {i}: statuses differ'
        assert _same(a.events, b.events), f'block {i}: events differ'
        assert a.notices == b.notices, f'block {i}'
    assert _same(serial[1], grouped[1])
    assert _same(serial[2], grouped[2])
    return serial


def _bursts(channels: dict[str, tuple[float, np.ndarray]], seconds_per_block: float, *, t0_ns: int = 0):
    """One round per ``seconds_per_block``: a block of every channel (its own rate)."""
    n_rounds = min(round(len(x) / fs / seconds_per_block) for fs, x in channels.values())
    rounds = []
    for r in range(n_rounds):
        rnd = []
        for sid, (fs, x) in channels.items():
            a, b = round(r * seconds_per_block * fs), round((r + 1) * seconds_per_block * fs)
            rnd.append(block(a, x[a:b], fs=fs, sensor_id=sid, t0_ns=t0_ns))
        rounds.append(rnd)
    return rounds


@pytest.fixture
def spy(monkeypatch):
    """Rows of every frame_arrays call on stacked rows (so that a test sees the grouping happen)."""
    seen: list[int] = []
    real = pipeline._Sensor.frame_arrays

    def frame_arrays(self, raw, bpf, *, spanned):
        if not spanned:
            seen.append(raw.shape[0])
        return real(self, raw, bpf, spanned=spanned)

    monkeypatch.setattr(pipeline._Sensor, 'frame_arrays', frame_arrays)
    return seen


@pytest.fixture
def band_passes(monkeypatch):
    """Rows of every stacked band-pass call (BandPass.many)."""
    seen: list[int] = []
    real = BandPass.many

    def many(filters, rows):
        seen.append(len(filters))
        return real(filters, rows)

    monkeypatch.setattr(BandPass, 'many', staticmethod(many))
    return seen


@pytest.mark.parametrize('keep_psd', [True, False])
def test_eight_channels_at_100khz_as_the_daq_sends_them(spy, band_passes, keep_psd):
    fs = 100e3
    ch = {f'p{c}': (fs, _pressure(fs, 1.6, seed=c)) for c in range(8)}
    serial = _check(_bursts(ch, 0.05), keep_psd=keep_psd)
    assert max(spy) == 8  # the frames of a burst went through one pass
    assert band_passes.count(8) >= 25  # and their band-pass (every burst after the first)
    frames = [s for r in serial[0] for s in r.statuses if s.frame_index >= 0]
    assert len(frames) > 8 * 20 and (frames[0].psd is not None) == keep_psd
    assert {e.sensor_id for e in serial[1]} | {e.sensor_id for r in serial[0] for e in r.events} == set(ch)


def test_statuses_only_without_psd_and_without_statuses(spy):
    fs = 50e3
    ch = {f'p{c}': (fs, _pressure(fs, 1.6, seed=10 + c)) for c in range(3)}
    _check(_bursts(ch, 0.02), keep_statuses=False)
    assert spy and max(spy) == 3


def test_sensors_at_different_rates_and_block_sizes_in_one_burst(spy):
    ch = {
        'a20': (20e3, _pressure(20e3, 1.6, seed=1)),
        'b20': (20e3, _pressure(20e3, 1.6, seed=2)),
        'c50': (50e3, _pressure(50e3, 1.6, seed=3, tone=400.0)),
        'd50': (50e3, _pressure(50e3, 1.6, seed=4)),
        'e200': (200e3, _pressure(200e3, 1.6, seed=5)),
        'f5': (5e3, _pressure(5e3, 1.6, seed=6)),
    }
    # 37 ms rounds: a round completes one frame of some sensors, none or two of others
    _check(_bursts(ch, 0.037))
    assert 2 in spy  # the two sensors at one rate stacked, apart from the others


def test_gaps_faults_rate_changes_duplicates_and_repeated_sensors(spy, band_passes):
    fs = 20e3
    rounds = _bursts({f'p{c}': (fs, _pressure(fs, 1.6, seed=20 + c)) for c in range(4)}, 0.05)
    # p1: 30 ms gap in round 9; p2: NaN and an out-of-range sample in round 12; p3: rate change
    # from round 20 on; p0: round 15's block again in round 16 (a duplicate), and twice in round 25
    g = rounds[9][1]
    rounds[9][1] = dataclasses.replace(g, first_index=g.first_index + 600, samples=g.samples[600:])
    bad = rounds[12][2].samples.copy()
    bad[[17, 400]] = [np.nan, 1e12]
    rounds[12][2] = dataclasses.replace(rounds[12][2], samples=bad)
    for r in range(20, len(rounds)):
        b = rounds[r][3]
        rounds[r][3] = dataclasses.replace(b, sample_rate=25e3)
    rounds[16].append(rounds[15][0])
    rounds[25].insert(1, rounds[25][0])
    serial = _check(rounds)
    notices = [n for r in serial[0] for n in r.notices]
    assert band_passes and max(band_passes) == 4
    assert any('p1: gap of 600 samples' in n for n in notices)
    assert any(n.startswith('p2: 2 invalid sample(s)') for n in notices)
    assert any('p3: sample rate changed from 20000 to 25000 Hz' in n for n in notices)
    assert any('p0: duplicate or out-of-order block' in n for n in notices)
    assert max(spy) == 4


def test_windows_without_overlap(spy):
    fs = 20e3
    # hop = window: stacked rows are then laid out like one span of frames (the stacks are one
    # sample wider); band from 50 Hz: the band-limited PSD's span path
    cfg = AnalysisConfig(window_duration=0.2048, hop_duration=0.2048, band_low=50.0)
    ch = {f'p{c}': (fs, _pressure(fs, 2.0, seed=30 + c)) for c in range(3)}
    _check(_bursts(ch, 0.2048), config=cfg)
    _check(_bursts(ch, 0.2048), config=cfg, keep_psd=True)
    assert max(spy) == 3


def test_a_rejected_block_in_a_burst_costs_only_its_own_frames(spy):
    fs = 20e3
    x = {f'p{c}': _pressure(fs, 1.2, seed=40 + c) for c in range(3)}
    # first round: one 5000-sample block each (one frame: deferred); p1's first_index is a
    # corrupt 2^64 - 5000 (uint64 on the wire), which overflows its frames' int64 indices
    first = [block(0, v[:5000], fs=fs, sensor_id=sid) for sid, v in x.items()]
    first[1] = dataclasses.replace(first[1], first_index=2**64 - 5000)
    rest = [[block(a, v[a : a + 1000], fs=fs, sensor_id=sid) for sid, v in x.items()]
            for a in range(5000, 24000, 1000)]
    serial = _check([first, *rest])
    assert serial[0][1].notices[0].startswith(
        'p1: block at index 18446744073709546616 rejected (OverflowError')
    assert not serial[0][0].notices and not serial[0][2].notices
    assert [s.frame_index for s in serial[0][0].statuses] == [0]
    assert max(spy) == 3
