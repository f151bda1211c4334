"""Dominant mode: sub-bin frequency, amplitude from the PSD; predicted axial modes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from srm_analysis.errors import AnalysisConfigError, AnalysisReferenceError
from srm_analysis.modes import (
    ModeTracker,
    dominant_mode,
    nearest_mode,
    predicted_axial_modes,
)
from srm_analysis.spectra import StftConfig, StreamingSTFT

FS = 20000.0


@pytest.mark.parametrize('window', ['hann', 'hamming', 'blackman'])
def test_tones_in_noise_frequency_within_half_bin_amplitude_within_2_percent(window):
    rng = np.random.default_rng(7)
    stft = StreamingSTFT(StftConfig(window=window), FS)
    lobe = 2 if window != 'blackman' else 3
    n = np.arange(4096)
    for f0 in rng.uniform(25.0, 1450.0, 60):
        amp = rng.uniform(1e4, 5e5)
        x = 1e7 + 3e3 * n / FS + amp * np.sin(2 * np.pi * f0 * n / FS + rng.uniform(0, 2 * np.pi))
        x += 0.05 * amp * rng.standard_normal(n.size)
        f, a = dominant_mode(
            stft.psd(x[None]), bin_spacing=stft.bin_spacing, band=(15.0, 1500.0), lobe_bins=lobe
        )
        assert abs(f[0] - f0) < 0.5 * stft.bin_spacing
        assert a[0] == pytest.approx(amp, rel=0.02)


def test_sub_bin_interpolation_beats_the_bin_centre():
    stft = StreamingSTFT(StftConfig(), FS)
    n = np.arange(4096)
    f0 = 260.0 + 0.37 * stft.bin_spacing
    x = 1e5 * np.sin(2 * np.pi * f0 * n / FS)
    fg, _ = dominant_mode(stft.psd(x[None]), bin_spacing=stft.bin_spacing, band=(15, 1500))
    fn, _ = dominant_mode(
        stft.psd(x[None]), bin_spacing=stft.bin_spacing, band=(15, 1500), interpolation='none'
    )
    assert abs(fg[0] - f0) < 0.05 * stft.bin_spacing < abs(fn[0] - f0)


def test_band_and_interpolation_errors():
    psd = np.ones((1, 2049))
    with pytest.raises(
        AnalysisConfigError, match=r'band 10-11 Hz holds no interior bin at 4.88281 Hz spacing'
    ):
        dominant_mode(psd, bin_spacing=20000 / 4096, band=(10.0, 11.0))
    with pytest.raises(
        AnalysisConfigError, match=r"interpolation must be gaussian, quadratic or none, got 'cubic'"
    ):
        dominant_mode(psd, bin_spacing=5.0, band=(10.0, 1000.0), interpolation='cubic')


def test_axial_modes_from_the_data_files(tmp_path):
    from srm_stand import ballistics

    shipped = predicted_axial_modes('sprm01', n_modes=4)
    # f_k = k a / (2 L) with a = sqrt(gamma R_u T_c / M) of DBP-01 and L = 1.920 m
    a = np.sqrt(1.22 * 8.314462618 * 2500.0 / 0.0255)
    np.testing.assert_allclose(shipped, np.arange(1, 5) * a / (2 * 1.920), rtol=1e-9)
    np.testing.assert_array_equal(
        shipped, ballistics.axial_mode_frequencies(ballistics.load_motor('sprm01'),
                                                   ballistics.load_propellant('dbp01'), k_max=4))
    # an edited copy of the motor (half the chamber length) doubles every mode
    text = Path(ballistics.load_motor('sprm01').path).read_text().replace('length: 1.920 ', 'length: 0.960 ')
    (tmp_path / 'short.yaml').write_text(text)
    np.testing.assert_allclose(predicted_axial_modes(tmp_path / 'short.yaml', 'dbp01', n_modes=4),
                               2 * shipped, rtol=1e-12)
    assert nearest_mode(530.0, shipped) == (2, pytest.approx(shipped[1]))
    assert nearest_mode(float('nan'), shipped)[0] == 0


def test_axial_mode_errors(tmp_path):
    with pytest.raises(AnalysisReferenceError, match=r"unknown motor 'nosuchmotor'"):
        predicted_axial_modes('nosuchmotor')
    with pytest.raises(AnalysisReferenceError, match=r"unknown propellant 'nosuchprop'"):
        predicted_axial_modes('sprm01', 'nosuchprop')
    broken = tmp_path / 'broken.yaml'
    broken.write_text('name: broken\nchamber: {}\n')
    with pytest.raises(AnalysisReferenceError, match=r'broken.yaml'):
        predicted_axial_modes(broken, 'dbp01')


def test_mode_tracker_splits_on_jumps():
    tr = ModeTracker(tolerance=10.0)
    for i in range(5):
        tr.update(i * 0.05, 48.0 + i, 1e5)
    for i in range(5, 9):
        tr.update(i * 0.05, 260.0, 2e5 + i)
    tr.update(0.5, float('nan'), 0.0)
    tracks = tr.tracks()
    assert len(tracks) == 2
    assert tracks[0]['mean_frequency'] == pytest.approx(50.0)
    assert tracks[1]['peak_amplitude'] == pytest.approx(2e5 + 8)
    assert tracks[1]['start'] == pytest.approx(0.25) and tracks[1]['end'] == pytest.approx(0.4)


def test_mode_tracker_summary_mid_record_does_not_split_the_open_track():
    tr = ModeTracker(tolerance=10.0)
    for i in range(4):
        tr.update(i * 0.05, 260.0, 1e5)
    mid = tr.tracks()  # e.g. a summary taken while the record goes on
    assert len(mid) == 1 and mid[0]['end'] == pytest.approx(0.15)
    for i in range(4, 8):
        tr.update(i * 0.05, 261.0, 1e5)
    tracks = tr.tracks()
    assert len(tracks) == 1
    assert tracks[0]['start'] == pytest.approx(0.0) and tracks[0]['end'] == pytest.approx(0.35)


@pytest.mark.parametrize('seed', range(6))
def test_mode_tracker_batches_equal_frame_by_frame(seed):
    # random walks and jumps, invalid frames (NaN, weak), ties, random batch cuts: the same
    # tracks as update() frame by frame
    rng = np.random.default_rng(seed)
    n = 3000
    f = np.where(rng.random(n) < 0.3, rng.uniform(20, 1500, n), 260.0 + np.cumsum(rng.normal(0, 4, n)))
    f[rng.random(n) < 0.05] = np.nan
    a = np.round(rng.uniform(0, 10, n))  # many equal amplitudes
    t = np.arange(n) * 0.05
    one = ModeTracker(tolerance=10.0, min_amplitude=1.0, max_tracks=8)
    for args in zip(t, f, a, strict=True):
        one.update(*map(float, args))
    batched = ModeTracker(tolerance=10.0, min_amplitude=1.0, max_tracks=8)
    cuts = np.sort(rng.choice(np.arange(1, n), 60, replace=False))
    cuts = np.sort(np.concatenate((cuts, cuts[::3] + 1, cuts[::5] + 2)))  # batches of 1 and 2 too
    for sl in np.split(np.arange(n), cuts):
        batched.update_batch(t[sl], f[sl], a[sl])
        if rng.random() < 0.2:
            batched.update_batch(t[:0], f[:0], a[:0])  # empty batches change nothing
    want, got = one.tracks(), batched.tracks()
    assert len(got) == len(want) == 8
    assert got == want  # exactly: sums in the same order, so blocks do not change a digit


def test_dominant_mode_from_the_band_bins_only_equals_the_full_psd():
    from srm_analysis.modes import mode_bins

    rng = np.random.default_rng(3)
    stft = StreamingSTFT(StftConfig(), FS)
    t = np.arange(4096 + 7 * 1024) / FS
    x = 1e7 + 3e4 * rng.standard_normal(t.size) + 2e5 * np.sin(2 * np.pi * 263.3 * t)
    frames = np.lib.stride_tricks.sliding_window_view(x, 4096)[::1024]
    full = stft.psd(frames)
    for band, lobe in (((15.0, 1500.0), 2), ((0.0, 30.0), 3), ((9000.0, 10000.0), 0)):
        sl = mode_bins(stft.nbins, bin_spacing=stft.bin_spacing, band=band, lobe_bins=lobe)
        part = stft.psd_bins(frames, sl)
        # the window as a frequency-domain convolution on the kept bins: equal to rounding
        np.testing.assert_allclose(part, full[:, sl], rtol=1e-10, atol=1e-14 * full.max())
        kw = {'bin_spacing': stft.bin_spacing, 'band': band, 'lobe_bins': lobe}
        got = dominant_mode(part, first_bin=sl.start, nbins=stft.nbins, **kw)
        ref = dominant_mode(full, **kw)
        np.testing.assert_allclose(got[0], ref[0], rtol=1e-12)
        np.testing.assert_allclose(got[1], ref[1], rtol=1e-9)
    with pytest.raises(ValueError, match=r'psd holds bins 4\.\.309, the band needs 2\.\.309'):
        dominant_mode(
            full[:, 4:310], first_bin=4, nbins=stft.nbins, bin_spacing=stft.bin_spacing, band=(15, 1500)
        )

