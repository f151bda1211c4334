"""Streaming short-time Fourier transform of uniformly sampled blocks.

Frame convention
----------------
Samples of a contiguous stream are numbered ``n = 0, 1, ...`` from the first sample fed
after a (re)start. Frame ``m`` covers samples ``[m * hop, m * hop + nperseg)``; its time is
the sample ``m * hop + nperseg // 2`` (the window centre), so with the stream's first
sample at record index ``i0`` the frame time is ``(i0 + m * hop + nperseg // 2) / fs``
(``t = 0`` at the first sample of the record). This is ``scipy.signal.ShortTimeFFT``
with ``k_offset = nperseg // 2``, frames ``p = 0 .. p_max``: exactly the frames that lie
wholly inside the signal (no zero padding).

Scaling: the one-sided PSD in Pa^2/Hz with ``scipy.signal``'s ``'density'`` scaling
(``welch``/``spectrogram``): ``psd = 2 |rfft(w x)|^2 / (fs sum w^2)`` except the DC and
(even ``nperseg``) Nyquist bins, which are not doubled. The complex frames are those of
``ShortTimeFFT(win, hop, fs, fft_mode='onesided2X', scale_to='psd')`` (phase origin at the
window centre), ``psd = |S|^2``.

Memory is bounded by ``nperseg + chunk`` samples per channel whatever the record length
and the block sizes; all frames completed by a block are transformed in one batched rfft.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import scipy.fft
import scipy.signal

from srm_analysis.errors import AnalysisConfigError

__all__ = [
    'DETRENDS',
    'FrameBuffer',
    'SpectrumBatch',
    'StftConfig',
    'StreamingSTFT',
    'make_window',
    'windows',
]

#: detrend applied to each segment before windowing (as ``ShortTimeFFT.stft_detrend``)
DETRENDS = (None, 'constant', 'linear')


@dataclass(frozen=True, slots=True)
class StftConfig:
    """Short-time FFT settings.

    Attributes
    ----------
    nperseg : int
        Window length, samples (default 4096: 4.88 Hz bins at 20 kHz, 205 ms frames;
        resolves the tens-of-Hz oscillations of the paper's 233 K firings).
    hop : int
        Frame advance, samples (default 1024: 75 % overlap, one frame per 51.2 ms at
        20 kHz; Hann windows at 75 % overlap sum to a constant, so no sample is ignored).
    window : str
        ``scipy.signal.get_window`` name, periodic (default ``'hann'``).
    detrend : {None, 'constant', 'linear'}
        Removed from each segment before windowing (default ``'linear'``: the chamber
        mean of 10 MPa and its ramps would otherwise leak into the lowest bins).
    """

    nperseg: int = 4096
    hop: int = 1024
    window: str = 'hann'
    detrend: str | None = 'linear'

    def validate(self) -> StftConfig:
        """Return self, or raise :class:`AnalysisConfigError` naming the bad setting."""
        if not isinstance(self.nperseg, int | np.integer) or not 16 <= self.nperseg <= 1 << 20:
            raise AnalysisConfigError(
                f'window_length must be an integer in [16, 1048576], got {self.nperseg!r}'
            )
        if not isinstance(self.hop, int | np.integer) or not 1 <= self.hop <= self.nperseg:
            raise AnalysisConfigError(
                f'hop must be an integer in [1, window_length={self.nperseg}], got {self.hop!r}'
            )
        if self.detrend not in DETRENDS:
            raise AnalysisConfigError(f'detrend must be one of none, constant, linear, got {self.detrend!r}')
        make_window(self.window, self.nperseg)
        return self


def make_window(name: str, nperseg: int) -> np.ndarray:
    """Periodic window ``name`` of ``nperseg`` samples (as ``ShortTimeFFT.from_window``).

    Raises
    ------
    AnalysisConfigError
        Unknown window name.
    """
    try:
        win = scipy.signal.get_window(name, nperseg, fftbins=True)
    except (ValueError, TypeError) as exc:
        raise AnalysisConfigError(f'window {name!r} is not a scipy.signal window ({exc})') from None
    return np.asarray(win, dtype=np.float64)


def _cosine_taps(window: np.ndarray, max_taps: int = 4) -> np.ndarray | None:
    """``c_0 .. c_M`` of a symmetric periodic cosine-sum window (``w[j] = c_0 + 2 sum_m c_m
    cos(2 pi m j / n)``, ``M <= max_taps``), or None for any other window."""
    n = window.size
    c = np.fft.fft(window) / n
    if n < 4 * max_taps + 4:
        return None
    tol = 1e-13 * float(np.abs(window).max())
    for m_top in range(max_taps + 1):
        taps = c[: m_top + 1]
        if np.abs(taps.imag).max() > tol or np.abs(c[n - m_top : n][::-1] - taps[1:]).max(initial=0.0) > tol:
            return None
        j = np.arange(n)
        w = taps[0].real + 2.0 * sum(
            (taps[m].real * np.cos(2 * np.pi * m * j / n) for m in range(1, m_top + 1)), np.zeros(n)
        )
        if np.abs(w - window).max() <= tol:
            return np.ascontiguousarray(taps.real)
    return None


def windows(a: np.ndarray, width: int, step: int) -> np.ndarray:
    """Read-only view ``(count, width)`` of the windows of 1-D ``a`` starting every ``step``.

    ``np.lib.stride_tricks.sliding_window_view(a, width)[::step]`` for a fraction of its cost.
    """
    count = (a.shape[0] - width) // step + 1
    st = a.strides[0]
    return np.lib.stride_tricks.as_strided(a, (count, width), (st * step, st), writeable=False)


class FrameBuffer:
    """Bounded buffer cutting parallel contiguous streams into frames.

    Holds ``channels`` aligned streams (e.g. raw and band-passed pressure) and yields, per
    pushed block, batches of every frame the block completes, as read-only views of
    shape ``(channels, k, nperseg)``. Memory: ``channels * (nperseg + chunk)`` float64.

    Parameters
    ----------
    nperseg, hop : int
        Frame length and advance, samples.
    channels : int
        Number of aligned streams.
    chunk : int, optional
        Largest piece of a block copied at once (default ``64 * hop``, at least
        ``nperseg``); larger blocks are processed in pieces.
    """

    def __init__(self, nperseg: int, hop: int, *, channels: int = 1, chunk: int | None = None) -> None:
        self.nperseg = int(nperseg)
        self.hop = int(hop)
        self.chunk = int(chunk) if chunk else max(64 * self.hop, self.nperseg)
        self._buf = np.empty((channels, self.nperseg + self.chunk))
        self._fill = 0
        self.frames_done = 0  # frames yielded since the last reset

    def reset(self) -> None:
        """Forget buffered samples; the next sample pushed starts frame 0."""
        self._fill = 0
        self.frames_done = 0

    @property
    def buffered(self) -> int:
        """Samples held that do not yet form a complete frame."""
        return self._fill

    def push(self, data: np.ndarray | tuple[np.ndarray, ...]) -> Iterator[tuple[int, np.ndarray]]:
        """Append ``data`` (shape ``(channels, n)``, or one 1-D array per channel); yield
        ``(first_frame, frames)``.

        ``frames`` is a view valid only until the generator is resumed.
        """
        rows = list(data)
        n_total = rows[0].shape[0]
        pos = 0
        nperseg, hop = self.nperseg, self.hop
        while pos < n_total:
            take = min(self.chunk, n_total - pos)
            for c, row in enumerate(rows):
                self._buf[c, self._fill : self._fill + take] = row[pos : pos + take]
            self._fill += take
            pos += take
            if self._fill >= nperseg:
                k = (self._fill - nperseg) // hop + 1
                # the buffer is C-contiguous: frames as a strided view (sliding_window_view
                # costs 10 us of Python per call)
                buf = self._buf
                item = buf.itemsize
                view = np.ndarray(
                    (buf.shape[0], k, nperseg),
                    dtype=buf.dtype,
                    buffer=buf,
                    strides=(buf.strides[0], hop * item, item),
                )
                view.flags.writeable = False
                first = self.frames_done
                self.frames_done += k
                yield first, view
                consumed = k * hop
                rest = self._fill - consumed
                if rest > 0:
                    self._buf[:, :rest] = self._buf[:, consumed : self._fill].copy()
                self._fill = max(rest, 0)


@dataclass(slots=True)
class SpectrumBatch:
    """Frames of one batch.

    Attributes
    ----------
    frame_index : numpy.ndarray of int
        ``m`` of each frame since the stream (re)start.
    start : numpy.ndarray of int
        Stream sample index of each frame's first sample (``m * hop``).
    spectra : numpy.ndarray of complex, shape (k, nperseg // 2 + 1)
        ``ShortTimeFFT(..., fft_mode='onesided2X', scale_to='psd')`` frames, Pa/sqrt(Hz).
    """

    frame_index: np.ndarray
    start: np.ndarray
    spectra: np.ndarray

    @property
    def psd(self) -> np.ndarray:
        """One-sided PSD, Pa^2/Hz, shape (k, nbins)."""
        s = self.spectra
        return s.real * s.real + s.imag * s.imag


class StreamingSTFT:
    """Windowed, scaled rfft of batches of frames (the transform of :class:`FrameBuffer` output).

    Parameters
    ----------
    config : StftConfig
        Window length, hop, window, detrend.
    fs : float
        Sample rate, Hz.
    """

    def __init__(self, config: StftConfig, fs: float) -> None:
        config.validate()
        if not np.isfinite(fs) or fs <= 0:
            raise AnalysisConfigError(f'sample_rate must be positive and finite, got {fs!r}')
        self.config = config
        self.fs = float(fs)
        n = config.nperseg
        self.window = make_window(config.window, n)
        self.nbins = n // 2 + 1
        self.bin_spacing = self.fs / n
        scale = np.full(self.nbins, np.sqrt(2.0 / (self.fs * np.sum(self.window**2))))
        scale[0] /= np.sqrt(2.0)
        if n % 2 == 0:
            scale[-1] /= np.sqrt(2.0)
        # ShortTimeFFT puts each slice's phase origin at the window centre (sample
        # nperseg // 2): a linear phase, folded into the scale vector.
        k = np.arange(self.nbins)
        self._scale = scale * np.exp(2j * np.pi * k * (n // 2) / n)
        #: equivalent noise bandwidth of the window, Hz (fs sum w^2 / (sum w)^2)
        self.enbw = self.fs * np.sum(self.window**2) / np.sum(self.window) ** 2
        # Detrending commutes with the window and the FFT: subtract the projections of each
        # frame on an orthonormal basis of the trend, times the precomputed spectra of
        # window*basis, instead of detrending every frame sample by sample.
        if config.detrend is None:
            basis = np.empty((n, 0))
        else:
            cols = [np.full(n, 1.0 / np.sqrt(n))]
            if config.detrend == 'linear':
                ramp = np.arange(n) - (n - 1) / 2.0
                cols.append(ramp / np.linalg.norm(ramp))
            basis = np.stack(cols, axis=1)
        self._basis = basis
        self._basis_rows = np.ascontiguousarray(basis.T)
        self._work: np.ndarray | None = None
        self._spec: np.ndarray | None = None
        self._out: np.ndarray | None = None
        self._out2: np.ndarray | None = None
        self._span: np.ndarray | None = None  # the band path's offset span (psd_bins)
        self._basis_raw = np.ascontiguousarray(
            scipy.fft.rfft(self.window[:, None] * basis, axis=0).T
        )  # unscaled
        self._basis_spec = self._basis_raw * self._scale
        self._psd_scale = scale**2
        # PSD path: trend coefficients of every frame from sums over segments of
        # g = gcd(nperseg, hop) samples, shared by the nperseg / g overlapping frames that
        # contain a segment (each sample is summed once, not nperseg / hop times).
        g = math.gcd(n, config.hop)
        self._seg = g
        self._seg_ramp = np.arange(g) - (g - 1) / 2.0  # centred ramp inside a segment
        # offset of segment s's centre from the frame centre: r_j = (i - (g-1)/2) + d_s
        self._seg_offset = np.arange(n // g) * g + (g - 1) / 2.0 - (n - 1) / 2.0
        ramp = np.arange(n) - (n - 1) / 2.0
        self._ramp_ss = float(np.sum(ramp * ramp))
        # the ramp is removed after the FFT: its windowed spectrum (unscaled, unphased)
        self._ramp_spec = np.fft.rfft(self.window * ramp)
        # A cosine-sum window (Hann, Hamming, Blackman, boxcar: w[j] = sum_m c_m e^(2 pi i m j / n)
        # with c_m = c_-m real, |m| <= M) multiplies in the time domain what a (2M+1)-tap
        # convolution does in the frequency domain: FFT(w x)[k] = sum_m c_m FFT(x)[k - m]. The
        # band-limited PSD (psd_bins with bins) applies it to the bins it needs only.
        self._taps = _cosine_taps(self.window)
        # frames per FFT batch of the band-limited PSD: detrend, FFT and bins of a batch stay in
        # the core's L2 cache (256 KB of samples); long frames in one batch (no gain from cutting)
        self._group = max(1, 32768 // n) if n <= 8192 else 1 << 30

    def frequencies(self) -> np.ndarray:
        """Bin frequencies, Hz."""
        return np.arange(self.nbins) * self.bin_spacing

    def transform(self, frames: np.ndarray) -> np.ndarray:
        """Scaled one-sided spectra of frames ``(k, nperseg)``; shape ``(k, nbins)``."""
        spec = scipy.fft.rfft(frames * self.window, axis=-1)
        spec *= self._scale
        self._remove_trend(spec, frames, self._basis_spec)
        return spec

    def _remove_trend(self, spec: np.ndarray, frames: np.ndarray, basis_spec: np.ndarray) -> None:
        # einsum, not BLAS: small products where OpenBLAS threads cost more than they save
        for j in range(self._basis.shape[1]):
            coef = np.einsum('ij,j->i', frames, self._basis_rows[j])
            spec -= coef[:, None] * basis_spec[j][None, :]

    def psd(self, frames: np.ndarray) -> np.ndarray:
        """One-sided PSD (Pa^2/Hz) of frames ``(k, nperseg)``, without forming the phased spectra.

        Same result as :meth:`transform` (to rounding): see :meth:`psd_bins`. Returns a new
        array.
        """
        return self.psd_bins(frames).copy()

    def psd_bins(self, frames: np.ndarray, bins: slice | None = None) -> np.ndarray:
        """PSD (Pa^2/Hz) of frames ``(k, nperseg)`` at the bins ``bins`` only (default all).

        The numbers are those of :meth:`psd` (to rounding, 1e-15 of a frame's largest bin),
        but only the requested bins are formed: the offline analysis needs the dominant-mode
        band only. Returns a view of a work buffer, valid until the next call.

        Detrend: the least-squares mean of each frame is subtracted before windowing (the
        7-13 MPa mean would otherwise leave FFT rounding in every bin), the slope after the
        FFT, times the spectrum of the windowed ramp. Both come from :meth:`_trend`.

        With ``bins`` (a contiguous slice clear of the spectrum's ends by the window's taps),
        a detrend and a cosine-sum window, the window is applied after the FFT as a
        convolution over those bins only (:meth:`_psd_band`), in cache-sized batches of frames.
        """
        k, n = frames.shape
        if bins is not None and self.config.detrend is not None and self._taps is not None:
            taps = self._taps
            nb = len(range(*bins.indices(self.nbins)))
            lo, hi = bins.start - (len(taps) - 1), bins.stop + (len(taps) - 1)
            if bins.step in (None, 1) and lo >= 0 and hi <= self.nbins and nb > 0:
                return self._psd_band(frames, bins.start, nb, taps)
        if self._work is None or self._work.shape[0] < k:
            # Work buffers reused across calls: a fresh multi-MB array per batch costs page
            # faults comparable to the FFT itself.
            self._work = np.empty((k, n))
            self._spec = np.empty((k, self.nbins), dtype=np.complex128)
            self._out = np.empty((k, self.nbins))
            self._out2 = np.empty((k, self.nbins))
        tmp = self._work[:k]
        detrend = self.config.detrend
        if detrend is None:
            np.multiply(frames, self.window, out=tmp)
        else:
            mean, slope = self._trend(frames)
            np.subtract(frames, mean[:, None], out=tmp)
            tmp *= self.window
        # numpy's rfft (the same pocketfft as scipy.fft, bit-identical results) writes into a
        # preallocated output; scipy.fft.rfft would allocate the 2 MB result every batch.
        spec = np.fft.rfft(tmp, axis=-1, out=self._spec[:k])
        sl = bins if bins is not None else slice(0, self.nbins)
        nb = len(range(*sl.indices(self.nbins)))
        out, sq = self._out[:k, :nb], self._out2[:k, :nb]
        sp = spec[:, sl]
        if detrend == 'linear':
            sp -= slope[:, None] * self._ramp_spec[sl]
        np.multiply(sp.real, sp.real, out=out)
        np.multiply(sp.imag, sp.imag, out=sq)
        out += sq
        out *= self._psd_scale[sl]
        return out

    def _psd_band(self, frames: np.ndarray, b0: int, nb: int, taps: np.ndarray) -> np.ndarray:
        """PSD of bins ``b0 .. b0 + nb - 1``: mean removed before the FFT, the window applied as
        the taps' convolution on those bins, the slope removed after (see :meth:`psd_bins`).

        Equal to the time-domain path to rounding (relative 1e-15 of the frame's largest bin).

        Frames cut from one span every ``hop`` samples (:class:`FrameBuffer`) and bins clear of
        bin 0 by the taps: a constant removed from the span (the middle frame's mean, once per
        sample, not once per frame and sample) takes the mean's place: a constant changes
        bin 0 of an unwindowed DFT only, and each frame's exact mean is left in the FFT's
        rounding only (its own least-squares mean and slope still come from :meth:`_trend`).
        """
        k, n = frames.shape
        g = min(k, self._group)
        hop, item = self.config.hop, frames.itemsize
        spanned = (
            b0 - (len(taps) - 1) >= 1
            and frames.strides[1] == item
            and (k == 1 or frames.strides[0] == hop * item)
        )
        if spanned and (self._span is None or self._span.size < (g - 1) * hop + n):
            self._span = np.empty((g - 1) * hop + n)
        if self._work is None or self._work.shape[0] < g or self._out is None or self._out.shape[0] < k:
            self._work = np.empty((max(g, k if self._work is None else self._work.shape[0]), n))
            self._spec = np.empty((self._work.shape[0], self.nbins), dtype=np.complex128)
            self._out = np.empty((max(k, self._work.shape[0]), self.nbins))
            self._out2 = np.empty_like(self._out)
        assert self._spec is not None and self._out2 is not None
        mean, slope = self._trend(frames)
        m = len(taps) - 1
        out = self._out[:k, :nb]
        sq = self._out2[:g, :nb]
        ramp = self._ramp_spec[b0 : b0 + nb] if slope is not None else None
        scale = self._psd_scale[b0 : b0 + nb]
        for a in range(0, k, g):
            e = min(k, a + g)
            if spanned:
                assert self._span is not None
                size = (e - a - 1) * hop + n
                src = np.lib.stride_tricks.as_strided(frames[a:], shape=(size,), strides=(item,))
                span = self._span[:size]
                np.subtract(src, mean[(a + e - 1) // 2], out=span)
                tmp = np.lib.stride_tricks.as_strided(span, shape=(e - a, n), strides=(hop * item, item))
            else:
                tmp = self._work[: e - a]
                np.subtract(frames[a:e], mean[a:e, None], out=tmp)
            x = np.fft.rfft(tmp, axis=-1, out=self._spec[: e - a])
            sp = x[:, b0 : b0 + nb] * taps[0]
            for j in range(1, m + 1):
                sp += taps[j] * (x[:, b0 - j : b0 - j + nb] + x[:, b0 + j : b0 + j + nb])
            if ramp is not None:
                sp -= slope[a:e, None] * ramp
            o = out[a:e]
            np.multiply(sp.real, sp.real, out=o)
            np.multiply(sp.imag, sp.imag, out=sq[: e - a])
            o += sq[: e - a]
            o *= scale
        return out

    def _trend(self, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Least-squares mean and slope (per sample, about the frame centre) of each frame.

        Frames cut from one contiguous span every ``hop`` samples (what :class:`FrameBuffer`
        yields) share their segments' sums; other layouts are cut per frame, the same sums.
        """
        k, n = frames.shape
        g = self._seg
        item = frames.itemsize
        if frames.strides[1] == item and (k == 1 or frames.strides[0] == self.config.hop * item):
            span = np.lib.stride_tricks.as_strided(
                frames, shape=((k - 1) * self.config.hop + n,), strides=(item,)
            )
            segs = span.reshape(-1, g)
            step = self.config.hop // g
            s_sum = windows(segs.sum(axis=1), n // g, step)
            s_ramp = None
            if self.config.detrend == 'linear':
                s_ramp = windows(np.einsum('ij,j->i', segs, self._seg_ramp), n // g, step)
        else:
            segs = np.ascontiguousarray(frames).reshape(k, n // g, g)
            s_sum = segs.sum(axis=2)
            s_ramp = np.einsum('ijk,k->ij', segs, self._seg_ramp) if self.config.detrend == 'linear' else None
        mean = s_sum.sum(axis=1) / n
        if s_ramp is None:
            return mean, None
        slope = (s_ramp.sum(axis=1) + np.einsum('ij,j->i', s_sum, self._seg_offset)) / self._ramp_ss
        return mean, slope

    def batch(self, first_frame: int, frames: np.ndarray) -> SpectrumBatch:
        """:class:`SpectrumBatch` for frames numbered from ``first_frame``."""
        idx = first_frame + np.arange(frames.shape[0])
        return SpectrumBatch(frame_index=idx, start=idx * self.config.hop, spectra=self.transform(frames))

    def stream(self, blocks: Iterator[np.ndarray] | list[np.ndarray]) -> Iterator[SpectrumBatch]:
        """Convenience: STFT batches of a sequence of 1-D sample blocks (one contiguous stream)."""
        buf = FrameBuffer(self.config.nperseg, self.config.hop)
        for block in blocks:
            for first, view in buf.push(np.asarray(block, dtype=np.float64)[None, :]):
                yield self.batch(first, view[0])
