"""Dominant oscillation mode of PSD frames and the chamber's predicted axial modes.

The dominant mode of a frame is the largest PSD bin inside a band, refined to sub-bin
frequency by fitting a parabola to the log-PSD of the peak bin and its two neighbours
(Gaussian interpolation: exact for a Gaussian main lobe, bias below 0.05 bin for Hann).
Its amplitude is the sinusoid amplitude ``A`` (Pa) whose power ``A^2 / 2`` is the PSD
summed over the main lobe times the bin spacing, less the band's noise floor. For a tone
on a bin centre this equals ``sqrt(2 * psd_peak * ENBW)`` with the window's equivalent noise
bandwidth ``ENBW = fs sum w^2 / (sum w)^2``; summing the lobe also removes the
scalloping loss of tones between bins.

Predicted axial (longitudinal, closed-closed) modes of the chamber: ``f_k = k a / (2 L)``
with ``a`` the combustion-gas sound speed and ``L`` the chamber length (srm_stand.ballistics).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from srm_analysis.errors import AnalysisConfigError, AnalysisReferenceError

__all__ = [
    'MODE_KINDS',
    'ModeTracker',
    'axial_mode_numbers',
    'dominant_mode',
    'identify_mode',
    'l_star_history',
    'mode_bins',
    'nearest_mode',
    'predicted_axial_modes',
]

_TINY = np.finfo(np.float64).tiny  # log of an empty bin
_SCALAR_BATCH = 4  # ModeTracker.update_batch: batches up to this size go frame by frame


def predicted_axial_modes(
    motor: str | Path, propellant: str | Path | None = None, *, n_modes: int = 6
) -> np.ndarray:
    """Predicted closed-closed axial modes ``f_k = k a / (2 L)``, k = 1..n_modes, Hz.

    ``a`` is the combustion-gas sound speed of the propellant (the motor's own unless
    ``propellant`` is given) and ``L`` the motor's chamber length: the one formula of
    ``srm_stand.ballistics.axial_mode_frequencies``, which the synthetic firings use too.

    Raises
    ------
    AnalysisReferenceError
        A data file is missing or malformed, or the motor names no propellant.
    """
    from srm_stand import ballistics
    from srm_stand.errors import SrmStandError

    try:
        m = ballistics.load_motor(motor)
        prop_name = propellant or m.propellant
        if not prop_name:
            raise AnalysisReferenceError(f'motor {m.name!r}: no propellant named')
        modes = ballistics.axial_mode_frequencies(m, ballistics.load_propellant(prop_name), k_max=n_modes)
    except SrmStandError as exc:
        raise AnalysisReferenceError(str(exc)) from None
    return np.asarray(modes, dtype=np.float64)


def nearest_mode(frequency: float, modes: np.ndarray) -> tuple[int, float]:
    """``(k, f_k)`` of the predicted mode nearest ``frequency`` (1-based k); ``(0, nan)`` if none."""
    if modes.size == 0 or not np.isfinite(frequency):
        return 0, float('nan')
    i = int(np.argmin(np.abs(modes - frequency)))
    return i + 1, float(modes[i])


#: what an oscillation is: an axial acoustic mode, a non-acoustic low-frequency (bulk / L*)
#: oscillation, neither, or unknown (no predicted modes or no frequency)
MODE_KINDS = ('axial', 'bulk', 'unidentified', 'unknown')


#: The paper's remark (Conclusions): "L* < 150, coupled with the very low grain initial
#: temperatures (for example 233 K) can be very favourable for the appearance of a violent
#: combustion instability zone (Fig. 5)". Read in inches: 150 in = 3.81 m. In metres every
#: motor qualifies; in centimetres (1.5 m) the SPRM-01 itself (2.8 m at ignition here) would
#: not, yet the paper attributes its violent 233 K firing (Fig. 5, SPRM-01) to a small L*;
#: inches are the unit of the (US) literature on low-frequency L* instability.
L_STAR_PAPER_LIMIT = 150 * 0.0254
#: "very low" grain temperature of the remark, K (233 K is the paper's example; illustrative)
L_STAR_COLD = 243.0


def l_star_history(
    motor: str | Path, propellant: str | Path | None, *, grain_temperature: float, step: float = 0.01
) -> dict[str, Any]:
    """Characteristic length ``L* = V_free / A_t`` (m) over the burn, from ``srm_stand.ballistics``.

    Returns ``t`` (s after igniter start, every ``step`` s of the action time), ``l_star``
    (m), ``initial``/``final`` (m), ``paper_limit`` (m, :data:`L_STAR_PAPER_LIMIT`),
    ``below_limit_until`` (s, or None), and ``remark`` (the paper's remark applied).

    Raises
    ------
    AnalysisReferenceError
        Motor/propellant data missing or the grain temperature out of range.
    """
    from srm_stand import ballistics
    from srm_stand.errors import SrmStandError

    try:
        m = ballistics.load_motor(motor)
        prop = ballistics.load_propellant(propellant or m.propellant)
        res = ballistics.simulate(
            m, prop, T_i=float(grain_temperature), t_end=5.0, t_eval=np.arange(0.0, 5.0, step)
        )
    except (SrmStandError, ValueError) as exc:
        raise AnalysisReferenceError(f'L*: {exc}') from None
    a, b = res.action_time
    sel = (res.t >= a) & (res.t <= b)
    t = res.t[sel]
    ls = res.volume[sel] / m.throat_area
    lim = L_STAR_PAPER_LIMIT
    below = t[ls < lim]
    until = float(below[-1]) if below.size and ls[0] < lim else None
    if ls[0] < lim and grain_temperature <= L_STAR_COLD:
        remark = (
            f'L* below the limit at a very low grain temperature ({grain_temperature:g} K): '
            'favourable to a violent instability zone'
        )
    elif ls[0] < lim:
        remark = f'L* below the limit, but the grain temperature ({grain_temperature:g} K) is not very low'
    else:
        remark = 'L* above the limit'
    return {
        't': t,
        'l_star': ls,
        'initial': float(ls[0]),
        'final': float(ls[-1]),
        'paper_limit': lim,
        'below_limit_until': until,
        'remark': remark,
    }


def identify_mode(frequency: float, modes: np.ndarray, tolerance: float = 0.15) -> tuple[str, int, float]:
    """What an oscillation at ``frequency`` (Hz) is, given the predicted axial modes (Hz).

    ``('axial', k, f_k)`` when ``|f - f_k| <= tolerance * f_1`` (the closed-closed estimate
    ``f_k = k a / (2 L)`` is uncertain by the sound speed and the end corrections: 15 % of
    ``f_1`` by default, well under the half spacing); ``('bulk', 0, nan)`` below
    ``(1 - tolerance) f_1``: no acoustic mode of the chamber is that low, it is a bulk
    (Helmholtz / L*) oscillation of the whole gas volume through the nozzle;
    ``('unidentified', 0, nan)`` between modes; ``('unknown', 0, nan)`` without modes or
    frequency.
    """
    if modes.size == 0 or not np.isfinite(frequency):
        return 'unknown', 0, float('nan')
    f1 = float(modes[0])
    i = int(np.argmin(np.abs(modes - frequency)))
    if abs(frequency - modes[i]) <= tolerance * f1:
        return 'axial', i + 1, float(modes[i])
    if frequency < (1.0 - tolerance) * f1:
        return 'bulk', 0, float('nan')
    return 'unidentified', 0, float('nan')


def axial_mode_numbers(
    freq: np.ndarray, modes: np.ndarray, tolerance: float = 0.15
) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised :func:`identify_mode`: ``(k, f_k)`` per frequency, ``(0, nan)`` if not axial."""
    freq = np.asarray(freq, dtype=np.float64)
    if modes.size == 0:
        return np.zeros(freq.shape, dtype=np.int64), np.full(freq.shape, np.nan)
    ok = np.isfinite(freq)
    f = np.where(ok, freq, 0.0)
    mi = np.argmin(np.abs(f[:, None] - modes[None, :]), axis=1)
    hit = ok & (np.abs(f - modes[mi]) <= tolerance * modes[0])
    return np.where(hit, mi + 1, 0), np.where(hit, modes[mi], np.nan)


def _band_edges(nbins: int, bin_spacing: float, band: tuple[float, float]) -> tuple[int, int]:
    lo = max(1, int(np.ceil(band[0] / bin_spacing)))
    hi = min(nbins - 2, int(np.floor(band[1] / bin_spacing)))
    if hi < lo:
        raise AnalysisConfigError(
            f'band {band[0]:g}-{band[1]:g} Hz holds no interior bin at {bin_spacing:g} Hz spacing'
        )
    return lo, hi


def mode_bins(nbins: int, *, bin_spacing: float, band: tuple[float, float], lobe_bins: int = 2) -> slice:
    """The bins :func:`dominant_mode` reads for ``band``: band bins, neighbours, main lobes.

    Parameters
    ----------
    nbins : int
        Bins of the whole one-sided spectrum.
    bin_spacing : float
        Hz.
    band : (float, float)
        Search band, Hz.
    lobe_bins : int
        Half-width of the main lobe, bins.
    """
    lo, hi = _band_edges(nbins, bin_spacing, band)
    reach = max(1, int(lobe_bins))
    return slice(max(0, lo - reach), min(nbins, hi + reach + 1))


def dominant_mode(
    psd: np.ndarray,
    *,
    bin_spacing: float,
    band: tuple[float, float],
    lobe_bins: int = 2,
    interpolation: str = 'gaussian',
    first_bin: int = 0,
    nbins: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Frequency (Hz) and amplitude (Pa) of the largest peak in ``band`` of each PSD frame.

    Parameters
    ----------
    psd : numpy.ndarray, shape (k, m) or (m,)
        One-sided PSD, Pa^2/Hz ('density' scaling), of bins ``first_bin .. first_bin + m - 1``
        (all bins by default; at least :func:`mode_bins` when a part).
    bin_spacing : float
        Hz.
    band : (float, float)
        Search band, Hz (inclusive bins).
    lobe_bins : int
        Half-width of the main lobe summed for the amplitude, bins (2 for Hann).
    interpolation : {'gaussian', 'quadratic', 'none'}
        Parabola through the log-PSD (Gaussian), through the PSD, or the bin centre.
    first_bin : int
        Index of the first bin of ``psd`` in the whole spectrum.
    nbins : int, optional
        Bins of the whole spectrum (default ``first_bin + m``).

    Returns
    -------
    frequency, amplitude : numpy.ndarray, shape (k,)
        NaN for a frame whose band holds no power.
    """
    p = np.atleast_2d(np.asarray(psd, dtype=np.float64))
    f0 = int(first_bin)
    nb = f0 + p.shape[1] if nbins is None else int(nbins)
    lo, hi = _band_edges(nb, bin_spacing, band)
    need = mode_bins(nb, bin_spacing=bin_spacing, band=band, lobe_bins=lobe_bins)
    if need.start < f0 or need.stop > f0 + p.shape[1]:
        raise ValueError(
            f'psd holds bins {f0}..{f0 + p.shape[1] - 1}, the band needs {need.start}..{need.stop - 1}'
        )
    seg = p[:, lo - f0 : hi + 1 - f0]
    k0 = lo + np.argmax(seg, axis=1)
    rows = np.arange(p.shape[0])
    ym, y0, yp = p[rows, k0 - 1 - f0], p[rows, k0 - f0], p[rows, k0 + 1 - f0]
    tiny = _TINY
    if interpolation == 'gaussian':
        lm, l0, lp = np.log(np.maximum(ym, tiny)), np.log(np.maximum(y0, tiny)), np.log(np.maximum(yp, tiny))
    elif interpolation == 'quadratic':
        lm, l0, lp = ym, y0, yp
    elif interpolation == 'none':
        lm = l0 = lp = np.zeros_like(y0)
    else:
        raise AnalysisConfigError(f'interpolation must be gaussian, quadratic or none, got {interpolation!r}')
    den = lm - 2.0 * l0 + lp
    with np.errstate(divide='ignore', invalid='ignore'):
        delta = np.where(den < 0, 0.5 * (lm - lp) / den, 0.0)
    delta = np.clip(delta, -0.5, 0.5)
    freq = (k0 + delta) * bin_spacing
    # Line power: PSD over the main lobe (around the nearest bin) less the noise floor.
    offs = np.arange(-lobe_bins, lobe_bins + 1)
    idx = np.clip(k0[:, None] + offs[None, :], 0, nb - 1) - f0
    lobe = p[rows[:, None], idx].sum(axis=1)
    # noise floor: median of every 4th band bin (the median of all costs as much as the FFT)
    sub = seg[:, ::4].copy()
    mid = sub.shape[1] // 2
    floor = np.partition(sub, mid, axis=1)[:, mid] * len(offs)
    power = np.maximum(lobe - floor, 0.0) * bin_spacing
    amp = np.sqrt(2.0 * power)
    bad = ~(y0 > 0)
    freq[bad] = np.nan
    amp[bad] = np.nan
    return freq, amp


@dataclass(slots=True)
class _Track:
    start: float
    end: float
    freq_sum: float
    count: int
    peak_amplitude: float
    peak_frequency: float


class ModeTracker:
    """Follow the dominant mode over time: consecutive frames whose frequency stays within
    ``tolerance`` Hz of the track's last value extend it; anything else starts a new track.

    Only the ``max_tracks`` strongest finished tracks are kept (bounded memory).
    """

    def __init__(self, *, tolerance: float = 15.0, min_amplitude: float = 0.0, max_tracks: int = 32) -> None:
        self.tolerance = float(tolerance)
        self.min_amplitude = float(min_amplitude)
        self.max_tracks = int(max_tracks)
        self._current: _Track | None = None
        self._last_f = float('nan')
        self._done: list[_Track] = []

    def update(self, t: float, frequency: float, amplitude: float) -> None:
        """Add one frame (time s, dominant frequency Hz, amplitude Pa)."""
        if not (math.isfinite(frequency) and amplitude >= self.min_amplitude):
            self._close()
            return
        cur = self._current
        if cur is not None and abs(frequency - self._last_f) <= self.tolerance:
            cur.end = t
            cur.freq_sum += frequency
            cur.count += 1
            if amplitude > cur.peak_amplitude:
                cur.peak_amplitude, cur.peak_frequency = amplitude, frequency
        else:
            self._close()
            self._current = _Track(t, t, frequency, 1, amplitude, frequency)
        self._last_f = frequency

    def update_batch(self, t: np.ndarray, frequency: np.ndarray, amplitude: np.ndarray) -> None:
        """Add frames in order: the tracks of :meth:`update` frame by frame, vectorised.

        A valid frame (finite frequency, amplitude at least ``min_amplitude``) extends the
        track when the frame before it was valid too and within ``tolerance``; each run of
        extending frames is one track (its peak by ``reduceat``, its frequency sum left to
        right as :meth:`update` adds it). Of the tracks a
        batch completes only its ``max_tracks`` strongest can ever be kept, so only those
        become objects (in noise nearly every frame is a track of its own).
        """
        f = np.asarray(frequency, dtype=np.float64)
        if f.size == 0:
            return
        if f.size <= _SCALAR_BATCH:  # the live node's one or two frames: cheaper one by one
            for row in zip(np.asarray(t).tolist(), f.tolist(), np.asarray(amplitude).tolist(), strict=True):
                self.update(*row)
            return
        tt = np.asarray(t, dtype=np.float64)
        a = np.asarray(amplitude, dtype=np.float64)
        valid = np.isfinite(f) & (a >= self.min_amplitude)
        idx = np.flatnonzero(valid)
        if idx.size == 0:
            self._close()
            return
        prev_f = np.concatenate(([self._last_f], f[:-1]))
        prev_ok = np.concatenate(([self._current is not None], valid[:-1]))
        extends = valid & prev_ok & (np.abs(f - prev_f) <= self.tolerance)
        fv, av, tv = f[idx], a[idx], tt[idx]
        pos = np.flatnonzero(~extends[idx])  # runs' first frames, among the valid ones
        continues = bool(extends[idx[0]])  # the first run extends the open track
        if continues:
            pos = np.concatenate(([0], pos))
        count = np.diff(np.append(pos, idx.size))
        last = pos + count - 1
        # frequency sums added left to right, as update() does (reduceat sums pairwise): the
        # mean frequency of a track does not depend on how the record was cut into blocks
        f_sum = np.empty(pos.size)
        fl = fv.tolist()
        cur = self._current  # the open track (extended by the first run when it continues)
        acc = cur.freq_sum if continues and cur is not None else 0.0
        bounds = [*pos.tolist(), idx.size]
        for r in range(pos.size):
            lo, hi = bounds[r], bounds[r + 1]
            acc = fl[lo] if r or not continues else acc + fl[lo]
            for x in fl[lo + 1 : hi]:
                acc += x
            f_sum[r] = acc
        a_max = np.maximum.reduceat(av, pos)
        # the first frame of each run's largest amplitude (update keeps the first maximum)
        run = np.repeat(np.arange(pos.size), count)
        at_max = np.flatnonzero(av == a_max[run])
        j_max = at_max[np.concatenate(([True], run[at_max[1:]] != run[at_max[:-1]]))]
        if continues:
            assert cur is not None
            cur.end = float(tv[last[0]])
            cur.freq_sum = float(f_sum[0])  # already includes the open track's sum
            cur.count += int(count[0])
            if a_max[0] > cur.peak_amplitude:
                cur.peak_amplitude, cur.peak_frequency = float(a_max[0]), float(fv[j_max[0]])
        first_new = 1 if continues else 0
        open_last = bool(valid[-1])  # the last run stays open unless an invalid frame follows
        if pos.size > first_new:
            self._close()
            done = np.arange(first_new, pos.size - (1 if open_last else 0))
            if done.size > self.max_tracks:  # stable: the earlier of equal tracks first
                done = np.sort(done[np.argsort(-a_max[done], kind='stable')[: self.max_tracks]])
            self._done.extend(_Track(*row) for row in zip(
                tv[pos[done]].tolist(), tv[last[done]].tolist(), f_sum[done].tolist(),
                count[done].tolist(), a_max[done].tolist(), fv[j_max[done]].tolist(), strict=True))
            self._prune()
            if open_last:
                r = pos.size - 1
                self._current = _Track(float(tv[pos[r]]), float(tv[last[r]]), float(f_sum[r]),
                                       int(count[r]), float(a_max[r]), float(fv[j_max[r]]))
        if not open_last:
            self._close()
        self._last_f = float(fv[-1])

    def _close(self) -> None:
        if self._current is not None:
            self._done.append(self._current)
            self._prune()
            self._current = None

    def _prune(self) -> None:
        if len(self._done) > 2 * self.max_tracks:
            self._done.sort(key=lambda tr: -tr.peak_amplitude)
            del self._done[self.max_tracks :]

    def tracks(self) -> list[dict[str, float]]:
        """Strongest tracks (start, end s; mean and peak frequency Hz; peak amplitude Pa), by time.

        The open track is included but stays open: a summary taken mid-record does not split it.
        """
        done = self._done if self._current is None else [*self._done, self._current]
        keep = sorted(done, key=lambda tr: -tr.peak_amplitude)[: self.max_tracks]
        return [
            {
                'start': tr.start,
                'end': tr.end,
                'mean_frequency': tr.freq_sum / tr.count,
                'peak_frequency': tr.peak_frequency,
                'peak_amplitude': tr.peak_amplitude,
            }
            for tr in sorted(keep, key=lambda tr: tr.start)
        ]
