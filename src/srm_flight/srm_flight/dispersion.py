"""Dispersion (Monte Carlo) of the flight around a measured firing, and safety intervals.

The uncertain inputs and their distributions come from the ``dispersion`` section of the
rocket data file (:class:`DispersionSpec`; docs/flight.md "Dispersion"): thrust
misalignment angle and offset (both signs in the pitch plane), structure mass, drag factor,
elevation, launcher tip-off, head/tail wind (surface speed, profile, frozen gusts), grain
temperature in a band, thrust calibration and the measured thrust's own noise.

Grain temperature: the measured thrust at ``T_meas`` is turned into the thrust at ``T``
through :mod:`srm_stand.ballistics` (no fixed factor): the quasi-steady chamber pressure
scales by ``k = p_eq(T) / p_eq(T_meas)`` (:func:`~srm_stand.ballistics.equilibrium_pressure`,
the paper's ``a(T) = a_ref exp(sigma_p (T - T_ref))``), the burning rate by
``s = r_b(p_eq(T), T) / r_b(p_eq(T_meas), T_meas)`` (:func:`~srm_stand.ballistics.burning_rate`),
so the thrust at ``T`` is ``F_T(t) = C_F(k p) k p A_t`` with ``p = p(s t)`` the chamber
pressure of the measured thrust (inverted from ``F = C_F(p) p A_t`` of
:func:`~srm_stand.ballistics.thrust_coefficient`), burning ``1/s`` times as long.

Every input has its own random stream (``SeedSequence(seed).spawn``), so a run is
reproducible from its seed and switching one spread off leaves the draws of the others
unchanged. Samples are integrated together by :class:`srm_flight.batch.BatchFlight`
(split over ``workers`` processes). This module never imports rclpy.
"""

from __future__ import annotations

import itertools
import math
import os
import warnings
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from srm_flight.batch import (
    IMPACT,
    STATUS_TEXT,
    BatchFlight,
    BatchThrust,
    Outcome,
    SampleInputs,
    WindProfile,
)
from srm_flight.dynamics import ModelOptions
from srm_flight.errors import DispersionError, FlightError
from srm_flight.rocket import Rocket
from srm_flight.thrust import ThrustCurve

__all__ = [
    'INPUTS',
    'MAX_SAMPLES',
    'Dispersion',
    'DispersionSpec',
    'Distribution',
    'TemperatureScaling',
    'bootstrap_interval',
    'estimate_noise',
    'load_spec',
    'run_dispersion',
    'sample_inputs',
]

#: The uncertain inputs, in draw order (each has its own random stream).
INPUTS = (
    'misalignment_angle',
    'misalignment_offset',
    'structure_mass',
    'drag_factor',
    'elevation_deg',
    'tipoff',
    'wind_surface',
    'gust',
    'grain_temperature',
    'thrust_calibration',
    'thrust_noise',
)
#: Largest number of samples of one run.
MAX_SAMPLES = 100_000
_CHUNK = 1000
_UNITS = {
    'misalignment_angle': 'rad',
    'misalignment_offset': 'm',
    'structure_mass': 'kg',
    'drag_factor': '',
    'elevation_deg': 'deg',
    'tipoff': 'rad/s',
    'wind_surface': 'm/s',
    'gust': 'm/s rms',
    'grain_temperature': 'K',
    'thrust_calibration': '',
    'thrust_noise': 'N',
}


@dataclass(frozen=True)
class Distribution:
    """One input's distribution.

    Attributes
    ----------
    dist : {'normal', 'uniform'}
    mean : float or str
        A number, ``'nominal'`` (the deterministic flight's value) or ``'measured'``.
    sigma : float
        Standard deviation (normal), >= 0.
    half_width : float
        Half width (uniform), >= 0; its standard deviation is ``half_width / sqrt(3)``.
    """

    dist: str = 'normal'
    mean: float | str = 'nominal'
    sigma: float = 0.0
    half_width: float = 0.0

    @property
    def std(self) -> float:
        """Standard deviation of the distribution."""
        return self.sigma if self.dist == 'normal' else self.half_width / math.sqrt(3.0)

    def centre(self, nominal: float) -> float:
        """The mean as a number (``nominal`` for 'nominal'/'measured')."""
        return nominal if isinstance(self.mean, str) else float(self.mean)

    def draw(self, rng: np.random.Generator, n: int, nominal: float) -> np.ndarray:
        """``n`` values around :meth:`centre` (exactly the centre when the spread is 0)."""
        c = self.centre(nominal)
        if self.std == 0.0:
            return np.full(n, c)
        if self.dist == 'normal':
            return c + self.sigma * rng.standard_normal(n)
        return c + self.half_width * rng.uniform(-1.0, 1.0, n)


@dataclass(frozen=True)
class DispersionSpec:
    """Distributions of the uncertain inputs (the rocket file's ``dispersion`` section).

    Attributes
    ----------
    inputs : dict
        Input name (:data:`INPUTS` without gust/noise) -> :class:`Distribution`.
    gust_sigma : float
        Rms of the frozen gusts, m/s.
    wind_profile : WindProfile
    noise_sigma : float or str
        Thrust noise standard deviation, N, or ``'measured'``.
    noise_scale : float
        Multiplier of the noise sigma.
    unstable_alpha_deg : float
        |alpha| above which a flight counts as unstable, deg.
    source : str
        Data file.
    """

    inputs: dict[str, Distribution] = field(default_factory=dict)
    gust_sigma: float = 0.0
    wind_profile: WindProfile = field(default_factory=WindProfile)
    noise_sigma: float | str = 0.0
    noise_scale: float = 1.0
    unstable_alpha_deg: float = 20.0
    source: str = ''

    def dist(self, name: str) -> Distribution:
        """Distribution of one input (a zero spread around 'nominal' if not given)."""
        return self.inputs.get(name, Distribution())

    def std(self, name: str, *, measured_noise: float = 0.0) -> float:
        """One-sigma spread of an input (gust rms, noise sigma included)."""
        if name == 'gust':
            return self.gust_sigma
        if name == 'thrust_noise':
            base = measured_noise if self.noise_sigma == 'measured' else float(self.noise_sigma)
            return base * self.noise_scale
        return self.dist(name).std

    def only(self, *names: str) -> DispersionSpec:
        """This spec with every spread but ``names`` set to zero (centres kept)."""
        ins = {
            k: (d if k in names else replace(d, sigma=0.0, half_width=0.0)) for k, d in self.inputs.items()
        }
        return replace(
            self,
            inputs=ins,
            gust_sigma=self.gust_sigma if 'gust' in names else 0.0,
            noise_scale=self.noise_scale if 'thrust_noise' in names else 0.0,
        )

    def zero(self) -> DispersionSpec:
        """Every spread zero (centres kept)."""
        return self.only()

    def with_nominal_centres(self) -> DispersionSpec:
        """Every mean set to 'nominal' (the deterministic flight), spreads kept."""
        ins = {
            k: replace(d, mean='measured' if k == 'grain_temperature' else 'nominal')
            for k, d in self.inputs.items()
        }
        return replace(self, inputs=ins)


def _num(raw: Any, where: str, *, lo: float = -math.inf, allow: tuple[str, ...] = ()) -> float | str:
    if isinstance(raw, str) and raw in allow:
        return raw
    try:
        v = float(raw)
    except (TypeError, ValueError):
        extra = f' or {" / ".join(repr(a) for a in allow)}' if allow else ''
        raise DispersionError(f'{where} = {raw!r} is not a number{extra}') from None
    if not math.isfinite(v):
        raise DispersionError(f'{where} = {v!r} is not finite')
    if v < lo:
        raise DispersionError(f'{where} = {v:g} must be >= {lo:g}')
    return v


def spec_from_dict(data: Mapping[str, Any], *, source: str) -> DispersionSpec:
    """Parse a ``dispersion`` section (see the shipped r127.yaml); DispersionError if malformed."""
    if not isinstance(data, Mapping):
        raise DispersionError(f'{source}: dispersion must be a mapping')
    ins: dict[str, Distribution] = {}
    for name in INPUTS:
        if name in ('gust', 'thrust_noise') or name not in data:
            continue
        d = data[name]
        where = f'{source}: dispersion.{name}'
        if not isinstance(d, Mapping):
            raise DispersionError(f'{where} must be a mapping (dist, mean, sigma | half_width)')
        kind = d.get('dist', 'normal')
        if kind not in ('normal', 'uniform'):
            raise DispersionError(f"{where}.dist = {kind!r} is not 'normal' or 'uniform'")
        mean = _num(d.get('mean', 'nominal'), f'{where}.mean', allow=('nominal', 'measured'))
        if kind == 'normal':
            if 'half_width' in d:
                raise DispersionError(f'{where}: a normal distribution takes sigma, not half_width')
            ins[name] = Distribution(
                'normal', mean, float(_num(d.get('sigma', 0.0), f'{where}.sigma', lo=0.0))
            )
        else:
            if 'sigma' in d:
                raise DispersionError(f'{where}: a uniform distribution takes half_width, not sigma')
            hw = float(_num(d.get('half_width', 0.0), f'{where}.half_width', lo=0.0))
            ins[name] = Distribution('uniform', mean, half_width=hw)
    unknown = sorted(set(data) - set(INPUTS) - {'wind_profile', 'unstable_alpha_deg', '_path'})
    if unknown:
        raise DispersionError(
            f'{source}: dispersion: unknown input(s) {", ".join(unknown)} (known: {", ".join(INPUTS)})'
        )
    gust = data.get('gust', {}) or {}
    gust_sigma = float(_num(gust.get('sigma', 0.0), f'{source}: dispersion.gust.sigma', lo=0.0))
    wl = gust.get('wavelengths', [150.0, 400.0, 1200.0])
    try:
        wl = tuple(float(w) for w in wl)
    except (TypeError, ValueError):
        raise DispersionError(f'{source}: dispersion.gust.wavelengths must be a list of lengths, m') from None
    if not wl or any(not (w > 0.0) for w in wl):
        raise DispersionError(f'{source}: dispersion.gust.wavelengths must be > 0 m')
    wp = data.get('wind_profile', {}) or {}
    kind = wp.get('kind', 'power')
    if kind == 'power':
        profile = WindProfile(
            kind='power',
            exponent=float(
                _num(wp.get('exponent', 1 / 7), f'{source}: dispersion.wind_profile.exponent', lo=0.0)
            ),
            y_ref=float(
                _num(
                    wp.get('reference_height', 10.0),
                    f'{source}: dispersion.wind_profile.reference_height',
                    lo=1e-3,
                )
            ),
            y_top=float(_num(wp.get('top', 1000.0), f'{source}: dispersion.wind_profile.top', lo=1.0)),
            gust_wavelengths=wl,
        )
    elif kind == 'table':
        try:
            alt = tuple(float(v) for v in wp['altitude_m'])
            fac = tuple(float(v) for v in wp['factor'])
        except (KeyError, TypeError, ValueError):
            raise DispersionError(
                f'{source}: dispersion.wind_profile (table) needs altitude_m and factor lists of numbers'
            ) from None
        if len(alt) < 2 or len(alt) != len(fac) or np.any(np.diff(alt) <= 0):
            raise DispersionError(
                f'{source}: dispersion.wind_profile: altitude_m must increase and match factor in length'
            )
        profile = WindProfile(kind='table', altitude=alt, factor=fac, gust_wavelengths=wl)
    else:
        raise DispersionError(f"{source}: dispersion.wind_profile.kind = {kind!r} is not 'power' or 'table'")
    noise = data.get('thrust_noise', {}) or {}
    noise_sigma = _num(
        noise.get('sigma', 0.0), f'{source}: dispersion.thrust_noise.sigma', lo=0.0, allow=('measured',)
    )
    noise_scale = float(_num(noise.get('scale', 1.0), f'{source}: dispersion.thrust_noise.scale', lo=0.0))
    ua = float(_num(data.get('unstable_alpha_deg', 20.0), f'{source}: dispersion.unstable_alpha_deg', lo=0.0))
    return DispersionSpec(
        inputs=ins,
        gust_sigma=gust_sigma,
        wind_profile=profile,
        noise_sigma=noise_sigma,
        noise_scale=noise_scale,
        unstable_alpha_deg=ua,
        source=source,
    )


def load_spec(rocket: Rocket | str) -> DispersionSpec:
    """The ``dispersion`` section of a rocket data file (empty spec if it has none)."""
    from srm_stand.datafiles import load_yaml
    from srm_stand.errors import DataFileError

    name = rocket.source if isinstance(rocket, Rocket) else rocket
    try:
        data = load_yaml('rockets', name, package='srm_flight')
    except DataFileError as exc:
        raise DispersionError(str(exc)) from None
    src = data.pop('_path')
    if 'dispersion' not in data:
        return DispersionSpec(source=src)
    return spec_from_dict(data['dispersion'], source=src)


# -- thrust at another grain temperature -------------------------------------------------------
class TemperatureScaling:
    """Measured thrust at grain temperature ``T_meas`` moved to other temperatures (ballistics).

    Parameters
    ----------
    motor : str
        srm_stand motor data file (its propellant gives sigma_p, n, the nozzle C_F).
    T_meas : float
        Grain temperature of the measured firing, K.
    """

    def __init__(self, motor: str, T_meas: float) -> None:
        from srm_flight.thrust import nozzle_from_motor
        from srm_stand import ballistics
        from srm_stand.errors import SrmStandError

        self._b = ballistics
        self.nozzle = nozzle_from_motor(motor)
        self.motor, self.prop = self.nozzle.motor, self.nozzle.propellant
        try:
            self.T_meas = ballistics.check_grain_temperature(T_meas)
            self.p_meas = float(ballistics.equilibrium_pressure(self.motor, self.prop, T_i=self.T_meas))
        except SrmStandError as exc:
            raise DispersionError(f'measured grain temperature: {exc}') from None
        self.r_meas = float(ballistics.burning_rate(self.prop, p=self.p_meas, T_i=self.T_meas))
        p = np.geomspace(1e4, 1e8, 4001)
        F = self.nozzle.thrust(p)
        ok = np.concatenate([[True], np.diff(F) > 0]) & (F > 0)
        self._p, self._F = p[ok], F[ok]

    def factors(self, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(k, s)``: pressure and burning-rate ratios to the measured firing at temperatures ``T`` K."""
        from srm_stand.errors import SrmStandError

        T = np.asarray(T, float)
        k = np.ones_like(T)
        s = np.ones_like(T)
        for val in np.unique(T):
            if val == self.T_meas:
                continue
            try:
                p = float(self._b.equilibrium_pressure(self.motor, self.prop, T_i=float(val)))
                r = float(self._b.burning_rate(self.prop, p=p, T_i=float(val)))
            except SrmStandError as exc:
                raise DispersionError(f'grain temperature band: {exc}') from None
            sel = val == T
            k[sel] = p / self.p_meas
            s[sel] = r / self.r_meas
        return k, s

    def pressure_of(self, F: np.ndarray) -> np.ndarray:
        """Chamber pressure, Pa, giving thrust ``F`` N through C_F(p) p A_t (inverse)."""
        return np.interp(F, self._F, self._p)

    def thrust_rows(self, F: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Rows ``C_F(k p) k p A_t`` for the measured thrust ``F`` (0 where F is 0)."""
        p = self.pressure_of(F)
        rows = self.nozzle.thrust(np.outer(k, p))
        return np.where(F[None, :] > 0.0, rows, 0.0)

    def mass_flow_rows(self, F: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Nozzle mass flow rows, kg/s, at pressures ``k p(F)``."""
        p = self.pressure_of(F)
        return np.where(F[None, :] > 0.0, self.nozzle.mass_flow(np.outer(k, p)), 0.0)


def estimate_noise(curve: ThrustCurve) -> float:
    """White-noise standard deviation of a thrust record, N.

    ``1.4826 MAD(d2) / sqrt(6)`` of the second difference ``d2`` over the burn (robust to
    the trend; what is left includes fast real oscillations, so it bounds the noise).
    """
    F = np.asarray(curve.F, float)
    sel = (curve.t > 0.0) & (curve.t <= curve.burnout_time)
    if sel.sum() < 5:
        return 0.0
    d2 = np.diff(F[sel], 2)
    mad = float(np.median(np.abs(d2 - np.median(d2))))
    return 1.4826 * mad / math.sqrt(6.0)


# -- sampling ----------------------------------------------------------------------------------
@dataclass
class _Draws:
    inputs: SampleInputs
    T: np.ndarray
    gain: np.ndarray
    noise_sigma: float
    noise_seed: np.random.SeedSequence


def sample_inputs(
    rocket: Rocket,
    spec: DispersionSpec,
    *,
    n: int,
    elevation_deg: float,
    T_meas: float,
    seed: int | None,
    measured_noise: float = 0.0,
    options: ModelOptions | None = None,
) -> _Draws:
    """Draw ``n`` samples of every input (each from its own stream of ``seed``)."""
    o = options or ModelOptions()
    streams = dict(zip(INPUTS, np.random.SeedSequence(seed).spawn(len(INPUTS)), strict=True))
    rng = {k: np.random.default_rng(v) for k, v in streams.items()}
    inp = SampleInputs.nominal(
        rocket, n, elevation_deg=elevation_deg, options=o, n_gust=len(spec.wind_profile.gust_wavelengths)
    )
    d = spec.dist
    if o.misalignment:
        inp.delta = d('misalignment_angle').draw(rng['misalignment_angle'], n, rocket.delta)
        inp.e = d('misalignment_offset').draw(rng['misalignment_offset'], n, rocket.e)
    m_s = d('structure_mass').draw(rng['structure_mass'], n, rocket.m_s)
    if np.any(m_s <= 0.0):
        raise DispersionError(
            f'{spec.source}: dispersion.structure_mass draws a mass <= 0 kg (sigma too large)'
        )
    inp.m_s = m_s
    inp.I_s = rocket.I_s * m_s / rocket.m_s
    inp.drag_factor = np.maximum(d('drag_factor').draw(rng['drag_factor'], n, 1.0), 0.0)
    el = d('elevation_deg').draw(rng['elevation_deg'], n, elevation_deg)
    if np.any((el <= 0.0) | (el >= 90.0)):
        raise DispersionError(f'{spec.source}: dispersion.elevation_deg draws elevations outside (0, 90) deg')
    inp.elevation = np.radians(el)
    inp.tipoff = d('tipoff').draw(rng['tipoff'], n, 0.0)
    inp.wind = d('wind_surface').draw(rng['wind_surface'], n, 0.0)
    K = len(spec.wind_profile.gust_wavelengths)
    if spec.gust_sigma > 0.0:
        g = rng['gust']
        inp.gust_amp = spec.gust_sigma * math.sqrt(2.0 / K) * g.standard_normal((n, K))
        inp.gust_phase = g.uniform(0.0, 2.0 * math.pi, (n, K))
    T = d('grain_temperature').draw(rng['grain_temperature'], n, T_meas)
    gain = d('thrust_calibration').draw(rng['thrust_calibration'], n, 1.0)
    if np.any(gain <= 0.0):
        raise DispersionError(f'{spec.source}: dispersion.thrust_calibration draws a gain <= 0')
    return _Draws(
        inputs=inp,
        T=T,
        gain=gain,
        noise_sigma=spec.std('thrust_noise', measured_noise=measured_noise),
        noise_seed=streams['thrust_noise'],
    )


# -- running -------------------------------------------------------------------------------------
def _run_chunk(args: tuple[Any, ...]) -> tuple[Outcome, np.ndarray | None, np.ndarray | None]:
    rocket, thrust, inputs, cutoff, options, profile, grid, n_rec = args
    b = BatchFlight(
        rocket,
        thrust,
        inputs,
        options=options,
        wind_profile=profile,
        record_grid=grid if n_rec else None,
        record_samples=n_rec,
    )
    b.declare_burnout(cutoff)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        out = b.run()
    if not n_rec or b.record is None:
        return out, None, None
    Y = b.record.Y[:n_rec]
    alpha = np.full((n_rec, len(grid)), np.nan)
    for i in range(n_rec):
        k = int(b.record.filled[i])
        alpha[i, :k] = b.incidence(Y[i, :, :k], np.full(k, i))
    return out, Y[:, 4:6].copy(), alpha


#: Recording grid of the fans, s: fine while the incidence is alive, coarse after.
FAN_GRID = np.concatenate([np.arange(0.0, 5.0, 0.01), np.arange(5.0, 400.0, 0.25)])


@dataclass
class Dispersion:
    """Result of :func:`run_dispersion` (SI; angles rad).

    Attributes
    ----------
    outcome : Outcome
        Per-sample results.
    draws : dict
        Per-sample inputs that were drawn (name -> array).
    T_meas : float
        Grain temperature of the measured firing, K.
    measured_noise : float
        Estimated noise sigma of the measured thrust, N.
    fan_x, fan_y, fan_alpha : ndarray or None
        ``(n_fan, G)`` on :data:`FAN_GRID` (NaN after impact).
    elapsed : float
        Wall time of the integration, s.
    """

    outcome: Outcome
    draws: dict[str, np.ndarray]
    spec: DispersionSpec
    elevation_deg: float
    seed: int | None
    T_meas: float
    measured_noise: float
    fan_x: np.ndarray | None = None
    fan_y: np.ndarray | None = None
    fan_alpha: np.ndarray | None = None
    elapsed: float = math.nan

    @property
    def n(self) -> int:
        """Number of samples."""
        return len(self.outcome.status)

    @property
    def unstable(self) -> np.ndarray:
        """Samples whose |alpha| exceeded ``unstable_alpha_deg``."""
        return self.outcome.max_alpha > math.radians(self.spec.unstable_alpha_deg)

    def summary(self, *, confidence: float = 0.9973, bootstrap: int = 1000) -> dict[str, Any]:
        """Statistics of the completed flights (JSON-ready; SI, angles deg)."""
        o = self.outcome
        ok = o.completed & ~self.unstable
        res: dict[str, Any] = {
            'n': self.n,
            'seed': self.seed,
            'completed': int(ok.sum()),
            'fraction_unstable': float(np.mean(self.unstable)),
            'fraction_not_completed': float(np.mean(o.status != IMPACT)),
            'not_completed_reasons': {
                STATUS_TEXT[int(k)]: int(v)
                for k, v in zip(*np.unique(o.status[o.status != IMPACT], return_counts=True), strict=True)
            },
            'grain_temperature_measured_K': self.T_meas,
            'thrust_noise_measured_N': self.measured_noise,
            'elapsed_s': self.elapsed,
        }
        if ok.sum() < 2:
            return res
        for key, arr, k in (
            ('range_m', o.range, 1.0),
            ('apogee_m', o.apogee, 1.0),
            ('max_alpha_deg', o.max_alpha, 180.0 / math.pi),
            ('max_alpha_time_s', o.max_alpha_time, 1.0),
            ('flight_time_s', o.flight_time, 1.0),
        ):
            a = arr[ok] * k
            q = np.quantile(a, [0.00135, 0.5, 0.99865])
            res[key] = {
                'mean': float(a.mean()),
                'sigma': float(a.std(ddof=1)),
                'q00135': float(q[0]),
                'median': float(q[1]),
                'q99865': float(q[2]),
                'min': float(a.min()),
                'max': float(a.max()),
            }
        res['safety_interval'] = bootstrap_interval(
            o.range[ok], confidence=confidence, n_boot=bootstrap, seed=self.seed
        )
        return res


def bootstrap_interval(
    x: np.ndarray, *, confidence: float, n_boot: int = 1000, seed: int | None = None
) -> dict[str, float]:
    """Central interval holding ``confidence`` of the values, with bootstrap uncertainty.

    Returns ``low``, ``high`` (quantiles ``(1 -/+ c)/2``), their bootstrap standard errors
    ``low_se``, ``high_se`` and 95 % percentile intervals ``low_ci``, ``high_ci``, and
    ``width``; ``n_tail`` is the expected number of samples beyond each limit (below ~5
    the limits rest on few points: take them as rough).
    """
    if not (0.0 < confidence < 1.0):
        raise DispersionError(f'confidence {confidence!r} outside (0, 1)')
    x = np.asarray(x, float)
    qs = [(1.0 - confidence) / 2.0, (1.0 + confidence) / 2.0]
    lo, hi = np.quantile(x, qs)
    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(len(INPUTS) + 1)[-1])
    boots = np.empty((n_boot, 2))
    for start in range(0, n_boot, 200):
        stop = min(n_boot, start + 200)
        idx = rng.integers(0, len(x), (stop - start, len(x)))
        boots[start:stop] = np.quantile(x[idx], qs, axis=1).T
    ci = np.quantile(boots, [0.025, 0.975], axis=0)
    return {
        'confidence': confidence,
        'low': float(lo),
        'high': float(hi),
        'width': float(hi - lo),
        'low_se': float(boots[:, 0].std(ddof=1)),
        'high_se': float(boots[:, 1].std(ddof=1)),
        'low_ci': [float(ci[0, 0]), float(ci[1, 0])],
        'high_ci': [float(ci[0, 1]), float(ci[1, 1])],
        'n_boot': n_boot,
        'n_tail': float(len(x) * qs[0]),
    }


def run_dispersion(
    rocket: Rocket,
    curve: ThrustCurve,
    *,
    elevation_deg: float,
    n: int = 1000,
    seed: int | None = 0,
    spec: DispersionSpec | None = None,
    T_meas: float | None = None,
    motor: str | None = None,
    options: ModelOptions | None = None,
    workers: int | None = None,
    n_fan: int = 0,
    t_max: float = 1000.0,
) -> Dispersion:
    """Fly ``n`` perturbed copies of the flight on ``curve`` (see module docstring).

    Parameters
    ----------
    rocket, curve : Rocket, ThrustCurve
        The rocket and the measured thrust.
    elevation_deg : float
        Nominal elevation, deg.
    n : int
        Samples, 1 .. :data:`MAX_SAMPLES`.
    seed : int or None
        Random seed (None: fresh entropy, not reproducible).
    spec : DispersionSpec, optional
        Distributions (default: the rocket file's).
    T_meas : float, optional
        Grain temperature of the measured firing, K (default: the propellant's T_ref).
    motor : str, optional
        Motor data file for the temperature scaling (default: the rocket's).
    workers : int, optional
        Processes (default: 2 on >= 2 cores for n >= 400, else 1).
    n_fan : int
        Samples whose trajectory and incidence are kept for the fans.
    """
    import time

    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not (1 <= n <= MAX_SAMPLES):
        raise DispersionError(f'n = {n!r} samples outside [1, {MAX_SAMPLES}]')
    spec = spec if spec is not None else load_spec(rocket)
    o = options or ModelOptions()
    scaling = None
    need_T = spec.dist('grain_temperature').std > 0.0 or not isinstance(
        spec.dist('grain_temperature').mean, str
    )
    if T_meas is None:
        from srm_flight.thrust import nozzle_from_motor

        T_meas = float(nozzle_from_motor(motor or rocket.motor).propellant.T_ref)
    noise0 = estimate_noise(curve)
    draws = sample_inputs(
        rocket,
        spec,
        n=n,
        elevation_deg=elevation_deg,
        T_meas=T_meas,
        seed=seed,
        measured_noise=noise0,
        options=o,
    )
    inp = draws.inputs
    F0 = np.asarray(curve.F, float)
    per_sample = need_T or np.any(draws.gain != 1.0) or draws.noise_sigma > 0.0
    k = np.ones(n)
    s = np.ones(n)
    if need_T and np.any(T_meas != draws.T):
        scaling = TemperatureScaling(motor or rocket.motor, T_meas)
        k, s = scaling.factors(draws.T)
    inp.time_scale = s
    cutoff = curve.burnout_time / s
    noise_rng = np.random.default_rng(draws.noise_seed)
    noise = draws.noise_sigma * noise_rng.standard_normal((n, len(F0))) if draws.noise_sigma > 0 else None
    if workers is None:
        workers = 2 if (os.cpu_count() or 1) >= 2 and n >= 400 else 1
    chunks = []
    bounds = [*range(0, n, _CHUNK), n]
    if workers > 1 and n > 1 and len(bounds) == 2:
        half = (n + 1) // 2
        bounds = [0, half, n]
    for a, b in itertools.pairwise(bounds):
        idx = np.arange(a, b)
        sub = inp.take(idx)
        if per_sample:
            if scaling is not None:
                rows = scaling.thrust_rows(F0, k[idx])
                mdot = scaling.mass_flow_rows(F0, k[idx]) if curve.mdot is not None else None
                rows = np.where(k[idx, None] == 1.0, F0[None, :], rows)
                if mdot is not None:
                    mdot = np.where(k[idx, None] == 1.0, np.asarray(curve.mdot)[None, :], mdot)
            else:
                rows = np.repeat(F0[None, :], len(idx), axis=0)
                mdot = (
                    None
                    if curve.mdot is None
                    else np.repeat(np.asarray(curve.mdot)[None, :], len(idx), axis=0)
                )
            rows = rows * draws.gain[idx, None]
            if noise is not None:
                rows = np.where(rows > 0.0, np.maximum(rows + noise[idx], 0.0), 0.0)
            thrust = BatchThrust(curve.t, rows, mdot, burnout=curve.burnout_time)
            sub.thrust_row = np.arange(len(idx))
        else:
            thrust = BatchThrust(curve.t, F0, curve.mdot, burnout=curve.burnout_time)
        n_rec = int(max(0, min(n_fan - a, b - a)))
        chunks.append((rocket, thrust, sub, cutoff[idx], o, spec.wind_profile, FAN_GRID, n_rec))
    t0 = time.perf_counter()
    try:
        if workers > 1 and len(chunks) > 1:
            with ProcessPoolExecutor(max_workers=workers) as ex:
                parts = list(ex.map(_run_chunk, chunks))
        else:
            parts = [_run_chunk(c) for c in chunks]
    except FlightError as exc:
        raise DispersionError(str(exc)) from None
    elapsed = time.perf_counter() - t0
    outs = [p[0] for p in parts]
    outcome = Outcome(
        **{f: np.concatenate([getattr(x, f) for x in outs]) for f in Outcome.__dataclass_fields__}
    )
    fx = [p[1] for p in parts if p[1] is not None]
    fa = [p[2] for p in parts if p[2] is not None]
    fan_x = np.concatenate([f[:, 0] for f in fx]) if fx else None
    fan_y = np.concatenate([f[:, 1] for f in fx]) if fx else None
    fan_alpha = np.concatenate(fa) if fa else None
    drawn = {
        'misalignment_angle': inp.delta,
        'misalignment_offset': inp.e,
        'structure_mass': inp.m_s,
        'drag_factor': inp.drag_factor,
        'elevation_deg': np.degrees(inp.elevation),
        'tipoff': inp.tipoff,
        'wind_surface': inp.wind,
        'grain_temperature': draws.T,
        'thrust_calibration': draws.gain,
        'time_scale': s,
        'pressure_ratio': k,
    }
    return Dispersion(
        outcome=outcome,
        draws=drawn,
        spec=spec,
        elevation_deg=float(elevation_deg),
        seed=seed,
        T_meas=float(T_meas),
        measured_noise=noise0,
        fan_x=fan_x,
        fan_y=fan_y,
        fan_alpha=fan_alpha,
        elapsed=elapsed,
    )


def centre_inputs(
    rocket: Rocket, spec: DispersionSpec, *, elevation_deg: float, options: ModelOptions | None = None
) -> SampleInputs:
    """The one sample at every distribution's centre (the dispersion's deterministic flight)."""
    return sample_inputs(
        rocket, spec.zero(), n=1, elevation_deg=elevation_deg, T_meas=0.0, seed=0, options=options
    ).inputs


def describe_spec(spec: DispersionSpec, *, measured_noise: float = 0.0) -> list[dict[str, Any]]:
    """Rows (input, distribution, centre, one-sigma, unit) for tables and JSON."""
    rows = []
    for name in INPUTS:
        if name == 'gust':
            rows.append(
                {
                    'input': name,
                    'dist': 'frozen modes',
                    'mean': 0.0,
                    'sigma': spec.gust_sigma,
                    'unit': _UNITS[name],
                }
            )
            continue
        if name == 'thrust_noise':
            rows.append(
                {
                    'input': name,
                    'dist': 'white',
                    'mean': 0.0,
                    'sigma': spec.std(name, measured_noise=measured_noise),
                    'unit': _UNITS[name],
                }
            )
            continue
        d = spec.dist(name)
        rows.append({'input': name, 'dist': d.dist, 'mean': d.mean, 'sigma': d.std, 'unit': _UNITS[name]})
    return rows


def node_dispersion(
    rocket_name: str,
    t: Sequence[float],
    F: Sequence[float],
    *,
    burnout_time: float,
    elevation_deg: float,
    n: int,
    seed: int,
    T_meas: float | None,
    confidence: float,
) -> dict[str, Any]:
    """The flight node's dispersion at burnout (run in a worker process; no rclpy).

    ``t``, ``F``: the measured thrust from ignition (the node's table); returns the fields
    of :class:`srm_interfaces/FlightSummary` ``range_mean`` ... ``fraction_not_completed``
    (NaN when too few flights completed) and ``elapsed_s``.
    """
    from srm_flight.rocket import load_rocket

    rocket = load_rocket(rocket_name)
    curve = ThrustCurve(
        t=np.asarray(t, float), F=np.asarray(F, float), source='node', burnout_time=float(burnout_time)
    )
    if T_meas is not None and not (223.0 <= T_meas <= 323.0):
        T_meas = None
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        d = run_dispersion(
            rocket, curve, elevation_deg=elevation_deg, n=n, seed=seed, T_meas=T_meas, workers=1
        )
        s = d.summary(confidence=confidence, bootstrap=200)
    nan = math.nan
    rng = s.get('range_m', {})
    apo = s.get('apogee_m', {})
    si = s.get('safety_interval', {})
    return {
        'dispersion_samples': int(n),
        'dispersion_confidence': float(confidence),
        'range_mean': rng.get('mean', nan),
        'range_sigma': rng.get('sigma', nan),
        'safety_range_low': si.get('low', nan),
        'safety_range_high': si.get('high', nan),
        'apogee_mean': apo.get('mean', nan),
        'apogee_sigma': apo.get('sigma', nan),
        'max_alpha_q99865': math.radians(s['max_alpha_deg']['q99865']) if 'max_alpha_deg' in s else nan,
        'fraction_unstable': s['fraction_unstable'],
        'fraction_not_completed': s['fraction_not_completed'],
        'elapsed_s': d.elapsed,
    }
