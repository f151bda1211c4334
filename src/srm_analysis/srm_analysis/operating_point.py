"""Operating point of the QSHOD response model: r_b, T_s, A, H and Omega from p and T_i.

Reads the propellant data file (``srm_stand/data/propellants/<name>.yaml``): its
``density``, ``burning_rate`` and ``combustion_gas`` sections (owned by the synthetic
firings) and its ``response`` section (thermal and pyrolysis properties). Then

- r_b = a(T_i) p^n, a(T_i) = a_ref exp(sigma_p (T_i - T_ref))        (burning-rate law)
- T_s from the pyrolysis law m_s = B_s p^n_s exp(-E_s/(R T_s)), m_s = rho_p r_b (eq. 13),
  or a fixed T_s (``surface_temperature.model: fixed``)
- A, H, E from eq. 18; Omega = omega alpha_p / r_b^2 with alpha_p = lambda_p/(rho_p c) (eq. 2)

:func:`predict_at_operating_point` is the pure function behind the analysis node's live
``/analysis/response`` output (srm_interfaces/msg/ResponsePrediction). No rclpy here.

Motor-level quantities (equilibrium pressure, c*, sound speed, axial modes) are not
computed here: they come from :mod:`srm_stand.ballistics`, the model the synthetic
firings and the DC-shift reference use (:func:`load_motor` is its loader, re-exported).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from srm_analysis.errors import ResponseDataError, ResponseInputError
from srm_analysis.response import (
    ResponseResult,
    intrinsic_stability_limit,
    nonlinear_response,
    response_parameters,
)
from srm_stand.ballistics import load_motor  # re-exported: the one motor loader (Motor dataclass)

__all__ = [
    'OperatingPoint',
    'PropellantResponse',
    'ResponsePrediction',
    'burning_rate',
    'load_motor',
    'load_propellant_response',
    'omega_dimless',
    'operating_point',
    'parse_propellant_response',
    'predict_at_operating_point',
    'pyrolysis_log_prefactor',
    'response_at',
    'surface_temperature',
]

@dataclass(frozen=True)
class PropellantResponse:
    """The propellant properties the response model needs (SI units), parsed once."""

    name: str
    path: str
    rho_p: float
    """Density, kg/m^3."""
    a_ref: float
    """Burning-rate coefficient at T_ref, m/s/Pa^n."""
    n: float
    """Burning-rate pressure exponent."""
    sigma_p: float
    """Temperature sensitivity of the burning rate, 1/K."""
    T_ref: float
    """Reference grain temperature of a_ref, K."""
    c: float
    """Condensed-phase specific heat, J/(kg K)."""
    alpha_p: float
    """Thermal diffusivity lambda_p/(rho_p c), m^2/s (eq. 2)."""
    E_s_R: float
    """Pyrolysis activation temperature E_s/R, K (eq. 13)."""
    Q_s: float
    """Surface heat release, J/kg."""
    n_s: float
    """Pressure exponent of the pyrolysis law (eq. 13)."""
    T_s_model: str
    """'pyrolysis' (T_s from eq. 13) or 'fixed'."""
    T_s_fixed: float | None = None
    """T_s, K, for the fixed model."""
    ln_B_s: float | None = None
    """ln of B_s in SI (kg/(m^2 s Pa^n_s)), pyrolysis model."""


def _num(section: dict[str, Any], key: str, where: str, *, positive: bool = True,
         default: float | None = None) -> float:
    if key not in section:
        if default is not None:
            return default
        raise ResponseDataError(f'{where}.{key}: missing')
    try:
        value = float(section[key])
    except (TypeError, ValueError):
        raise ResponseDataError(f'{where}.{key}: not a number ({section[key]!r})') from None
    if not math.isfinite(value) or (positive and value <= 0.0):
        raise ResponseDataError(f'{where}.{key}: must be {"positive and " if positive else ""}finite, '
                                f'got {value!r}')
    return value


def _section(data: dict[str, Any], key: str, where: str) -> dict[str, Any]:
    sec = data.get(key)
    if not isinstance(sec, dict):
        raise ResponseDataError(f'{where}: section {key!r} missing or not a mapping')
    return sec


def pyrolysis_log_prefactor(*, m_s: float, p: float, T_s: float, E_s_R: float, n_s: float) -> float:
    """ln B_s (SI) of the pyrolysis law (eq. 13) anchored at one state: ``ln m_s - n_s ln p + E_s/(R T_s)``.

    In logs because B_s itself is ~1e8 in SI. ``m_s`` kg/(m^2 s), ``p`` Pa, ``T_s`` and
    ``E_s_R`` K.
    """
    return math.log(m_s) - n_s * math.log(p) + E_s_R / T_s


def parse_propellant_response(data: dict[str, Any]) -> PropellantResponse:
    """Build a :class:`PropellantResponse` from a loaded propellant data file (a dict).

    Raises
    ------
    ResponseDataError
        A needed key is missing or absurd; the message names ``file:section.key``.
    """
    path = str(data.get('_path', '<propellant>'))
    where = Path(path).name
    rho_p = _num(data, 'density', where)
    br = _section(data, 'burning_rate', where)
    wb = f'{where}:burning_rate'
    a_ref = _num(br, 'a_ref', wb)
    n = _num(br, 'n', wb, positive=False)
    sigma_p = _num(br, 'sigma_p', wb, positive=False)
    T_ref = _num(br, 'T_ref', wb)
    rs = _section(data, 'response', where)
    wr = f'{where}:response'
    c = _num(rs, 'c', wr)
    if 'alpha_p' in rs:
        alpha_p = _num(rs, 'alpha_p', wr)
    elif 'lambda_p' in rs:
        alpha_p = _num(rs, 'lambda_p', wr) / (rho_p * c)
    else:
        raise ResponseDataError(f'{wr}: give lambda_p (W/(m K)) or alpha_p (m^2/s)')
    E_s_R = _num(rs, 'E_s_R', wr)
    Q_s = _num(rs, 'Q_s', wr)
    n_s = _num(rs, 'n_s', wr, positive=False, default=0.0)
    ts = _section(rs, 'surface_temperature', wr)
    wt = f'{wr}.surface_temperature'
    model = ts.get('model')
    T_s_fixed = ln_B_s = None
    if model == 'fixed':
        T_s_fixed = _num(ts, 'T_s', wt)
    elif model == 'pyrolysis':
        if 'B_s' in ts:
            ln_B_s = math.log(_num(ts, 'B_s', wt))
        else:
            T_s_ref = _num(ts, 'T_s_ref', wt)
            p_ref = _num(ts, 'p_ref', wt)
            T_i_ref = _num(ts, 'T_i_ref', wt)
            r_ref = a_ref * math.exp(sigma_p * (T_i_ref - T_ref)) * p_ref**n
            ln_B_s = pyrolysis_log_prefactor(m_s=rho_p * r_ref, p=p_ref, T_s=T_s_ref, E_s_R=E_s_R, n_s=n_s)
    else:
        raise ResponseDataError(f"{wt}.model: must be 'pyrolysis' or 'fixed', got {model!r}")
    return PropellantResponse(
        name=str(data.get('name', where)), path=path, rho_p=rho_p, a_ref=a_ref, n=n, sigma_p=sigma_p,
        T_ref=T_ref, c=c, alpha_p=alpha_p, E_s_R=E_s_R, Q_s=Q_s, n_s=n_s, T_s_model=model,
        T_s_fixed=T_s_fixed, ln_B_s=ln_B_s,
    )


@functools.lru_cache(maxsize=32)
def _load_cached(name_or_path: str) -> PropellantResponse:
    from srm_stand.datafiles import load_yaml
    from srm_stand.errors import DataFileError
    try:
        data = load_yaml('propellants', name_or_path)
    except DataFileError as exc:          # one exception family for the node to catch
        raise ResponseDataError(str(exc)) from None
    return parse_propellant_response(data)


def load_propellant_response(propellant: str | Path | PropellantResponse) -> PropellantResponse:
    """Parse a propellant data file (shipped stem such as ``'dbp01'`` or a path), cached.

    The parse is cached per name (``load_propellant_response.cache_clear()`` after editing
    a file in a running process). A :class:`PropellantResponse` is returned as it is.

    Raises
    ------
    ResponseDataError
        Unknown name, missing file, invalid YAML or a malformed section.
    """
    if isinstance(propellant, PropellantResponse):
        return propellant
    return _load_cached(str(propellant))


load_propellant_response.cache_clear = _load_cached.cache_clear  # type: ignore[attr-defined]


# --------------------------------------------------------------------------- steady state

def _positive(value: ArrayLike, what: str) -> NDArray[np.float64]:
    """``value`` as a float array; ResponseInputError naming ``what`` unless positive and finite."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.size and not (arr.min() > 0.0 and arr.max() < math.inf):  # NaN fails both
        raise ResponseInputError(f'{what} must be positive and finite, got {float(arr.flat[0])!r}')
    return arr


def burning_rate(prop: PropellantResponse, *, p: ArrayLike, T_i: ArrayLike) -> NDArray[np.float64]:
    """Steady burning rate ``r_b = a_ref exp(sigma_p (T_i - T_ref)) p^n``, m/s.

    Parameters
    ----------
    prop : PropellantResponse
        Parsed propellant.
    p : array_like
        Mean chamber pressure, Pa.
    T_i : array_like
        Grain temperature, K.
    """
    p = _positive(p, 'p (mean pressure, Pa)')
    T_i = _positive(T_i, 'T_i (grain temperature, K)')
    return prop.a_ref * np.exp(prop.sigma_p * (T_i - prop.T_ref)) * p**prop.n


def surface_temperature(prop: PropellantResponse, *, p: ArrayLike, T_i: ArrayLike) -> NDArray[np.float64]:
    """Mean surface temperature T_s, K: fixed, or solved from eq. 13 with m_s = rho_p r_b.

    ``T_s = (E_s/R) / (ln B_s + n_s ln p - ln(rho_p r_b))``.

    Raises
    ------
    ResponseInputError
        The pyrolysis law has no positive solution at this (p, T_i).
    """
    if prop.T_s_model == 'fixed':
        return np.broadcast_to(np.float64(prop.T_s_fixed), np.broadcast(np.asarray(p), np.asarray(T_i)).shape)
    r_b = burning_rate(prop, p=p, T_i=T_i)
    denom = prop.ln_B_s + prop.n_s * np.log(np.asarray(p, dtype=np.float64)) - np.log(prop.rho_p * r_b)
    if np.any(denom <= 0.0):
        raise ResponseInputError(f'{prop.name}: pyrolysis law (eq. 13) has no positive T_s at '
                                 f'p = {float(np.min(p)):.4g} Pa, T_i = {float(np.min(T_i)):.4g} K')
    return prop.E_s_R / denom


def omega_dimless(*, freq_hz: ArrayLike, alpha_p: ArrayLike, r_b: ArrayLike) -> NDArray[np.float64]:
    """Dimensionless frequency ``Omega = 2 pi f alpha_p / r_b^2`` (eq. 6).

    Parameters
    ----------
    freq_hz : array_like
        Frequency f, Hz (>= 0).
    alpha_p : array_like
        Thermal diffusivity, m^2/s.
    r_b : array_like
        Burning rate, m/s.
    """
    f = np.asarray(freq_hz, dtype=np.float64)
    bad = ~(np.isfinite(f) & (f >= 0.0))
    if np.any(bad):
        raise ResponseInputError(f'frequency (Hz) must be finite and >= 0, got {float(f[bad].flat[0])!r}')
    r_b = np.asarray(r_b, dtype=np.float64)
    if np.any(r_b <= 0.0):
        raise ResponseInputError(f'r_b (burning rate, m/s) must be positive, got {float(np.min(r_b))!r}')
    return 2.0 * np.pi * f * np.asarray(alpha_p, dtype=np.float64) / (r_b * r_b)


@dataclass(frozen=True)
class OperatingPoint:
    """Steady state of one (p, T_i): r_b, T_s and the groups of eq. 18."""

    p: float
    """Mean pressure, Pa."""
    T_i: float
    """Grain temperature, K."""
    r_b: float
    """Burning rate, m/s."""
    T_s: float
    """Surface temperature, K."""
    A: float
    H: float
    E: float
    alpha_p: float
    """Thermal diffusivity, m^2/s."""
    n: float
    n_s: float

    @property
    def A_limit(self) -> float:  # noqa: N802 (paper notation)
        """Intrinsic-stability limit (1 + H)/(1 - H)^2 of A (inf for H >= 1)."""
        return float(intrinsic_stability_limit(self.H))


def operating_point(prop: PropellantResponse, *, p: float, T_i: float,
                    T_s: float | None = None) -> OperatingPoint:
    """r_b, T_s, A, H, E at mean pressure ``p`` (Pa) and grain temperature ``T_i`` (K).

    ``T_s`` (K), when given, overrides the propellant's surface-temperature model.
    """
    r_b = float(burning_rate(prop, p=p, T_i=T_i))
    T_s_val = float(surface_temperature(prop, p=p, T_i=T_i)) if T_s is None else float(T_s)
    g = response_parameters(T_s=T_s_val, T_i=T_i, E_s_R=prop.E_s_R, Q_s=prop.Q_s, c=prop.c)
    return OperatingPoint(p=float(p), T_i=float(T_i), r_b=r_b, T_s=T_s_val, A=float(g.A), H=float(g.H),
                          E=float(g.E), alpha_p=prop.alpha_p, n=prop.n, n_s=prop.n_s)


def response_at(prop: PropellantResponse, *, p: float, T_i: float, freq_hz: ArrayLike,
                p_ratio: ArrayLike = 0.0, T_s: float | None = None) -> tuple[OperatingPoint, ResponseResult]:
    """Operating point and R_lin, R_nl at physical frequencies ``freq_hz`` (Hz)."""
    op = operating_point(prop, p=p, T_i=T_i, T_s=T_s)
    Om = omega_dimless(freq_hz=freq_hz, alpha_p=op.alpha_p, r_b=op.r_b)
    R_lin, R_nl = nonlinear_response(Omega=Om, A=op.A, H=op.H, E=op.E, n=op.n, n_s=op.n_s, p_ratio=p_ratio)
    return op, ResponseResult(A=np.float64(op.A), H=np.float64(op.H), E=np.float64(op.E), Omega=Om,
                              R_lin=R_lin, R_nl=R_nl)


# --------------------------------------------------------------------------- live output

@dataclass(frozen=True)
class ResponsePrediction:
    """Predicted response at the current operating point (msg ResponsePrediction).

    All values SI; complex responses are split into real and imaginary parts by
    :mod:`srm_analysis.response_msg`.
    """

    propellant: str
    grain_temperature: float
    """T_i, K."""
    p_mean: float
    """Smoothed mean chamber pressure, Pa."""
    burning_rate: float
    """r_b at (p_mean, T_i), m/s."""
    surface_temperature: float
    """T_s, K."""
    alpha_p: float
    """Thermal diffusivity, m^2/s."""
    A: float
    H: float
    E: float
    A_limit: float
    """Intrinsic-stability limit of A, (1 + H)/(1 - H)^2 (inf if H >= 1)."""
    f_dominant: float
    """Dominant frequency, Hz."""
    omega_dimless: float
    """Omega of f_dominant."""
    amplitude_ratio: float
    """Measured peak-to-peak fluctuation / mean pressure."""
    p_ratio: float
    """p'/p_mean = amplitude_ratio / 2 (p' is the amplitude, eq. 3)."""
    R_lin: complex
    R_nl: complex
    mode_frequencies: tuple[float, ...] = ()
    """Predicted axial-mode frequencies, Hz."""
    mode_omega_dimless: tuple[float, ...] = ()
    mode_R_lin_re: tuple[float, ...] = ()
    """Re(R_lin) at each mode (susceptibility indicator: > 0 drives the mode)."""
    mode_R_nl_re: tuple[float, ...] = ()
    """Re(R_nl) at each mode at the measured p_ratio."""


def predict_at_operating_point(propellant: str | Path | PropellantResponse, *, T_i: float, p_mean: float,
                               f_dominant: float, amplitude_ratio: float,
                               mode_frequencies: ArrayLike = ()) -> ResponsePrediction:
    """Predicted R_lin and R_nl at the live operating point (pure; ~0.1 ms per call).

    Parameters
    ----------
    propellant : str, Path or PropellantResponse
        Shipped propellant stem (``'dbp01'``), data-file path, or a parsed propellant. The
        parse is cached, so passing the name on every status hop is cheap.
    T_i : float
        Grain temperature, K (the analysis node's parameter / FiringInfo).
    p_mean : float
        Smoothed mean chamber pressure, Pa (> 0: call only while burning).
    f_dominant : float
        Dominant frequency of the fluctuation, Hz (>= 0).
    amplitude_ratio : float
        Peak-to-peak of the band-passed fluctuation over the mean, as the analysis
        defines it; the model's p'/p_mean is half of it. Must be in [0, 2).
    mode_frequencies : array_like, optional
        Predicted axial-mode frequencies, Hz (``srm_stand.ballistics.axial_mode_frequencies``).

    Raises
    ------
    ResponseError
        Absurd inputs (the node should catch it and skip the hop), or an operating point
        where the model is singular (E <= 2, T_s <= T_i).
    """
    prop = load_propellant_response(propellant)
    amp = float(amplitude_ratio)
    if not (math.isfinite(amp) and 0.0 <= amp < 2.0):
        raise ResponseInputError(f'amplitude_ratio (peak-to-peak / mean) must be in [0, 2), got {amp!r}')
    p_ratio = amp / 2.0
    op = operating_point(prop, p=p_mean, T_i=T_i)
    modes = np.atleast_1d(np.asarray(mode_frequencies, dtype=np.float64))
    freqs = np.concatenate(([float(f_dominant)], modes))
    Om = omega_dimless(freq_hz=freqs, alpha_p=op.alpha_p, r_b=op.r_b)
    R_lin, R_nl = nonlinear_response(Omega=Om, A=op.A, H=op.H, E=op.E, n=op.n, n_s=op.n_s, p_ratio=p_ratio)
    return ResponsePrediction(
        propellant=prop.name, grain_temperature=op.T_i, p_mean=op.p, burning_rate=op.r_b,
        surface_temperature=op.T_s, alpha_p=op.alpha_p, A=op.A, H=op.H, E=op.E, A_limit=op.A_limit,
        f_dominant=float(f_dominant), omega_dimless=float(Om[0]), amplitude_ratio=amp, p_ratio=p_ratio,
        R_lin=complex(R_lin[0]), R_nl=complex(R_nl[0]),
        mode_frequencies=tuple(modes.tolist()), mode_omega_dimless=tuple(Om[1:].tolist()),
        mode_R_lin_re=tuple(R_lin.real[1:].tolist()), mode_R_nl_re=tuple(R_nl.real[1:].tolist()),
    )
