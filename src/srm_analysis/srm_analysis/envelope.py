"""Time-exact zone edges, growth and decay rates of one oscillation (its own envelope).

The frame-based detector (:mod:`srm_analysis.detection`) says *that* a zone exists within
one hop; this module says *when* it starts and ends, and how fast it grows and decays, from
the samples themselves:

1. the event's oscillation is isolated in a narrow band around its frequency ``f0``
   (Butterworth band-pass, ``f0 (1 -+ edge_bandwidth)``, order 3 per edge, run forwards and
   backwards: zero phase, so the envelope is not delayed);
2. its amplitude envelope ``A(t) = |hilbert(y)|`` (Pa) is smoothed over half a period and
   divided by the kernel-smoothed mean pressure: ``2 A / p_mean`` is the peak-to-peak ratio
   of the fundamental;
3. a waveform factor (the broadband 20-1500 Hz signal over ``A``, folded on the
   fundamental's phase and averaged over the developed part of the zone: its peak-to-peak
   over 2, clipped to [1, 2]; noise and tones not locked to ``f0`` average out) turns it into the
   peak-to-peak ratio of the whole waveform, the quantity the thresholds are defined on
   (a steepened, shock-like wave has a larger peak-to-peak than its fundamental);
4. ``start`` / ``end`` are the first / last crossings of the level's threshold around the
   envelope's maximum (linear interpolation between samples);
5. growth rate ``alpha`` (1/s): a straight-line fit of ``ln(A / (A_lim - A))`` against
   time over the growth phase (logistic growth to the limit cycle, the Landau saturation
   ``dA/dt = alpha A (1 - A / A_lim)``: ``alpha`` is the linear, small-amplitude growth
   rate of ``ln A``), from 3x the envelope's noise floor (and 0.15 x the threshold) to
   ``0.8 A_lim``. Decay rate ``delta`` (1/s):
   fit of ``ln A`` from ``0.6 A_lim`` down to 5x the noise floor after the hold,
   weighted by the squared signal-to-noise ratio. The limit
   amplitude is the median envelope where it is above 90 % of its maximum; the frequency
   drift (Hz/s) a line fitted to the instantaneous frequency (phase derivative) there.

Bias of the zero-phase band: an exponential ``e^(alpha t)`` seen through a symmetric
filter of RMS duration ``s`` is advanced by ``alpha s^2 / 2``: with the default relative
half-bandwidth 0.6, under 1 ms at 260 Hz and ``alpha = 150 /s``, about 8 ms at 30 Hz and
``alpha = 90 /s`` (inside the target of one period).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import scipy.signal

GROWTH_TOP = 0.8
DECAY_TOP = 0.6
DECAY_WEIGHT = 2

__all__ = ['EnvelopeResult', 'SampleHistory', 'analyse_event', 'threshold_crossings']


@dataclass(slots=True)
class EnvelopeResult:
    """What the envelope of one event gives (record times s, rates 1/s, Hz, Hz/s, ratios).

    NaN where a quantity could not be measured (see ``notes``).
    """

    start: float = math.nan
    end: float = math.nan
    start_clipped: bool = False
    end_clipped: bool = False
    peak_ratio: float = math.nan
    limit_amplitude_ratio: float = math.nan
    growth_rate: float = math.nan
    growth_model: str = ''
    decay_rate: float = math.nan
    frequency: float = math.nan
    frequency_drift: float = math.nan
    waveform_factor: float = math.nan
    threshold: float = math.nan
    notes: tuple[str, ...] = ()


def threshold_crossings(
    t: np.ndarray, r: np.ndarray, i_peak: int, thr: float
) -> tuple[float, float, bool, bool]:
    """Times where ``r`` crosses ``thr`` before and after sample ``i_peak`` (``r[i_peak] >= thr``).

    Returns ``(start, end, start_clipped, end_clipped)``; clipped: the record's edge was
    reached before ``r`` fell below ``thr`` (the time is then that edge).
    """
    below = r < thr
    before = np.flatnonzero(below[: i_peak + 1])
    after = np.flatnonzero(below[i_peak:])
    if before.size:
        i = int(before[-1])  # r[i] < thr <= r[i + 1]
        start = float(t[i] + (thr - r[i]) / (r[i + 1] - r[i]) * (t[i + 1] - t[i]))
        s_clip = False
    else:
        start, s_clip = float(t[0]), True
    if after.size:
        j = i_peak + int(after[0])  # r[j - 1] >= thr > r[j]
        end = float(t[j - 1] + (r[j - 1] - thr) / (r[j - 1] - r[j]) * (t[j] - t[j - 1]))
        e_clip = False
    else:
        end, e_clip = float(t[-1]), True
    return start, end, s_clip, e_clip


def _fit_slope(t: np.ndarray, y: np.ndarray, w: np.ndarray | None = None) -> tuple[float, float]:
    """Weighted least-squares slope of y(t) and the (weighted) residual RMS (closed form)."""
    if t.size < 4:
        return math.nan, math.inf
    w = np.ones_like(t) if w is None else w
    sw = float(w.sum())
    tm = float(w @ t) / sw
    ym = float(w @ y) / sw
    dt = t - tm
    var = float(w @ (dt * dt))
    if not var > 0:
        return math.nan, math.inf
    slope = float(w @ (dt * (y - ym))) / var
    res = y - ym - slope * dt
    return slope, math.sqrt(float(w @ (res * res)) / sw)


@functools.lru_cache(maxsize=64)
def _butter(order: int, lo: float, hi: float, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """Band-pass second-order sections and their steady-state ``sosfilt_zi`` (cached: the
    same bands recur event after event, and ``sosfilt_zi`` solves a linear system per section)."""
    sos = scipy.signal.butter(order, [lo, hi], btype='bandpass', fs=fs, output='sos')
    return sos, scipy.signal.sosfilt_zi(sos)


def _boxcar(x: np.ndarray, n: int) -> np.ndarray:
    """Centred moving average over ``n`` samples (edges padded with the edge values)."""
    if n <= 1:
        return x
    xp = np.pad(x, (n // 2, n - 1 - n // 2), mode='edge')
    c = np.concatenate(([0.0], np.cumsum(xp)))
    return (c[n:] - c[:-n]) / n


def _filtfilt(sos: np.ndarray, zi: np.ndarray, x: np.ndarray, padlen: int) -> np.ndarray:
    """``scipy.signal.sosfiltfilt(sos, x, padlen=padlen)`` with the steady-state ``zi`` given."""
    padlen = min(padlen, x.size - 1)
    ext = (
        np.concatenate((2 * x[0] - x[padlen:0:-1], x, 2 * x[-1] - x[-2 : -padlen - 2 : -1]))
        if padlen > 0
        else x
    )
    y, _ = scipy.signal.sosfilt(sos, ext, zi=zi * ext[0])
    y, _ = scipy.signal.sosfilt(sos, y[::-1], zi=zi * y[-1])
    y = y[::-1]
    return y[padlen : padlen + x.size] if padlen > 0 else y


def _hilbert_abs_phase(y: np.ndarray) -> np.ndarray:
    """Analytic signal of ``y`` (FFT at a fast length, as ``scipy.signal.hilbert``)."""
    import scipy.fft

    n = y.size
    m = scipy.fft.next_fast_len(n)
    spec = scipy.fft.fft(y, m)
    h = np.zeros(m)
    h[0] = 1.0
    if m % 2 == 0:
        h[m // 2] = 1.0
        h[1 : m // 2] = 2.0
    else:
        h[1 : (m + 1) // 2] = 2.0
    return scipy.fft.ifft(spec * h)[:n]


def _decay_through_chain(
    t: np.ndarray,
    r: np.ndarray,
    *,
    fs: float,
    f0: float,
    sos: np.ndarray,
    zi: np.ndarray,
    smooth: int,
    a_lim: float,
    t_knee: float,
    delta: float,
    fit: np.ndarray,
    padlen: int,
) -> float:
    """Decay rate (1/s) of a hold-then-exponential envelope that, through the same band-pass,
    Hilbert magnitude and smoothing, best matches ``ln r`` at the samples ``fit``."""
    import scipy.optimize

    # the model spans the band-pass and Hilbert responses on both sides of the fit
    i0 = max(0, int(fit[0]) - round(max(10.0 / f0, 0.2) * fs))
    i1 = min(t.size, int(fit[-1]) + round(max(4.0 / f0, 0.1) * fs))
    tt = t[i0:i1]
    carrier = np.cos(2 * math.pi * f0 * tt)
    sel = fit - i0
    target = np.log(r[fit])

    def model(params: np.ndarray) -> np.ndarray:
        dl, tk = params
        env = a_lim * np.exp(-max(dl, 1e-3) * np.maximum(tt - tk, 0.0))
        y = _filtfilt(sos, zi, 0.5 * env * carrier, padlen)
        a = _boxcar(np.abs(_hilbert_abs_phase(y)), smooth)
        return 2.0 * a

    def cost(params: np.ndarray) -> float:
        m = model(params)[sel]
        return float(np.sum((np.log(np.maximum(m, 1e-12)) - target) ** 2))

    try:
        best = scipy.optimize.minimize(
            cost,
            np.array([delta, t_knee]),
            method='Nelder-Mead',
            options={'xatol': 1e-3, 'fatol': 1e-7, 'maxiter': 80},
        )
    except (ValueError, FloatingPointError):
        return math.nan
    dl = float(best.x[0])
    return dl if best.success and 0.3 * delta < dl < 3 * delta else math.nan


def analyse_event(
    x: np.ndarray,
    *,
    fs: float,
    t0: float,
    f0: float,
    threshold: float,
    mean: np.ndarray,
    bandwidth: float = 0.6,
    broadband: tuple[float, float] = (20.0, 1500.0),
    search: tuple[float, float] | None = None,
) -> EnvelopeResult:
    """Edges, rates, limit amplitude and drift of the oscillation at ``f0`` in ``x``.

    Parameters
    ----------
    x : numpy.ndarray
        Contiguous pressure samples, Pa (the event and some time around it).
    fs : float
        Their sample rate, Hz.
    t0 : float
        Record time of ``x[0]``, s.
    f0 : float
        Frequency of the event's oscillation, Hz.
    threshold : float
        Peak-to-peak / mean threshold of the edges (0.02 PERTURBED, 0.05 UNSTABLE).
    mean : numpy.ndarray
        Smoothed mean pressure at each sample, Pa (same length as ``x``).
    bandwidth : float
        Relative half-bandwidth of the isolating band-pass.
    broadband : (float, float)
        Band of the detector's peak-to-peak, Hz (for the waveform factor).
    search : (float, float), optional
        Record-time interval holding the envelope maximum to start from (default all).
    """
    out = EnvelopeResult(threshold=threshold, frequency=f0)
    notes: list[str] = []
    n = x.size
    if not (math.isfinite(f0) and f0 > 0) or n < 16:
        out.notes = ('no frequency or too few samples for the envelope',)
        return out
    nyq = 0.5 * fs
    lo, hi = f0 * (1.0 - bandwidth), min(f0 * (1.0 + bandwidth), 0.9 * nyq)
    period = 1.0 / f0
    if lo <= 0 or hi <= lo or n < 3 * round(fs * period):
        out.notes = (f'record too short or band {lo:.3g}-{hi:.3g} Hz impossible for the envelope',)
        return out
    # The envelope is computed at a rate of at least 10 x the band's top (1 kHz minimum):
    # means of q samples (their gain at f0 is divided out); the waveform factor at full rate.
    x_full, mean_full, fs_full, t0_full = x, mean, fs, t0
    q = max(1, int(fs // max(10.0 * hi, 1000.0)))
    if q > 1:
        m = n // q * q
        x = np.einsum('ij->i', x[:m].reshape(-1, q)) / q
        mean = np.einsum('ij->i', mean[:m].reshape(-1, q)) / q
        fs = fs / q
        t0 = t0 + (q - 1) / (2.0 * fs_full)
        n = x.size
        w = math.pi * f0 / fs_full
        gain = abs(math.sin(q * w) / (q * math.sin(w)))
    else:
        gain = 1.0
    padlen = min(n - 1, int(3 * fs / max(lo, 1.0)))
    sos, zi = _butter(3, lo, hi, fs)
    xc = x - mean
    y = _filtfilt(sos, zi, xc, padlen)
    analytic = _hilbert_abs_phase(y) / gain
    amp = np.abs(analytic)
    half_period = max(1, round(0.5 * fs * period))
    amp = _boxcar(amp, half_period)
    t = t0 + np.arange(n) / fs
    with np.errstate(divide='ignore', invalid='ignore'):
        ratio_f = 2.0 * amp / mean  # peak-to-peak ratio of the fundamental
    ratio_f = np.where(np.isfinite(ratio_f), ratio_f, 0.0)
    sel = np.ones(n, dtype=bool) if search is None else (t >= search[0]) & (t <= search[1])
    if not sel.any():
        sel[:] = True
    i_peak = int(np.flatnonzero(sel)[np.argmax(ratio_f[sel])])
    peak_f = float(ratio_f[i_peak])
    # waveform factor: peak-to-peak of the broadband (detector band) signal folded on the
    # fundamental's phase and averaged over the developed part near the peak (at most
    # +-0.15 s, full rate), / 2 (the fundamental's own p2p / 2A is 1): noise and tones not
    # locked to f0 average out
    bb_hi = min(broadband[1], 0.45 * fs_full)
    factor = 1.0
    dev = np.flatnonzero(ratio_f >= 0.8 * peak_f)
    dev = dev[np.abs(t[dev] - t[i_peak]) <= max(0.15, 5 * period)]
    if broadband[0] < bb_hi and dev.size >= 4 * round(fs * period):
        pad = 3.0 / broadband[0]
        ja = max(0, int((t[dev[0]] - pad - t0_full) * fs_full))
        jb = min(x_full.size, int((t[dev[-1]] + pad - t0_full) * fs_full) + 1)
        sos_b, zi_b = _butter(4, float(broadband[0]), float(bb_hi), float(fs_full))
        seg = x_full[ja:jb] - mean_full[ja:jb]
        yb = _filtfilt(sos_b, zi_b, seg, min(seg.size - 1, int(3 * fs_full / broadband[0])))
        tf = t0_full + np.arange(ja, jb) / fs_full
        keep = (tf >= t[dev[0]]) & (tf <= t[dev[-1]])
        span = slice(max(0, int(dev[0]) - 2), int(dev[-1]) + 3)
        phase = np.interp(tf[keep], t[span], np.unwrap(np.angle(analytic[span])))
        a_f = np.interp(tf[keep], t[span], amp[span])
        nb = 32
        ph = np.mod(phase, 2 * math.pi)
        k = np.minimum((ph / (2 * math.pi) * nb).astype(np.int64), nb - 1)
        cnt = np.bincount(k, minlength=nb)
        if cnt.min() > 0:
            folded = np.bincount(k, weights=yb[keep] / a_f, minlength=nb) / cnt
            f = 0.5 * float(folded.max() - folded.min())
            if math.isfinite(f):
                factor = float(np.clip(f, 1.0, 2.0))
    out.waveform_factor = factor
    # only the burning part around the peak: the ignition rise and the tail-off (mean far
    # from its value at the peak) are not oscillation
    low_mean = np.flatnonzero(mean < 0.5 * mean[i_peak])
    ia = int(low_mean[low_mean < i_peak][-1]) + 1 if (low_mean < i_peak).any() else 0
    ib = int(low_mean[low_mean > i_peak][0]) if (low_mean > i_peak).any() else n
    if ia > 0 or ib < n:
        t, ratio_f, analytic = t[ia:ib], ratio_f[ia:ib], analytic[ia:ib]
        i_peak -= ia
        n = ib - ia
    r = ratio_f * factor
    out.peak_ratio = float(r[i_peak])
    thr = threshold
    if out.peak_ratio < thr:
        out.notes = (
            f'envelope of the {f0:.1f} Hz oscillation peaks at {out.peak_ratio:.4f}, below the threshold '
            f'{thr:g}: zone edges from the frames',
        )
        return out
    out.start, out.end, out.start_clipped, out.end_clipped = threshold_crossings(t, r, i_peak, thr)
    if out.start_clipped:
        notes.append('envelope above the threshold at the start of the kept history: start is a bound')
    if out.end_clipped:
        notes.append('envelope above the threshold at the end of the data: end is a bound')
    # noise floor: low percentile of the envelope outside the zone
    outside = (t < out.start - 2 * period) | (t > out.end + 2 * period)
    # noise floor of the envelope: narrow-band noise has a Rayleigh envelope; its scale
    # sigma from the 20th percentile outside the zone (robust to other zones and to the
    # ignition nearby): p20 = 0.668 sigma, median = 1.177 sigma, mean square = 2 sigma^2
    p20 = float(np.percentile(r[outside], 20)) if outside.sum() > 10 else 0.005 * thr
    sigma_n = max(p20 / 0.668, 1e-7)
    floor = 1.177 * sigma_n
    # the rates come from the envelope less the noise in quadrature, else the tails
    # flatten into the floor
    r = np.sqrt(np.maximum(r * r - 2.0 * sigma_n * sigma_n, (1e-3 * floor) ** 2))
    # limit cycle: where the envelope is above 90 % of its maximum
    zone = (t >= out.start) & (t <= out.end)
    rz = r[zone]
    hold = rz >= 0.9 * rz.max()
    a_lim = float(np.median(rz[hold]))
    out.limit_amplitude_ratio = a_lim
    # frequency drift over the developed part (instantaneous frequency)
    dev = (t >= out.start) & (t <= out.end) & (r >= 0.5 * out.peak_ratio)
    if dev.sum() > 8:
        ph = np.unwrap(np.angle(analytic[dev]))
        inst = np.gradient(ph, 1.0 / fs) / (2 * math.pi)
        td = t[dev]
        slope, _ = _fit_slope(td, _boxcar(inst, round(fs * period)))
        out.frequency = float(np.median(inst))
        out.frequency_drift = slope if td[-1] - td[0] > 3 * period else math.nan
    # growth: from 3 x floor to 0.8 A_lim, in the rise that ends at the start crossing
    lo_g = max(3.0 * floor, 0.15 * thr, 1e-6)
    i_s = int(np.searchsorted(t, out.start))
    i_e = min(n - 1, int(np.searchsorted(t, out.end)))
    under = np.flatnonzero(r[:i_s] < lo_g)
    i_first = int(under[-1]) + 1 if under.size else 0
    hi_run = np.flatnonzero(r[i_first : i_e + 1] >= 0.9 * a_lim)
    i_top = i_first + int(hi_run[0]) if hi_run.size else i_peak
    g = np.arange(i_first, i_top + 1)
    g = g[(r[g] >= lo_g) & (r[g] <= GROWTH_TOP * a_lim)]
    long_enough = g.size >= 8 and t[g[-1]] - t[g[0]] >= 0.5 * period
    if long_enough and not (i_first == 0 and out.start_clipped):
        # the Landau form: ln(A / (A_lim - A)) is a straight line of slope alpha (a pure
        # exponential fit of ln A is biased low by the saturation: 20 % at 0.5 A_lim)
        z = -np.log(np.maximum(a_lim / r[g] - 1.0, 1e-12))
        out.growth_rate, _ = _fit_slope(t[g], z)
        out.growth_model = 'logistic'
    else:
        notes.append('growth phase too short or hidden in noise: no growth rate')
    # decay: after the last time at >= 0.9 A_lim in the zone, from 0.6 A_lim down to 5 x floor
    top = np.flatnonzero(r[i_s : i_e + 1] >= 0.9 * a_lim)
    i_last = i_s + int(top[-1]) if top.size else i_peak
    d = np.arange(i_last, n)
    under = np.flatnonzero(r[d] < lo_g)
    if under.size:
        d = d[: int(under[0])]
    d = d[(r[d] <= DECAY_TOP * a_lim) & (r[d] >= max(lo_g, 5.0 * floor))]
    if d.size >= 8 and t[d[-1]] - t[d[0]] >= 0.5 * period and not out.end_clipped:
        # weighted by the squared signal-to-noise: the scatter of ln A is noise / A
        s_dec, _ = _fit_slope(t[d], np.log(r[d]), (r[d] / floor) ** DECAY_WEIGHT)
        out.decay_rate = -s_dec
        # the band-pass smears the knee (hold -> decay) over about 1 / (bandwidth f0): at low
        # frequencies, fit the hold-then-exponential model seen through the same chain
        resolvable = math.pi * bandwidth * f0  # 1/s: faster decays are the band-pass response
        if out.decay_rate > resolvable:
            notes.append(
                f'decay faster than the band resolves ({resolvable:.0f} /s): decay rate is a lower bound'
            )
        elif bandwidth * f0 < 1.5 * out.decay_rate and math.isfinite(out.decay_rate):
            refined = _decay_through_chain(
                t,
                r,
                fs=fs,
                f0=out.frequency if math.isfinite(out.frequency) else f0,
                sos=sos,
                zi=zi,
                smooth=half_period,
                a_lim=a_lim,
                t_knee=float(t[i_last]),
                delta=out.decay_rate,
                fit=d,
                padlen=padlen,
            )
            if math.isfinite(refined):
                out.decay_rate = refined
    else:
        notes.append('decay phase not in the data or too short: no decay rate')
    out.notes = tuple(notes)
    return out


class SampleHistory:
    """Bounded history of one contiguous stream, for refining an event when it closes.

    Keeps the last ``seconds`` of samples, decimated by ``D = max(1, fs // 12500)``
    (means of ``D`` samples: the kept rate is 5-25 kHz, the 20-1500 Hz band passes with a
    gain above 0.97), in a ring buffer: memory ``seconds * fs / D`` floats whatever the
    record length (6 s: at most 150 000 floats, 1.2 MB).

    Parameters
    ----------
    fs : float
        Sample rate of the stream, Hz.
    seconds : float
        History length, s (0: keep nothing).
    """

    def __init__(self, fs: float, seconds: float) -> None:
        self.decimation = max(1, int(fs // 12500))
        self.fs = fs / self.decimation
        self.capacity = max(0, math.ceil(seconds * self.fs))
        self._buf = np.empty(self.capacity)
        self._carry = np.empty(0)
        self._written = 0  # decimated samples written since the reset
        self.base_index = 0  # record index of the stream's first sample
        self._fs_in = fs

    def reset(self, index: int) -> None:
        """A new contiguous stream starts at record ``index``."""
        self._carry = np.empty(0)
        self._written = 0
        self.base_index = int(index)

    def push(self, x: np.ndarray) -> None:
        """Append the next contiguous samples."""
        if self.capacity == 0 or x.size == 0:
            return
        d = self.decimation
        if d > 1:
            if self._carry.size:
                x = np.concatenate((self._carry, x))
            m = x.size // d * d
            self._carry = x[m:].copy()
            # means of d samples (einsum: numpy's mean over a short inner axis is 3x slower)
            x = np.einsum('ij->i', x[:m].reshape(-1, d)) / d
        n = x.size
        cap = self.capacity
        if n >= cap:
            x = x[n - cap :]
            self._written += n - cap
            n = cap
        pos = self._written % cap
        first = min(n, cap - pos)
        self._buf[pos : pos + first] = x[:first]
        self._buf[: n - first] = x[first:]
        self._written += n

    def time_of(self, j: int) -> float:
        """Record time of kept sample ``j`` (counted from the reset), s."""
        d = self.decimation
        return (self.base_index + j * d + (d - 1) / 2.0) / self._fs_in

    def span(self) -> tuple[float, float]:
        """Record times of the oldest and newest kept samples, s (NaN if empty)."""
        if self._written == 0:
            return math.nan, math.nan
        return self.time_of(max(0, self._written - self.capacity)), self.time_of(self._written - 1)

    def get(self, t_a: float, t_b: float) -> tuple[np.ndarray, float]:
        """Kept samples with record times in ``[t_a, t_b]`` and the time of the first, s."""
        if self._written == 0:
            return np.empty(0), math.nan
        oldest = max(0, self._written - self.capacity)
        d, fs_in = self.decimation, self._fs_in
        j_a = max(oldest, math.ceil((t_a * fs_in - self.base_index - (d - 1) / 2.0) / d))
        j_b = min(self._written - 1, math.floor((t_b * fs_in - self.base_index - (d - 1) / 2.0) / d))
        if j_b < j_a:
            return np.empty(0), math.nan
        cap = self.capacity
        idx = np.arange(j_a, j_b + 1) % cap
        return self._buf[idx], self.time_of(j_a)
