"""Mean chamber pressure by kernel smoothing, oscillation amplitude, and the DC-shift reference.

Mean pressure (the paper's "Kernel smoothing curve", conclusions / Fig. 4 detail A) is the
Nadaraya-Watson estimate with a Gaussian kernel of standard deviation ``sigma``
(default 20 ms), truncated at ``+-4 sigma``:

* ``'centred'`` (default): symmetric kernel at the frame centre. In live mode the value
  for time ``t`` exists once the samples up to ``t + 4 sigma`` (80 ms) have arrived; the
  status of a frame is published when the frame ends (``t + nperseg / 2 / fs``, 102 ms
  with the defaults), so the mean adds no lag of its own.
* ``'causal'``: half-Gaussian ending at the frame's last sample: the mean is current
  when the frame's last block arrives, but it lags the true mean by the kernel's mean
  delay ``sigma sqrt(2 / pi)`` (16 ms) during ramps.

A Gaussian of ``sigma = 20 ms`` passes ``exp(-(2 pi f sigma)^2 / 2)`` of an oscillation
at ``f``: 0.04 at 20 Hz, below 1e-3 at 30 Hz, so the oscillations (20-1500 Hz) do not leak
into the mean while a 0.2 s DC shift is followed.

Oscillation amplitude: peak-to-peak and RMS, over a window centred on the frame, of the
pressure band-passed by a causal Butterworth filter (order 4 per edge, 20-1500 Hz) whose
state is carried across blocks. Amplitude ratio ``p'/p_mean`` = peak-to-peak / mean.

DC shift: ``p_mean - p_ref`` and ``(p_mean - p_ref) / p_ref`` against either the model's
equilibrium pressure for the grain temperature, or a nominal firing's smoothed curve (a
reference bag) aligned on ignition (first time the mean reaches ``ignition_pressure``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.signal

from srm_analysis.errors import AnalysisConfigError, AnalysisReferenceError

__all__ = [
    'BandPass',
    'ModelReference',
    'PressureReference',
    'ReferenceCurve',
    'equilibrium_pressure',
    'kernel_weights',
    'smooth_series',
]

SMOOTHING_MODES = ('centred', 'causal')


def kernel_weights(*, sigma: float, fs: float, mode: str = 'centred', truncate: float = 4.0) -> np.ndarray:
    """Normalised Gaussian kernel weights over ``+-truncate sigma`` (centred) or ``[-truncate sigma, 0]``.

    Returns
    -------
    numpy.ndarray
        Weights summing to 1; for ``'centred'`` of odd length with the centre in the
        middle, for ``'causal'`` ending at lag 0 (last element = newest sample).
    """
    if not (np.isfinite(sigma) and sigma > 0):
        raise AnalysisConfigError(f'smoothing_sigma must be positive, got {sigma!r}')
    if mode not in SMOOTHING_MODES:
        raise AnalysisConfigError(f"smoothing_mode must be 'centred' or 'causal', got {mode!r}")
    half = max(1, round(truncate * sigma * fs))
    lags = np.arange(-half, half + 1 if mode == 'centred' else 1) / fs
    w = np.exp(-0.5 * (lags / sigma) ** 2)
    return w / w.sum()


def smooth_series(x: np.ndarray, *, sigma: float, fs: float) -> np.ndarray:
    """Centred Gaussian kernel smoothing of a whole series (edges renormalised), same length."""
    w = kernel_weights(sigma=sigma, fs=fs, mode='centred')
    num = scipy.signal.oaconvolve(x, w, mode='same')
    # the weights inside the series at each sample (1 away from the edges): partial sums of w
    h = w.size // 2
    i = np.arange(x.size)
    c = np.concatenate(([0.0], np.cumsum(w)))
    den = c[np.minimum(i + h, 2 * h) + 1] - c[np.maximum(h + i - x.size + 1, 0)]
    return num / den


class BandPass:
    """Streaming Butterworth band-pass (second-order sections, state kept across blocks).

    Parameters
    ----------
    low, high : float
        Band edges, Hz (``high`` is clamped to 0.45 fs).
    fs : float
        Sample rate, Hz.
    order : int
        Butterworth order per edge.
    """

    def __init__(self, *, low: float, high: float, fs: float, order: int = 4) -> None:
        high_eff = min(high, 0.45 * fs)
        if not (0 < low < high_eff):
            raise AnalysisConfigError(
                f'band-pass edges must satisfy 0 < bandpass_low < bandpass_high < 0.45 fs, '
                f'got {low:g}, {high:g} Hz at fs {fs:g} Hz'
            )
        self.sos = scipy.signal.butter(order, [low, high_eff], btype='bandpass', fs=fs, output='sos')
        self._zi0 = scipy.signal.sosfilt_zi(self.sos)
        self._zi: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the state; the next sample initialises it at steady state."""
        self._zi = None

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Filter the next contiguous samples."""
        if x.size == 0:
            return x.copy()
        y, self._zi = scipy.signal.sosfilt(self.sos, x, zi=self._state(x))
        return y

    def _state(self, x: np.ndarray) -> np.ndarray:
        # Steady state for a constant input x[0]: no start-up step response.
        return self._zi0 * x[0] if self._zi is None else self._zi

    @staticmethod
    def many(filters: Sequence[BandPass], rows: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
        """Row ``i`` of ``rows`` (shape ``(k, n)``, ``n >= 1``) through ``filters[i]``, all of one
        design (the same ``sos``), in one ``sosfilt`` call: row by row the numbers of calling
        each filter in turn (tested), for one call's overhead instead of ``k``.

        Returns the outputs and each filter's next state, not applied: :meth:`restore` it once
        the samples are really taken.
        """
        zi = np.stack([f._state(r) for f, r in zip(filters, rows, strict=True)], axis=1)
        y, zf = scipy.signal.sosfilt(filters[0].sos, rows, axis=-1, zi=zi)
        return y, [zf[:, i, :] for i in range(len(filters))]

    def restore(self, state: np.ndarray) -> None:
        """Continue from ``state`` (from :meth:`many`)."""
        self._zi = state


def equilibrium_pressure(*, motor: str | Path, propellant: str | Path | None,
                         grain_temperature: float) -> float:
    """Steady chamber pressure of the motor at grain temperature ``T_i``, Pa (DC-shift reference).

    ``srm_stand.ballistics.equilibrium_pressure`` at ignition (web 0): the mass balance
    ``p A_t / c* = (rho_p - rho_g) A_b a(T_i) p^n`` that the synthetic firings' plateau
    follows; ``propellant`` defaults to the motor's.

    Raises
    ------
    AnalysisReferenceError
        A data file is missing or lacks a needed value, or ``T_i`` is out of range.
    """
    from srm_stand import ballistics
    from srm_stand.errors import SrmStandError

    if not (np.isfinite(grain_temperature) and grain_temperature > 0):
        raise AnalysisReferenceError(f'grain_temperature must be positive (K), got {grain_temperature!r}')
    try:
        m = ballistics.load_motor(motor)
        prop = ballistics.load_propellant(propellant or m.propellant)
        return float(ballistics.equilibrium_pressure(m, prop, T_i=float(grain_temperature)))
    except SrmStandError as exc:
        raise AnalysisReferenceError(f'equilibrium pressure: {exc}') from None


class PressureReference:
    """Reference mean pressure as a function of time since ignition, Pa."""

    kind = 'none'
    description = ''

    def value(self, tau: np.ndarray) -> np.ndarray:
        """Reference pressure at ``tau`` s after ignition (NaN where undefined)."""
        return np.full(np.shape(tau), np.nan)


@dataclass
class ModelReference(PressureReference):
    """Constant model equilibrium pressure ``p_eq`` (Pa) for the grain temperature."""

    p_eq: float
    description: str = ''
    kind = 'model'

    def value(self, tau: np.ndarray) -> np.ndarray:
        return np.full(np.shape(tau), self.p_eq)


@dataclass
class ReferenceCurve(PressureReference):
    """A nominal firing's smoothed pressure: samples ``p`` (Pa) at ``tau`` (s after ignition)."""

    tau: np.ndarray
    p: np.ndarray
    description: str = ''
    kind = 'bag'

    def value(self, tau: np.ndarray) -> np.ndarray:
        return np.interp(tau, self.tau, self.p, left=np.nan, right=np.nan)

    @classmethod
    def from_samples(
        cls,
        samples: np.ndarray,
        *,
        fs: float,
        sigma: float,
        ignition_pressure: float,
        description: str = '',
        step: float = 1e-3,
    ) -> ReferenceCurve:
        """Smooth a whole channel (NaN gaps interpolated) and align it on ignition.

        Raises
        ------
        AnalysisReferenceError
            The channel never reaches ``ignition_pressure``.
        """
        x = np.asarray(samples, dtype=np.float64)
        good = np.isfinite(x)
        if not good.any():
            raise AnalysisReferenceError(f'{description}: reference channel holds no valid sample')
        if not good.all():
            idx = np.arange(len(x))
            x = np.interp(idx, idx[good], x[good])
        dec = max(1, round(step * fs))
        n = len(x) // dec * dec
        xd = x[:n].reshape(-1, dec).mean(axis=1)
        fsd = fs / dec
        sm = smooth_series(xd, sigma=sigma, fs=fsd)
        t = (np.arange(len(sm)) * dec + (dec - 1) / 2.0) / fs
        above = np.nonzero(sm >= ignition_pressure)[0]
        if above.size == 0:
            raise AnalysisReferenceError(
                f'{description}: reference never reaches ignition_pressure {ignition_pressure:g} Pa'
            )
        i = int(above[0])
        t_ign = t[i] if i == 0 else np.interp(ignition_pressure, sm[i - 1 : i + 1], t[i - 1 : i + 1])
        return cls(tau=t - t_ign, p=sm, description=description)

    @classmethod
    def from_bag(
        cls, path: str | Path, *, sensor_id: str = '', sigma: float, ignition_pressure: float
    ) -> ReferenceCurve:
        """Reference curve of a pressure channel of a canonical bag (first one if no ``sensor_id``)."""
        from srm_stand.bag_io import PRESSURE_BLOCK_TOPIC, read_channels
        from srm_stand.errors import BagError

        try:
            channels = read_channels(path, topics=(PRESSURE_BLOCK_TOPIC,))
        except BagError as exc:
            raise AnalysisReferenceError(f'reference_bag: {exc}') from None
        if sensor_id and sensor_id not in channels:
            raise AnalysisReferenceError(
                f'reference_bag {path}: no pressure sensor {sensor_id!r} (has {", ".join(sorted(channels))})'
            )
        ch = channels[sensor_id] if sensor_id else channels[sorted(channels)[0]]
        return cls.from_samples(
            ch.samples,
            fs=ch.sample_rate,
            sigma=sigma,
            ignition_pressure=ignition_pressure,
            description=f'{path}:{ch.sensor_id}',
        )
