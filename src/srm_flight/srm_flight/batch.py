"""Vectorised trajectory core: many pitch-plane flights integrated at once (and one).

The equations of :mod:`srm_flight.dynamics`, extended with a horizontal wind in the firing
plane (air-relative speed and incidence in the aerodynamic forces and moments), are
integrated for ``n`` samples at once: the state is an array of shape ``(7, n)`` whose rows
are the named fields of :class:`srm_flight.dynamics.State` (``v, theta, phi, omega, x, y,
m``), every sample has its own inputs (:class:`SampleInputs`: elevation, misalignment,
structure mass, drag factor, tip-off, wind, thrust row and time scale) and the tables
(aerodynamics on the fine grid of :class:`~srm_flight.aero.AeroTables`, ISA 1976 on a 2 m
altitude grid, thrust knots) are shared.

Integrator: Dormand-Prince 5(4) (the tableau of ``scipy.integrate.RK45``) with its 4th
order dense output, and **a step size per sample** chosen by the same error control as
solve_ivp (RMS norm of the error over ``atol + rtol max(|y|, |y_new|)``, safety 0.9,
factors 0.2..10): each sample's trajectory depends on its own inputs only, so a flight
is the same number whether it is integrated alone (``srm fly``: ``n = 1``) or among a
thousand others (``srm fly dispersion``). Steps end exactly at burnout (the thrust
discontinuity); rail exit and impact are terminal events and apogee (theta crossing 0
downwards) a recorded one, all located on the dense output by bisection (to ~1e-10 of
the step).

Wind: ``w(y) = w_s f(y) + sum_k A_k cos(kappa_k y + phi_k)`` m/s along +x (positive =
tail wind, blowing towards the target), with ``f`` a power law ``(y / y_ref)^p`` capped at
``y_top`` or a tabulated profile, and a few frozen gust modes. Air-relative velocity
``(v cos theta - w, v sin theta)``, speed ``v_a``, direction ``theta_a``,
``eps = theta_a - theta``; aerodynamic incidence ``alpha_a = phi - theta_a``; drag along
``-v_a``, lift normal to it, projected on the path axes::

    m dv/dt       = T cos(alpha + delta) - X cos(eps) - Y sin(eps) - m g sin(theta)
    m v dtheta/dt = T sin(alpha + delta) - X sin(eps) + Y cos(eps) - m g cos(theta)

with ``q = rho v_a^2 / 2``, Mach ``v_a / a``, coefficients at ``alpha_a`` and the damping
``C_mq omega D / (2 v_a)``. Without wind ``eps = 0`` and this is exactly the model of
:mod:`srm_flight.dynamics`. A launcher tip-off is a pitch rate added at rail exit.
This module never imports rclpy.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np
from scipy.integrate import RK45

from srm_flight._scalar import SCALAR_MAX, advance_scalar
from srm_flight.atmosphere import G0, R_EARTH, isa
from srm_flight.dynamics import ModelOptions, State
from srm_flight.errors import AeroTableWarning, FlightInputError
from srm_flight.rocket import Rocket

__all__ = [
    'ATOL',
    'RTOL',
    'BatchFlight',
    'BatchThrust',
    'Outcome',
    'SampleInputs',
    'WindProfile',
]

#: Relative tolerance. With the steps on the thrust knots the error is set by the forcing,
#: not by the tolerance: a 20 km range agrees with an rtol = 1e-9 solution to ~5 cm.
RTOL = 1e-5
#: Absolute tolerances per state component (v, theta, phi, omega, x, y, m).
ATOL = State(v=1e-3, theta=1e-7, phi=1e-7, omega=1e-6, x=1e-2, y=1e-2, m=1e-4).vector()

_C = RK45.C
_A = RK45.A
_B = RK45.B
_E = RK45.E
_P = RK45.P
_N_STAGES = 6
_P_ROWS = tuple(int(i) for i in np.flatnonzero(np.any(_P != 0.0, axis=1)) if i != 0)
_SAFETY, _MIN_FACTOR, _MAX_FACTOR = 0.9, 0.2, 10.0
_ERR_EXP = -1.0 / 5.0
_Z0, _DZ = -5000.0, 2.0
_ISA_Z = np.arange(_Z0, 86000.0 + _DZ, _DZ)
_ISA = isa(_ISA_Z)
_RHO = np.asarray(_ISA.rho, float)
_SOUND = np.asarray(_ISA.a, float)
_NZ = len(_ISA_Z)

# sample status codes (Outcome.status)
RUNNING, IMPACT, STUCK_ON_RAIL, NO_IMPACT, STEP_FAILED = 0, 1, 2, 3, 4
STATUS_TEXT = {
    RUNNING: 'running',
    IMPACT: 'impact',
    STUCK_ON_RAIL: 'thrust ended with the rocket still on the launch rail',
    NO_IMPACT: 'no impact within t_max',
    STEP_FAILED: 'step size underflow (integration failed)',
}


@dataclass(frozen=True)
class WindProfile:
    """Shape ``f(y)`` of the mean wind with height above the launcher (``w = w_s f(y)``).

    Attributes
    ----------
    kind : {'power', 'table'}
        Power law ``(max(y, y_min) / y_ref)^exponent`` capped at ``y_top``, or linear
        interpolation of ``factor`` over ``altitude`` (held constant outside).
    exponent, y_ref, y_min, y_top : float
        Power-law exponent (1/7 open terrain), reference height of the surface speed (10 m),
        lowest height (1 m), height above which the factor is constant, m.
    altitude, factor : tuple of float
        Tabulated profile (``kind='table'``): heights m (increasing) and factors.
    gust_wavelengths : tuple of float
        Wavelengths of the frozen gust modes in height, m.
    """

    kind: str = 'power'
    exponent: float = 1.0 / 7.0
    y_ref: float = 10.0
    y_min: float = 1.0
    y_top: float = 1000.0
    altitude: tuple[float, ...] = ()
    factor: tuple[float, ...] = ()
    gust_wavelengths: tuple[float, ...] = (150.0, 400.0, 1200.0)

    def table(self) -> tuple[np.ndarray, np.ndarray]:
        """``(heights m, factors)`` for linear interpolation (power law sampled every 1 m to y_top)."""
        if self.kind == 'table':
            return np.asarray(self.altitude, float), np.asarray(self.factor, float)
        h = np.arange(0.0, self.y_top + 1.0, 1.0)
        return h, (np.maximum(h, self.y_min) / self.y_ref) ** self.exponent


@dataclass
class SampleInputs:
    """Inputs of ``n`` flights (arrays of shape ``(n,)``; SI, angles rad).

    Attributes
    ----------
    elevation : ndarray
        Launch elevation theta_0.
    delta, e : ndarray
        Thrust misalignment angle, rad, and offset at the nozzle exit, m (positive: thrust
        line towards the +alpha side, nose-down moment).
    m_s, I_s : ndarray
        Structure mass kg and its own pitch inertia kg m^2.
    drag_factor : ndarray
        Multiplier of C_x.
    tipoff : ndarray
        Pitch rate added at rail exit, rad/s (positive nose-up).
    wind : ndarray
        Surface wind w_s at the profile's reference height, m/s along +x (tail wind > 0).
    gust_amp, gust_phase : ndarray
        ``(n, K)`` amplitudes m/s and phases rad of the gust modes.
    thrust_row : ndarray of int
        Row of :attr:`BatchThrust.F` flown by each sample.
    time_scale : ndarray
        Sample ``i`` flies the thrust row at ``tau = t time_scale[i]`` (grain temperature).
    initial_speed, initial_alpha, initial_omega : ndarray
        Start state (free start without rail: initial_speed > 0).
    """

    elevation: np.ndarray
    delta: np.ndarray
    e: np.ndarray
    m_s: np.ndarray
    I_s: np.ndarray
    drag_factor: np.ndarray
    tipoff: np.ndarray
    wind: np.ndarray
    gust_amp: np.ndarray
    gust_phase: np.ndarray
    thrust_row: np.ndarray
    time_scale: np.ndarray
    initial_speed: np.ndarray
    initial_alpha: np.ndarray
    initial_omega: np.ndarray

    @classmethod
    def nominal(
        cls,
        rocket: Rocket,
        n: int,
        *,
        elevation_deg: float,
        options: ModelOptions | None = None,
        n_gust: int = 3,
        initial_speed: float = 0.0,
        initial_alpha: float = 0.0,
        initial_omega: float = 0.0,
    ) -> SampleInputs:
        """``n`` copies of the deterministic flight of ``rocket`` (file values, no wind)."""
        o = options or ModelOptions()
        full = np.full
        return cls(
            elevation=full(n, math.radians(elevation_deg)),
            delta=full(n, rocket.delta if o.misalignment else 0.0),
            e=full(n, rocket.e if o.misalignment else 0.0),
            m_s=full(n, rocket.m_s),
            I_s=full(n, rocket.I_s),
            drag_factor=np.ones(n),
            tipoff=np.zeros(n),
            wind=np.zeros(n),
            gust_amp=np.zeros((n, n_gust)),
            gust_phase=np.zeros((n, n_gust)),
            thrust_row=np.zeros(n, dtype=np.intp),
            time_scale=np.ones(n),
            initial_speed=full(n, float(initial_speed)),
            initial_alpha=full(n, float(initial_alpha)),
            initial_omega=full(n, float(initial_omega)),
        )

    @property
    def n(self) -> int:
        """Number of samples."""
        return len(self.elevation)

    def take(self, idx: np.ndarray) -> SampleInputs:
        """The samples ``idx``."""
        return replace(self, **{f.name: getattr(self, f.name)[idx] for f in fields(self)})

    @classmethod
    def concatenate(cls, parts: Sequence[SampleInputs]) -> SampleInputs:
        """Samples of several inputs, in order."""
        return cls(**{f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(cls)})


class BatchThrust:
    """Thrust rows on shared knots: ``F[row, k]`` N at ``t[k]`` s (linear; 0 outside).

    Parameters
    ----------
    t : array_like
        Knots, s, strictly increasing.
    F : array_like
        ``(rows, K)`` thrust, N (1-D: one row).
    mdot : array_like, optional
        ``(rows, K)`` nozzle mass flow, kg/s (c* route); None: ``T / (g0 I_sp)``.
    burnout : float
        Burnout time of the rows at time scale 1, s (thrust 0 after ``burnout / time_scale``).
    """

    def __init__(self, t: Any, F: Any, mdot: Any | None = None, *, burnout: float = math.inf) -> None:
        self.t = np.asarray(t, float)
        self.F = np.atleast_2d(np.asarray(F, float))
        self.mdot = None if mdot is None else np.atleast_2d(np.asarray(mdot, float))
        self.burnout = float(burnout)
        if self.F.shape[1] != len(self.t):
            raise FlightInputError(f'thrust table has {self.F.shape[1]} values for {len(self.t)} knots')

    @property
    def empty(self) -> bool:
        """No knot at all (no thrust)."""
        return len(self.t) == 0

    def lookup(self, tau: np.ndarray, row: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """``(F N, mdot kg/s or None)`` at table times ``tau`` for rows ``row`` (0 outside)."""
        kt = self.t
        if len(kt) == 0:
            return np.zeros_like(tau), (None if self.mdot is None else np.zeros_like(tau))
        if len(kt) == 1:
            inside = tau == kt[0]
            F = np.where(inside, self.F[row, 0], 0.0)
            return F, (None if self.mdot is None else np.where(inside, self.mdot[row, 0], 0.0))
        j = np.searchsorted(kt, tau, side='right') - 1
        inside = (j >= 0) & (tau <= kt[-1])
        j = np.clip(j, 0, len(kt) - 2)
        t0 = kt[j]
        w = (tau - t0) / (kt[j + 1] - t0)
        F0 = self.F[row, j]
        F = np.where(inside, F0 + w * (self.F[row, j + 1] - F0), 0.0)
        if self.mdot is None:
            return F, None
        m0 = self.mdot[row, j]
        return F, np.where(inside, m0 + w * (self.mdot[row, j + 1] - m0), 0.0)


@dataclass
class Outcome:
    """Per-sample results of a :class:`BatchFlight` (arrays ``(n,)``; SI, angles rad).

    ``status`` codes: 1 impact, 2 thrust ended on the rail, 3 no impact within ``t_max``,
    4 integration failed (0 still running). ``max_alpha`` is the largest aerodynamic
    incidence ``|alpha_a|`` over the accepted steps after rail exit, at ``max_alpha_time``.
    """

    status: np.ndarray
    range: np.ndarray
    apogee: np.ndarray
    apogee_time: np.ndarray
    flight_time: np.ndarray
    impact_speed: np.ndarray
    rail_exit_time: np.ndarray
    rail_exit_speed: np.ndarray
    burnout_time: np.ndarray
    burnout_speed: np.ndarray
    max_alpha: np.ndarray
    max_alpha_time: np.ndarray
    final_mass: np.ndarray
    steps: np.ndarray

    @property
    def completed(self) -> np.ndarray:
        """Samples that reached the ground."""
        return self.status == IMPACT


@dataclass
class _StepThrust:
    """Thrust (and mass flow) of the knot interval holding each sample's current step."""

    scale: np.ndarray
    tau0: np.ndarray
    F0: np.ndarray
    dF: np.ndarray
    m0: np.ndarray | None
    dm: np.ndarray | None
    off: np.ndarray


@dataclass
class _Record:
    """Trajectory samples on a shared output grid (plus, for n = 1, the event instants)."""

    grid: np.ndarray
    Y: np.ndarray  # (n, 7, G)
    filled: np.ndarray  # (n,) number of grid points written
    extra_t: list[list[float]] = field(default_factory=list)
    extra_Y: list[list[np.ndarray]] = field(default_factory=list)
    extra_phase: list[list[int]] = field(default_factory=list)


def _hermite_peak(
    a0: np.ndarray, a1: np.ndarray, hd0: np.ndarray, hd1: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Largest |p(s)| at interior extrema s in (0, 1) of the cubic Hermite ``p`` with
    ``p(0) = a0, p(1) = a1, p'(0) = hd0, p'(1) = hd1``; ``(peak, s)`` (0 and 1 if none)."""
    dlt = a0 - a1
    A = 6.0 * dlt + 3.0 * hd0 + 3.0 * hd1
    B = -6.0 * dlt - 4.0 * hd0 - 2.0 * hd1
    C = hd0
    disc = B * B - 4.0 * A * C
    sq = np.sqrt(np.maximum(disc, 0.0))
    with np.errstate(divide='ignore', invalid='ignore'):
        lin = np.abs(A) < 1e-12 * (np.abs(B) + np.abs(C) + 1e-300)
        r1 = np.where(lin, -C / B, (-B + sq) / (2.0 * A))
        r2 = np.where(lin, np.nan, (-B - sq) / (2.0 * A))
    peak = np.zeros_like(a0)
    where = np.ones_like(a0)
    for r in (r1, r2):
        ok = (disc >= 0.0) & np.isfinite(r) & (r > 0.0) & (r < 1.0)
        rr = np.where(ok, r, 0.5)
        h00 = 2 * rr**3 - 3 * rr**2 + 1
        h10 = rr**3 - 2 * rr**2 + rr
        h01 = -2 * rr**3 + 3 * rr**2
        h11 = rr**3 - rr**2
        val = np.abs(h00 * a0 + h10 * hd0 + h01 * a1 + h11 * hd1)
        better = ok & (val > peak)
        peak = np.where(better, val, peak)
        where = np.where(better, rr, where)
    return peak, where


class BatchFlight:
    """``n`` flights of one rocket integrated together (see module docstring).

    Parameters
    ----------
    rocket : Rocket
        Shared geometry, propellant and aerodynamic tables.
    thrust : BatchThrust
        Thrust rows (``inputs.thrust_row`` picks one per sample).
    inputs : SampleInputs
    options : ModelOptions, optional
    wind_profile : WindProfile, optional
    rail : bool
        Start on the launch rail (False: free flight at ``initial_speed``).
    rtol : float
        Relative tolerance; absolute ones are :data:`ATOL`.
    record_grid : array_like, optional
        Times, s, at which to record every sample's state (dense output).
    record_events : bool
        Also record the state at rail exit, burnout, apogee and impact (``n = 1`` output).
    t_stop : array_like, optional
        Per-sample time at which to stop integrating (e.g. a short probe flight), s.
    record_samples : int, optional
        Record the grid for the first ``record_samples`` samples only (default: all).
    scalar : bool
        With at most ``_scalar.SCALAR_MAX`` samples, run the same step loop in plain floats
        (:mod:`srm_flight._scalar`; ~10x faster for one flight); False: always the array loop.
    """

    def __init__(
        self,
        rocket: Rocket,
        thrust: BatchThrust,
        inputs: SampleInputs,
        *,
        options: ModelOptions | None = None,
        wind_profile: WindProfile | None = None,
        rail: bool = True,
        rtol: float = RTOL,
        record_grid: np.ndarray | None = None,
        record_events: bool = False,
        t_stop: np.ndarray | None = None,
        record_samples: int | None = None,
        scalar: bool = True,
    ) -> None:
        self.rocket = rocket
        self.scalar = bool(scalar)
        #: Samples whose steps end on the thrust knots (the float loop may skip it for a
        #: probe, whose difference to its flight needs no such smoothness; the array loop
        #: always does it).
        self.knot_steps = np.ones(inputs.n, dtype=bool)
        self.thrust = thrust
        self.inp = inputs
        self.options = o = options or ModelOptions()
        self.rtol = float(rtol)
        self.atol = ATOL[:, None]
        n = inputs.n
        self.n = n
        el = inputs.elevation
        if np.any(~np.isfinite(el)) or np.any((el <= 0.0) | (el >= math.pi / 2)):
            raise FlightInputError('elevation outside (0, 90) deg in the samples')
        self.on_rail = np.full(n, bool(rail and rocket.rail_length > 0.0))
        if np.any(~self.on_rail & (inputs.initial_speed <= 0.0)):
            raise FlightInputError('initial_speed must be > 0 m/s for a start without launch rail')
        self.t = np.zeros(n)
        self.Y = np.empty((7, n))
        self.Y[0] = inputs.initial_speed
        self.Y[1] = el
        self.Y[2] = el + np.where(self.on_rail, 0.0, inputs.initial_alpha)
        self.Y[3] = np.where(self.on_rail, 0.0, inputs.initial_omega)
        self.Y[4] = 0.0
        self.Y[5] = 0.0
        self.Y[6] = inputs.m_s + rocket.m_p
        self.status = np.zeros(n, dtype=np.int8)
        self.burned = np.zeros(n, dtype=bool)
        self.cutoff = np.full(n, math.inf)
        self.t_stop = np.full(n, math.inf) if t_stop is None else np.asarray(t_stop, float).copy()
        self.h = np.full(n, math.nan)  # next step proposal (NaN: choose the initial step)
        self.K1 = np.empty((7, n))
        self.need_k1 = np.ones(n, dtype=bool)
        self.steps = np.zeros(n, dtype=np.int64)
        nan = lambda: np.full(n, math.nan)  # noqa: E731
        self.ev_rail_t, self.ev_rail_v = nan(), nan()
        self.ev_apo_t, self.ev_apo_y = nan(), nan()
        self.ev_imp_t, self.ev_imp_x, self.ev_imp_v = nan(), nan(), nan()
        self.ev_bo_t, self.ev_bo_v = nan(), nan()
        self.y_max = np.zeros(n)
        self.max_alpha = np.where(self.on_rail, 0.0, np.abs(inputs.initial_alpha))
        self.max_alpha_t = np.where(self.on_rail, math.nan, 0.0)
        self.alpha_last = np.where(self.on_rail, math.nan, inputs.initial_alpha)
        self.event_states: list[dict[str, np.ndarray]] = [{} for _ in range(n)] if record_events else []
        self._warned: set[str] = set()
        self._setup_tables(o, wind_profile)
        self.record: _Record | None = None
        self.n_rec = 0
        self._pc_key: Any = None
        self._pc: dict[str, np.ndarray] = {}
        if record_grid is not None or record_events:
            grid = np.asarray(record_grid if record_grid is not None else [], float)
            n_rec = n if record_samples is None else max(0, min(int(record_samples), n))
            self.n_rec = n_rec
            self.record = _Record(
                grid=grid, Y=np.full((n_rec, 7, len(grid)), math.nan), filled=np.zeros(n, np.intp)
            )
            if record_events:
                self.record.extra_t = [[0.0] for _ in range(n)]
                self.record.extra_Y = [[self.Y[:, i].copy()] for i in range(n)]
                self.record.extra_phase = [[0 if self.on_rail[i] else 1] for i in range(n)]

    # -- shared tables ----------------------------------------------------------------
    def _setup_tables(self, o: ModelOptions, wind_profile: WindProfile | None) -> None:
        r = self.rocket
        a = r.aero
        self._nm, self._na = a._nm, a._na
        self._m0, self._dm, self._da = a._m0, a._dm, a._da
        self._m_hi, self._a_hi = a._m_hi, a._a_hi
        self._tab = tuple(np.ascontiguousarray(a._fine_arr[k].ravel()) for k in ('C_x', 'C_z', 'C_m'))
        self._mq = np.asarray(a._fine_mq_arr, float)
        self._aero_on = o.drag or o.lift or o.moments
        self._use_cstar = o.mass_flow == 'c_star' or (o.mass_flow == 'auto' and self.thrust.mdot is not None)
        if o.mass_flow == 'c_star' and self.thrust.mdot is None:
            raise FlightInputError("mass_flow 'c_star' needs a thrust source with a mass flow")
        self._k_isp = 1.0 / (G0 * r.isp)
        inp = self.inp
        self._cd, self._sd = np.cos(inp.delta), np.sin(inp.delta)
        self._cos0, self._sin0 = np.cos(inp.elevation), np.sin(inp.elevation)
        self._wind_on = bool(np.any(inp.wind != 0.0) or np.any(inp.gust_amp != 0.0))
        wp = wind_profile or WindProfile()
        self.wind_profile = wp
        self._wh, self._wf = wp.table()
        self._kappa = 2.0 * np.pi / np.asarray(wp.gust_wavelengths, float)
        if inp.gust_amp.shape[1] != len(self._kappa):
            raise FlightInputError(
                f'{inp.gust_amp.shape[1]} gust amplitudes per sample for {len(self._kappa)} gust wavelengths'
            )
        self._gust_on = bool(np.any(inp.gust_amp != 0.0))

    # -- model -------------------------------------------------------------------------
    def wind(
        self, y: np.ndarray, c: np.ndarray | slice, P: dict[str, np.ndarray] | None = None
    ) -> np.ndarray:
        """Horizontal wind, m/s along +x, at height ``y`` m for samples ``c``."""
        P = P if P is not None else self._params(c)
        w = P['w'] * np.interp(y, self._wh, self._wf)
        if self._gust_on:
            ph = self._kappa[None, :] * y[:, None] + P['gp']
            w = w + np.sum(P['ga'] * np.cos(ph), axis=1)
        return w

    def _params(self, c: np.ndarray) -> dict[str, np.ndarray]:
        """Per-sample inputs of samples ``c``, gathered once per step (cached on ``c``)."""
        if c is self._pc_key:
            return self._pc
        inp = self.inp
        P = {
            'm_s': inp.m_s[c],
            'I_s': inp.I_s[c],
            'kd': inp.drag_factor[c],
            'cd': self._cd[c],
            'sd': self._sd[c],
            'e': inp.e[c],
            'w': inp.wind[c],
            'ga': inp.gust_amp[c],
            'gp': inp.gust_phase[c],
        }
        self._pc_key, self._pc = c, P
        return P

    def _air(self, alt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        f = (np.minimum(np.maximum(alt, _Z0), 86000.0) - _Z0) * (1.0 / _DZ)
        i = np.minimum(f.astype(np.intp), _NZ - 2)
        w = f - i
        r0, a0 = _RHO[i], _SOUND[i]
        return r0 + w * (_RHO[i + 1] - r0), a0 + w * (_SOUND[i + 1] - a0)

    def _aero(self, mach: np.ndarray, alpha: np.ndarray) -> tuple[np.ndarray, ...]:
        sign = np.where(alpha < 0.0, -1.0, 1.0)
        fi = (np.minimum(np.maximum(mach, self._m0), self._m_hi) - self._m0) / self._dm
        fj = np.minimum(np.abs(alpha), self._a_hi) / self._da
        i = np.minimum(fi.astype(np.intp), self._nm - 2)
        j = np.minimum(fj.astype(np.intp), self._na - 2)
        u = fi - i
        w = fj - j
        k00 = i * self._na + j
        k10 = k00 + self._na
        u1 = 1.0 - u
        w1 = 1.0 - w
        w00, w01, w10, w11 = u1 * w1, u1 * w, u * w1, u * w
        k01 = k00 + 1
        k11 = k10 + 1
        cx, cz, cm = (
            w00 * t.take(k00) + w01 * t.take(k01) + w10 * t.take(k10) + w11 * t.take(k11) for t in self._tab
        )
        mq = self._mq
        cmq = u1 * mq.take(i) + u * mq.take(i + 1)
        return cx, cz * sign, cm * sign, cmq

    def propulsion(
        self,
        t: np.ndarray,
        m: np.ndarray,
        c: np.ndarray,
        step: _StepThrust | None = None,
        m_s: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Thrust N and mass flow kg/s at times ``t`` for samples ``c`` with masses ``m``.

        ``step``: the thrust interval of the current step (the step lies between two knots),
        avoiding a search per stage.
        """
        n = len(c)
        if not self.options.thrust or self.thrust.empty:
            return np.zeros(n), np.zeros(n)
        inp = self.inp
        if step is not None:
            tau = t * step.scale
            F = step.F0 + step.dF * (tau - step.tau0)
            mdot_src = None if step.m0 is None else step.m0 + step.dm * (tau - step.tau0)
            off = step.off
        else:
            F, mdot_src = self.thrust.lookup(t * inp.time_scale[c], inp.thrust_row[c])
            off = self.burned[c] | (t > self.cutoff[c])
        F = np.where(off, 0.0, F)
        use_src = self._use_cstar and mdot_src is not None
        mdot = np.where(off, 0.0, mdot_src) if use_src else F * self._k_isp
        mdot = np.where(m <= (inp.m_s[c] if m_s is None else m_s), 0.0, mdot)
        return F, mdot

    def _step_thrust(self, t: np.ndarray, h: np.ndarray, c: np.ndarray) -> _StepThrust | None:
        """Thrust interval (knot j to j+1) holding the steps ``[t, t + h]`` of samples ``c``."""
        if not self.options.thrust or self.thrust.empty or len(self.thrust.t) < 2:
            return None
        th = self.thrust
        kt = th.t
        scale = self.inp.time_scale[c]
        row = self.inp.thrust_row[c]
        mid = (t + 0.5 * h) * scale
        j = np.searchsorted(kt, mid, side='right') - 1
        inside = (j >= 0) & (mid <= kt[-1])
        j = np.minimum(np.maximum(j, 0), len(kt) - 2)
        tau0 = kt[j]
        dtau = kt[j + 1] - tau0
        F0 = th.F[row, j]
        dF = (th.F[row, j + 1] - F0) / dtau
        F0 = np.where(inside, F0, 0.0)
        dF = np.where(inside, dF, 0.0)
        m0 = dm = None
        if th.mdot is not None:
            m0 = th.mdot[row, j]
            dm = np.where(inside, (th.mdot[row, j + 1] - m0) / dtau, 0.0)
            m0 = np.where(inside, m0, 0.0)
        return _StepThrust(scale=scale, tau0=tau0, F0=F0, dF=dF, m0=m0, dm=dm, off=self.burned[c].copy())

    def rhs(
        self,
        t: np.ndarray,
        Y: np.ndarray,
        c: np.ndarray,
        rail: np.ndarray,
        step: _StepThrust | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """d(state)/dt for samples ``c`` at times ``t`` (``Y`` (7, len(c))), with
        ``(alpha_a rad, Mach)`` as by-products; ``rail`` marks samples on the launch rail."""
        r = self.rocket
        o = self.options
        P = self._params(c)
        v, th, ph, om, _x, y, m = Y
        F, mdot = self.propulsion(t, m, c, step, P['m_s'])
        vv = np.maximum(v, 1e-9)
        cth, sth = np.cos(th), np.sin(th)
        alt = y + o.launch_altitude
        if o.gravity_varying:
            k = R_EARTH / (R_EARTH + alt)
            g = G0 * k * k
        else:
            g = G0
        m_s = P['m_s']
        m_r = np.maximum(m - m_s, 0.0)
        mt = m_s + m_r
        x_cg = (m_s * r.x_s + m_r * r.x_p) / mt
        ds = r.x_s - x_cg
        dp = r.x_p - x_cg
        inertia = P['I_s'] + m_s * ds * ds + m_r * (r.k2_p + dp * dp)
        alpha = ph - th
        if self._wind_on:
            w = self.wind(np.maximum(y, 0.0), c, P)
            vax = vv * cth - w
            vay = vv * sth
            calm = w == 0.0  # exactly the windless expressions there (samples independent)
            va = np.maximum(np.hypot(vax, vay), 1e-9)
            ce = (vax * cth + vay * sth) / va
            se = (vay * cth - vax * sth) / va
            alpha_a = alpha - np.arctan2(se, ce)
            if calm.any():
                va = np.where(calm, vv, va)
                ce = np.where(calm, 1.0, ce)
                se = np.where(calm, 0.0, se)
                alpha_a = np.where(calm, alpha, alpha_a)
        else:
            va, ce, se, alpha_a = vv, 1.0, 0.0, alpha
        if self._aero_on:
            rho, a = self._air(alt)
            mach = va / a
            cx, cz, cm, cmq = self._aero(mach, alpha_a)
            cx = cx * P['kd']
            qS = 0.5 * rho * va * va * r.S
            drag = qS * cx if o.drag else 0.0
            lift = qS * cz if o.lift else 0.0
        else:
            _, a = self._air(alt)
            mach = va / a
            qS = drag = lift = cx = cz = cm = cmq = 0.0
        cd, sd = P['cd'], P['sd']
        if o.moments:
            D = r.D
            arm = r.x_nozzle - x_cg
            moment = (
                qS * D * (cm + (cz * np.cos(alpha_a) + cx * np.sin(alpha_a)) * (x_cg - r.aero.x_ref) / D)
                + qS * D * cmq * om * D / (2.0 * va)
                - mdot * arm * arm * om
                - F * (arm * sd + P['e'] * cd)
            )
        else:
            moment = 0.0
        ca, sa = np.cos(alpha), np.sin(alpha)
        c_t = ca * cd - sa * sd
        s_t = sa * cd + ca * sd
        dY = np.empty_like(Y)
        dv = (F * c_t - drag * ce - lift * se) / m - g * sth
        if not rail.any():  # free flight for every sample (the usual case): no masks
            dY[0] = dv
            dY[1] = ((F * s_t - drag * se + lift * ce) / m - g * cth) / vv
            dY[2] = om
            dY[3] = moment / inertia
            dY[4] = vv * cth
            dY[5] = vv * sth
            dY[6] = -mdot
            return dY, alpha_a, mach
        dY[0] = np.where(rail & (v <= 0.0) & (dv < 0.0), 0.0, dv)
        dY[1] = np.where(rail, 0.0, ((F * s_t - drag * se + lift * ce) / m - g * cth) / vv)
        dY[2] = np.where(rail, 0.0, om)
        dY[3] = np.where(rail, 0.0, moment / inertia)
        vx = np.where(rail, v, vv)
        dY[4] = vx * cth
        dY[5] = vx * sth
        dY[6] = -mdot
        return dY, alpha_a, mach

    # -- integration ---------------------------------------------------------------------
    def _next_knot(self, t: np.ndarray, c: np.ndarray) -> np.ndarray:
        """Flight time of the first thrust knot after ``t`` for samples ``c`` (inf: none)."""
        kt = self.thrust.t
        sc = self.inp.time_scale[c]
        j = np.searchsorted(kt, t * sc, side='right')
        K = len(kt)
        tk = np.where(j < K, kt[np.minimum(j, K - 1)] / sc, math.inf)
        close = tk - t <= 1e-12 * np.maximum(1.0, np.abs(t))
        if close.any():
            j2 = j + 1
            tk2 = np.where(j2 < K, kt[np.minimum(j2, K - 1)] / sc, math.inf)
            tk = np.where(close, tk2, tk)
        return tk

    def _dense(self, Yold: np.ndarray, K: list[np.ndarray], h: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """State at ``t + theta h`` from the step's stages (4th-order DP5 interpolant)."""
        th = theta
        powers = np.stack((th, th * th, th * th * th, th * th * th * th))
        coef = _P @ powers  # (7 stages, k)
        out = Yold + (h * coef[0]) * K[0]
        for s in _P_ROWS:
            out = out + (h * coef[s]) * K[s]
        return out

    def _locate(
        self,
        Yold: np.ndarray,
        K: list[np.ndarray],
        h: np.ndarray,
        fun: Any,
        iters: int = 34,
    ) -> np.ndarray:
        """theta in (0, 1] where ``fun(Y)`` (negative at 0, >= 0 at 1) crosses zero (bisection)."""
        lo = np.zeros(len(h))
        hi = np.ones(len(h))
        for _ in range(iters):
            mid = 0.5 * (lo + hi)
            pos = fun(self._dense(Yold, K, h, mid)) >= 0.0
            hi = np.where(pos, mid, hi)
            lo = np.where(pos, lo, mid)
        return hi

    def _initial_step(self, t: np.ndarray, Y: np.ndarray, f0: np.ndarray, c: np.ndarray) -> np.ndarray:
        """Hairer's starting step, as solve_ivp's ``select_initial_step`` (order 4 estimator)."""
        scale = self.atol + np.abs(Y) * self.rtol
        d0 = np.sqrt(np.mean((Y / scale) ** 2, axis=0))
        d1 = np.sqrt(np.mean((f0 / scale) ** 2, axis=0))
        h0 = np.where((d0 < 1e-5) | (d1 < 1e-5), 1e-6, 0.01 * d0 / np.maximum(d1, 1e-300))
        h0 = np.minimum(h0, 1.0)
        y1 = Y + h0 * f0
        f1, _, _ = self.rhs(t + h0, y1, c, self.on_rail[c])
        d2 = np.sqrt(np.mean(((f1 - f0) / scale) ** 2, axis=0)) / h0
        dm = np.maximum(d1, d2)
        h1 = np.where(dm <= 1e-15, np.maximum(1e-6, h0 * 1e-3), (0.01 / np.maximum(dm, 1e-300)) ** 0.2)
        return np.minimum(100.0 * h0, h1)

    def _record_grid(
        self,
        c: np.ndarray,
        t_old: np.ndarray,
        t_new: np.ndarray,
        step: tuple[np.ndarray, list[np.ndarray], np.ndarray],
    ) -> None:
        Yold, K, h = step
        rec = self.record
        if rec is None or len(rec.grid) == 0 or len(c) == 0:
            return
        if self.n_rec < self.n:
            keep = c < self.n_rec
            if not keep.any():
                return
            c, t_old, t_new, Yold, h = c[keep], t_old[keep], t_new[keep], Yold[:, keep], h[keep]
            K = [k[:, keep] for k in K]
        f = rec.filled[c]
        upto = np.searchsorted(rec.grid, t_new, side='right')
        cnt = np.maximum(upto - f, 0)
        total = int(cnt.sum())
        if total == 0:
            return
        rep = np.repeat(np.arange(len(c)), cnt)
        offs = np.arange(total) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        gi = f[rep] + offs
        theta = np.clip((rec.grid[gi] - t_old[rep]) / h[rep], 0.0, 1.0)
        Ys = self._dense(Yold[:, rep], [k[:, rep] for k in K], h[rep], theta)
        rec.Y[c[rep], :, gi] = Ys.T
        rec.filled[c] = f + cnt

    def _phase_of(self, i: int) -> int:
        if self.status[i] == IMPACT:
            return 3
        if self.on_rail[i]:
            return 0
        return 2 if self.burned[i] else 1

    def _extra(
        self, i: int, t: float, Y: np.ndarray, name: str | None = None, phase: int | None = None
    ) -> None:
        if self.record is not None and self.record.extra_t:
            self.record.extra_t[i].append(float(t))
            self.record.extra_Y[i].append(np.array(Y, float))
            self.record.extra_phase[i].append(self._phase_of(i) if phase is None else phase)
        if self.event_states and name is not None:
            self.event_states[i][name] = np.array(Y, float)

    def declare_burnout(self, t_burnout: np.ndarray | float) -> None:
        """Thrust ends at ``t_burnout`` s (per sample or one value): no thrust after it."""
        tb = np.broadcast_to(np.asarray(t_burnout, float), (self.n,))
        self.cutoff = np.maximum(tb, 0.0).copy()
        done_now = (self.t >= self.cutoff) & ~self.burned
        for i in np.flatnonzero(done_now):
            self.cutoff[i] = self.t[i]
            self._burnout(i)

    def _burnout(self, i: int) -> None:
        self.burned[i] = True
        self.need_k1[i] = True
        self.ev_bo_t[i] = self.t[i]
        self.ev_bo_v[i] = self.Y[0, i]
        if self.on_rail[i] and self.Y[0, i] <= 0.0:
            self.status[i] = STUCK_ON_RAIL
        self._extra(i, self.t[i], self.Y[:, i], 'burnout')

    def advance(self, t_end: float | np.ndarray, *, t_max: float = math.inf) -> None:
        """Integrate every running sample up to ``t_end`` s (or its terminal event).

        ``t_max``: samples still flying at this time are marked ``no impact``.
        """
        t_end_a = np.minimum(np.broadcast_to(np.asarray(t_end, float), (self.n,)), self.t_stop)
        if self.scalar and self.n <= SCALAR_MAX:
            advance_scalar(self, t_end_a, t_max)
            return
        rtol = self.rtol
        atol = self.atol
        while True:
            tol = 1e-12 * np.maximum(1.0, np.abs(self.t))
            # already at t_end but for rounding (live chunks): there, without a step
            near = (self.status == RUNNING) & (self.t < t_end_a) & (t_end_a - self.t <= tol)
            self.t[near] = t_end_a[near]
            # burnout declared a rounding error ahead: burn out now
            for i in np.flatnonzero(
                (self.status == RUNNING)
                & ~self.burned
                & (self.cutoff > self.t)
                & (self.cutoff - self.t <= tol)
            ):
                self.cutoff[i] = self.t[i]
                self._burnout(i)
            run = (self.status == RUNNING) & (self.t < t_end_a)
            c = np.flatnonzero(run)
            if len(c) == 0:
                break
            t = self.t[c]
            Y = self.Y[:, c]
            rail = self.on_rail[c]
            nk = self.need_k1[c]
            if nk.any():
                s = np.flatnonzero(nk)
                f, _, _ = self.rhs(t[s], Y[:, s], c[s], rail[s])
                self.K1[:, c[s]] = f
                self.need_k1[c[s]] = False
                hn = np.isnan(self.h[c[s]])
                if hn.any():
                    q = s[hn]
                    self.h[c[q]] = self._initial_step(t[q], Y[:, q], f[:, hn], c[q])
            h = self.h[c].copy()
            # end exactly at burnout (thrust discontinuity) and at t_end
            to_cut = np.where(~self.burned[c] & (self.cutoff[c] > t), self.cutoff[c] - t, math.inf)
            hit_cut = to_cut <= h
            h = np.where(hit_cut, to_cut, h)
            if self.options.thrust and len(self.thrust.t) > 1:
                # steps end on the thrust knots while burning: the forcing is smooth inside a step
                knot = self._next_knot(t, c)
                to_knot = np.where(~self.burned[c], knot - t, math.inf)
                h = np.where(to_knot < h, to_knot, h)
            to_end = t_end_a[c] - t
            hit_end = to_end <= h
            h = np.minimum(h, to_end)
            hit_cut &= h == to_cut
            if np.any(h < 1e-12 * np.maximum(1.0, np.abs(t))):
                bad = c[h < 1e-12 * np.maximum(1.0, np.abs(t))]
                self.status[bad] = STEP_FAILED
                continue
            t_new = t + h
            t_new = np.where(hit_cut, self.cutoff[c], t_new)
            t_new = np.where(hit_end & ~hit_cut, t_end_a[c], t_new)
            st = self._step_thrust(t, h, c)
            K = [self.K1[:, c]]
            for s in range(1, _N_STAGES):
                dy = _A[s, 0] * K[0]
                for j in range(1, s):
                    dy = dy + _A[s, j] * K[j]
                # never past the step's end (burnout, last known thrust) by rounding
                f, _, _ = self.rhs(np.minimum(t + _C[s] * h, t_new), Y + h * dy, c, rail, st)
                K.append(f)
            dy = _B[0] * K[0]
            for j in range(1, _N_STAGES):
                dy = dy + _B[j] * K[j]
            Y_new = Y + h * dy
            f_new, alpha_new, mach_new = self.rhs(t_new, Y_new, c, rail, st)
            K.append(f_new)
            errv = _E[0] * K[0]
            for j in range(1, 7):
                errv = errv + _E[j] * K[j]
            errv = h * errv
            scale = atol + np.maximum(np.abs(Y), np.abs(Y_new)) * rtol
            q = errv / scale
            err = np.sqrt(
                (q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2 + q[4] ** 2 + q[5] ** 2 + q[6] ** 2) / 7.0
            )
            acc = err < 1.0
            factor = np.where(
                err == 0.0,
                _MAX_FACTOR,
                np.minimum(_MAX_FACTOR, _SAFETY * np.maximum(err, 1e-300) ** _ERR_EXP),
            )
            # rejected: shrink (not below 0.2); accepted: grow from the step actually taken
            rej = ~acc
            if rej.any():
                self.h[c[rej]] = h[rej] * np.maximum(_MIN_FACTOR, np.minimum(factor[rej], 1.0))
            if not acc.any():
                continue
            a = np.flatnonzero(acc)
            ca = c[a]
            grow = np.maximum(factor[a], _MIN_FACTOR)
            # a step shortened to hit burnout/t_end keeps the longer proposal for the next one
            self.h[ca] = np.where(hit_cut[a] | hit_end[a], np.maximum(self.h[ca], h[a] * grow), h[a] * grow)
            if len(a) == len(c):  # all accepted: views, no copies
                Ka = K
                Yo, Yn, ta, tn, ha = Y, Y_new, t, t_new, h
            else:
                Ka = [k[:, a] for k in K]
                Yo, Yn, ta, tn, ha = Y[:, a], Y_new[:, a], t[a], t_new[a], h[a]
            self.steps[ca] += 1
            rail_a = rail[a]
            # events: rail exit (terminal for the rail phase), impact (terminal), apogee
            L = self.rocket.rail_length
            ex = rail_a & (np.hypot(Yn[4], Yn[5]) - L >= 0.0)
            free = ~rail_a
            imp = free & (Yn[5] <= 0.0) & (Yo[5] > 0.0)
            apo = free & np.isnan(self.ev_apo_t[ca]) & (Yn[1] <= 0.0) & (Yo[1] > 0.0)
            theta_end = np.ones(len(a))
            if ex.any():
                s = np.flatnonzero(ex)
                theta_end[s] = self._locate(
                    Yo[:, s], [k[:, s] for k in Ka], ha[s], lambda Z, L=L: np.hypot(Z[4], Z[5]) - L
                )
            if imp.any():
                s = np.flatnonzero(imp)
                theta_end[s] = self._locate(Yo[:, s], [k[:, s] for k in Ka], ha[s], lambda Z: -Z[5])
            if apo.any():
                s = np.flatnonzero(apo)
                th_a = self._locate(Yo[:, s], [k[:, s] for k in Ka], ha[s], lambda Z: -Z[1])
                th_a = np.minimum(th_a, theta_end[s])
                Ya = self._dense(Yo[:, s], [k[:, s] for k in Ka], ha[s], th_a)
                ok = th_a <= theta_end[s]
                for jj, i in enumerate(ca[s]):
                    if ok[jj]:
                        self.ev_apo_t[i] = ta[s][jj] + th_a[jj] * ha[s][jj]
                        self.ev_apo_y[i] = Ya[5, jj]
                        self.y_max[i] = max(self.y_max[i], Ya[5, jj])
                        self._extra(i, self.ev_apo_t[i], Ya[:, jj], 'apogee')
            trunc = ex | imp
            if trunc.any():
                s = np.flatnonzero(trunc)
                Yt = self._dense(Yo[:, s], [k[:, s] for k in Ka], ha[s], theta_end[s])
                Yn = Yn.copy()
                tn = tn.copy()
                Yn[:, s] = Yt
                tn[s] = ta[s] + theta_end[s] * ha[s]
            self._record_grid(ca, ta, tn, (Yo, Ka, ha))
            self.t[ca] = tn
            self.Y[:, ca] = Yn
            self.K1[:, ca] = f_new[:, a]
            # bookkeeping on the accepted (untruncated) end points
            plain = free & ~trunc
            if plain.any():
                s = np.flatnonzero(plain)
                a_end = alpha_new[a][s]
                aa = np.abs(a_end)
                # the extremum of alpha inside the step (cubic Hermite on alpha and d(alpha)/dt)
                cs = ca[s]
                a0 = self.alpha_last[cs]
                hd0 = ha[s] * (Ka[0][2, s] - Ka[0][1, s])
                hd1 = ha[s] * (f_new[2, a][s] - f_new[1, a][s])
                tpk = tn[s]
                turn = np.flatnonzero((hd0 * hd1 <= 0.0) & np.isfinite(a0))
                if len(turn):
                    peak, t_in = _hermite_peak(a0[turn], a_end[turn], hd0[turn], hd1[turn])
                    inner = peak > aa[turn]
                    aa = aa.copy()
                    aa[turn] = np.where(inner, peak, aa[turn])
                    tpk = tpk.copy()
                    tpk[turn] = np.where(inner, ta[s][turn] + t_in * ha[s][turn], tpk[turn])
                better = aa > self.max_alpha[ca[s]]
                self.max_alpha[ca[s]] = np.where(better, aa, self.max_alpha[ca[s]])
                self.max_alpha_t[ca[s]] = np.where(better, tpk, self.max_alpha_t[ca[s]])
                self.alpha_last[cs] = a_end
                if self._aero_on:
                    self._check_table(mach_new[a][s], aa)
            self.y_max[ca] = np.maximum(self.y_max[ca], Yn[5])
            if self.record is not None and self.record.extra_t:
                for jj in np.flatnonzero(~trunc):
                    i = ca[jj]
                    if hit_cut[a][jj] or hit_end[a][jj]:
                        self._extra(i, tn[jj], Yn[:, jj])
            for jj in np.flatnonzero(ex):
                i = ca[jj]
                self.on_rail[i] = False
                self.Y[3, i] += self.inp.tipoff[i]
                self.need_k1[i] = True
                self.ev_rail_t[i] = tn[jj]
                self.alpha_last[i] = float(self.incidence(self.Y[:, i : i + 1], np.array([i]))[0])
                self.ev_rail_v[i] = Yn[0, jj]
                self._extra(i, tn[jj], self.Y[:, i], 'rail_exit')
            for jj in np.flatnonzero(imp):
                i = ca[jj]
                self.status[i] = IMPACT
                self.ev_imp_t[i] = tn[jj]
                self.ev_imp_x[i] = Yn[4, jj]
                self.ev_imp_v[i] = Yn[0, jj]
                self._extra(i, tn[jj], Yn[:, jj], 'impact', phase=3)
            for jj in np.flatnonzero(hit_cut[a] & ~trunc):
                i = ca[jj]
                if not self.burned[i]:
                    self._burnout(i)
        late = (self.status == RUNNING) & (self.t >= t_max)
        self.status[late] = NO_IMPACT

    def _check_table(self, mach: np.ndarray, aa: np.ndarray) -> None:
        if 'Mach' not in self._warned and (np.any(mach > self._m_hi) or np.any(mach < self._m0)):
            self._warned.add('Mach')
            bad = mach[(mach > self._m_hi) | (mach < self._m0)][0]
            warnings.warn(
                AeroTableWarning(
                    f'{self.rocket.source}: Mach = {bad:.4g} outside the aero table '
                    f'[{self._m0:g}, {self._m_hi:g}]: clamped (warned once)'
                ),
                stacklevel=4,
            )
        if 'alpha' not in self._warned and np.any(aa > self._a_hi):
            self._warned.add('alpha')
            warnings.warn(
                AeroTableWarning(
                    f'{self.rocket.source}: |alpha| (deg) = {math.degrees(float(aa.max())):.4g} outside '
                    f'the aero table [0, {math.degrees(self._a_hi):g}]: clamped (warned once)'
                ),
                stacklevel=4,
            )

    def run(self, *, t_max: float = 1000.0) -> Outcome:
        """Integrate every sample to impact (or failure) and return the outcome."""
        self.advance(math.inf, t_max=t_max)
        return self.outcome()

    def outcome(self) -> Outcome:
        """Per-sample results so far."""
        return Outcome(
            status=self.status.copy(),
            range=self.ev_imp_x.copy(),
            apogee=np.maximum(self.y_max, np.nan_to_num(self.ev_apo_y, nan=0.0)),
            apogee_time=self.ev_apo_t.copy(),
            flight_time=self.ev_imp_t.copy(),
            impact_speed=self.ev_imp_v.copy(),
            rail_exit_time=self.ev_rail_t.copy(),
            rail_exit_speed=self.ev_rail_v.copy(),
            burnout_time=self.ev_bo_t.copy(),
            burnout_speed=self.ev_bo_v.copy(),
            max_alpha=self.max_alpha.copy(),
            max_alpha_time=self.max_alpha_t.copy(),
            final_mass=self.Y[6].copy(),
            steps=self.steps.copy(),
        )

    def incidence(self, Y: np.ndarray, c: np.ndarray) -> np.ndarray:
        """Aerodynamic incidence alpha_a, rad, of states ``Y`` (7, k) of samples ``c``."""
        v, th, ph = Y[0], Y[1], Y[2]
        alpha = ph - th
        if not self._wind_on:
            return alpha
        vv = np.maximum(v, 1e-9)
        w = self.wind(np.maximum(Y[5], 0.0), c)
        vax = vv * np.cos(th) - w
        vay = vv * np.sin(th)
        return np.where(w == 0.0, alpha, ph - np.arctan2(vay, vax))
