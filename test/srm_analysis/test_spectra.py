"""Streaming STFT: equality with scipy.signal.ShortTimeFFT whatever the block sizes."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

from srm_analysis.errors import AnalysisConfigError
from srm_analysis.spectra import FrameBuffer, StftConfig, StreamingSTFT, make_window

FS = 20000.0


def _reference(x: np.ndarray, cfg: StftConfig) -> np.ndarray:
    sft = scipy.signal.ShortTimeFFT.from_window(
        cfg.window, FS, cfg.nperseg, cfg.nperseg - cfg.hop, fft_mode='onesided2X', scale_to='psd'
    )
    p1 = (len(x) - cfg.nperseg) // cfg.hop + 1
    if cfg.detrend:
        s = sft.stft_detrend(x, cfg.detrend, p0=0, p1=p1, k_offset=cfg.nperseg // 2)
    else:
        s = sft.stft(x, p0=0, p1=p1, k_offset=cfg.nperseg // 2)
    return s.T


def _split(x: np.ndarray, sizes: list[int]) -> list[np.ndarray]:
    cuts = np.cumsum(sizes)
    return np.split(x, cuts[cuts < len(x)])


@settings(max_examples=40, deadline=None)
@given(
    nperseg=st.integers(16, 700),
    hop_frac=st.floats(0.05, 1.0),
    detrend=st.sampled_from([None, 'constant', 'linear']),
    window=st.sampled_from(['hann', 'hamming', 'blackman', 'boxcar']),
    sizes=st.lists(st.integers(1, 1500), min_size=1, max_size=60),
    seed=st.integers(0, 2**31),
)
def test_streamed_frames_equal_shorttimefft(nperseg, hop_frac, detrend, window, sizes, seed):  # noqa: PLR0917
    hop = max(1, int(nperseg * hop_frac))
    cfg = StftConfig(nperseg=nperseg, hop=hop, window=window, detrend=detrend)
    rng = np.random.default_rng(seed)
    n = 3 * nperseg + int(rng.integers(0, 3000))
    t = np.arange(n) / FS
    x = 1e7 + 2e4 * t + 3e5 * np.sin(2 * np.pi * 260.0 * t) + 1e4 * rng.standard_normal(n)
    stft = StreamingSTFT(cfg, FS)
    batches = list(stft.stream(_split(x, sizes)))
    got = np.concatenate([b.spectra for b in batches])
    ref = _reference(x, cfg)
    assert got.shape == ref.shape
    scale = np.abs(ref).max(axis=1, keepdims=True)
    assert np.max(np.abs(got - ref) / scale) < 1e-9
    idx = np.concatenate([b.frame_index for b in batches])
    assert np.array_equal(idx, np.arange(len(ref)))
    # PSD without the phased spectra: the same numbers
    buf = FrameBuffer(nperseg, hop)
    psd = np.concatenate([stft.psd(v[0]) for chunk in _split(x, sizes) for _, v in buf.push(chunk[None])])
    assert np.max(np.abs(psd - np.abs(ref) ** 2) / (scale**2)) < 1e-9
    # band-limited PSD (the offline analysis: cosine windows applied in the frequency domain)
    lo, hi = 3, max(4, stft.nbins // 3)
    buf = FrameBuffer(nperseg, hop)
    band = [
        stft.psd_bins(v[0], slice(lo, hi)).copy()
        for chunk in _split(x, sizes)
        for _, v in buf.push(chunk[None])
    ]
    if band:
        got_b = np.concatenate(band)
        assert np.max(np.abs(got_b - np.abs(ref[:, lo:hi]) ** 2) / (scale**2)) < 1e-9


def test_psd_is_scipy_density_scaling():
    rng = np.random.default_rng(1)
    x = 1e7 + 1e5 * rng.standard_normal(4096)
    stft = StreamingSTFT(StftConfig(detrend='linear'), FS)
    psd = next(iter(stft.stream([x]))).psd[0]
    f, ref = scipy.signal.welch(x, FS, window='hann', nperseg=4096, detrend='linear', scaling='density')
    np.testing.assert_allclose(psd, ref, rtol=1e-10, atol=ref.max() * 1e-13)
    np.testing.assert_allclose(stft.frequencies(), f)
    assert stft.bin_spacing == pytest.approx(20000 / 4096)
    # Hann ENBW is 1.5 bins
    assert stft.enbw == pytest.approx(1.5 * stft.bin_spacing)


def test_frame_buffer_memory_is_bounded_whatever_the_block():
    buf = FrameBuffer(4096, 1024, channels=2)
    size = buf._buf.nbytes
    frames = 0
    for first, view in buf.push(np.zeros((2, 2_000_000))):
        assert first == frames
        frames += view.shape[1]
    assert frames == (2_000_000 - 4096) // 1024 + 1
    assert buf._buf.nbytes == size
    assert buf.buffered < 4096


def test_frames_with_a_delayed_frame_start():
    stft = StreamingSTFT(StftConfig(nperseg=64, hop=16), FS)
    out = list(stft.stream([np.ones(63)]))
    assert out == []
    out = list(stft.stream([np.ones(63), np.ones(1)]))
    assert len(out) == 1 and out[0].start.tolist() == [0]


@pytest.mark.parametrize(
    ('kwargs', 'match'),
    [
        ({'nperseg': 8}, r'window_length must be an integer in \[16'),
        ({'hop': 0}, r'hop must be an integer in \[1, window_length=4096\]'),
        ({'hop': 5000}, r'hop must be an integer in \[1, window_length=4096\]'),
        ({'detrend': 'quadratic'}, r"detrend must be one of none, constant, linear, got 'quadratic'"),
        ({'window': 'nowindow'}, r"window 'nowindow' is not a scipy.signal window"),
    ],
)
def test_config_errors(kwargs, match):
    with pytest.raises(AnalysisConfigError, match=match):
        StftConfig(**kwargs).validate()


def test_bad_sample_rate():
    with pytest.raises(AnalysisConfigError, match=r'sample_rate must be positive and finite, got 0'):
        StreamingSTFT(StftConfig(), 0.0)
    assert make_window('hann', 8)[0] == 0.0


@pytest.mark.parametrize('detrend', [None, 'constant', 'linear'])
def test_psd_does_not_depend_on_the_frames_memory_layout(detrend):
    """Frames cut from one span share segment sums; a copy of them is detrended per frame."""
    rng = np.random.default_rng(2)
    cfg = StftConfig(nperseg=1000, hop=250, detrend=detrend)
    stft = StreamingSTFT(cfg, FS)
    x = 1e7 + 5e5 * np.arange(6000) / FS + 1e4 * rng.standard_normal(6000)
    view = np.lib.stride_tricks.sliding_window_view(x, 1000)[::250]
    a = stft.psd(view)
    b = stft.psd(np.ascontiguousarray(view))
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=a.max() * 1e-15)
    # band-limited: the window applied in the frequency domain on those bins, equal to rounding
    np.testing.assert_allclose(
        stft.psd_bins(view, slice(3, 40)), a[:, 3:40], rtol=1e-10, atol=a.max() * 1e-15
    )
