"""Trajectory: launch-rail phase, then free flight to impact, with events.

:class:`Flight` integrates the equations of :mod:`srm_flight.dynamics` in steps driven by
the thrust known so far (:meth:`Flight.advance`): the offline tools call it once with the
whole thrust curve, the live node calls it as thrust samples arrive. At burnout
:meth:`Flight.finish` cuts the thrust and completes the ballistic phase to impact.

Integration: the vectorised core of :mod:`srm_flight.batch` with one sample (the same
code, tableau and step control as ``srm fly dispersion``, so a dispersion without spread
reproduces this flight): Dormand-Prince 5(4), ``rtol = 1e-6`` and per-component absolute
tolerances :data:`ATOL` (1e-4 m/s, 1e-8 rad, 1e-7 rad/s, 1e-3 m, 1e-5 kg): the range of
a 20 km flight is then within about 2 m (1e-4) of a 1e-9 solution. Events: rail exit
(distance along the rail = rail length, terminal for the rail phase), apogee (theta
crosses 0 downwards), impact (y = 0 downwards, terminal); burnout is the end of the thrust
(its time is known from the source, or declared by the node), where a step always ends.
Output is sampled every ``output_dt`` (default 5 ms) on the dense output plus the event
instants; :meth:`FlightResult.decimated` thins it for JSON and plots.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass, field
from enum import IntEnum
from typing import Any

import numpy as np

from srm_flight.atmosphere import G0, isa
from srm_flight.batch import (
    ATOL,
    IMPACT,
    RTOL,
    STEP_FAILED,
    BatchFlight,
    BatchThrust,
    SampleInputs,
    WindProfile,
)
from srm_flight.critical import PROBE_TIPOFF, PROBE_WINDOW, critical_period
from srm_flight.dynamics import ModelOptions, State
from srm_flight.errors import FlightError, FlightInputError, MassDataWarning, StabilityWarning
from srm_flight.rocket import Rocket
from srm_flight.thrust import ThrustCurve, ThrustTable

__all__ = [
    'ATOL',
    'METHOD',
    'MISALIGNMENT_CONVENTION',
    'RTOL',
    'Flight',
    'FlightResult',
    'Phase',
    'Summary',
    'check_elevation',
    'result_from_batch',
    'simulate',
]

METHOD = 'RK45'


#: How the sign of the misalignment is meant (printed with every flight).
MISALIGNMENT_CONVENTION = (
    'positive delta/e: thrust line turned towards the +alpha side of the body axis in the firing '
    'plane, a nose-down pitching moment M_T = -T [(x_e - x_cg) sin delta + e cos delta]'
)


class Phase(IntEnum):
    """Flight phase (values as in srm_interfaces/msg/FlightState)."""

    RAIL = 0
    POWERED = 1
    BALLISTIC = 2
    IMPACT = 3


def check_elevation(elevation_deg: float, *, name: str = 'elevation') -> float:
    """Elevation in rad after checking it lies in (0, 90) deg; FlightInputError otherwise."""
    e = float(elevation_deg)
    if not (0.0 < e < 90.0) or not math.isfinite(e):
        raise FlightInputError(f'{name} {elevation_deg!r} deg outside (0, 90)')
    return math.radians(e)


@dataclass(slots=True)
class Summary:
    """Ballistic outcome of one flight (SI; angles rad).

    Attributes
    ----------
    range : float
        Downrange distance at impact, m.
    apogee : float
        Maximum height above the launcher, m.
    burnout_speed, burnout_time : float
        Speed at burnout, m/s; burnout time since ignition, s.
    max_alpha : float
        Largest |alpha| (aerodynamic incidence) after rail exit, rad, over the integrator's
        accepted steps; at ``max_alpha_time`` s.
    flight_time : float
        Ignition to impact, s.
    rail_exit_speed, rail_exit_time : float
        Speed, m/s, and time, s, at rail exit.
    impact_speed : float
        m/s.
    total_impulse : float
        Of the thrust used, N s.
    propellant_burned : float
        kg.
    statically_stable : bool
        Static margin > 0 over the Mach range and CG travel.
    stability : str
        One-line stability report.
    misalignment_angle, misalignment_offset : float
        Thrust misalignment flown, rad and m (positive: thrust line turned to the +alpha
        side, nose-down pitching moment in the firing plane).
    critical_period, pitch_period : float
        Initial critical period after rail exit and the pitching-oscillation period, s
        (:mod:`srm_flight.critical`; NaN when not computed).
    """

    range: float = math.nan
    apogee: float = math.nan
    burnout_speed: float = math.nan
    burnout_time: float = math.nan
    max_alpha: float = math.nan
    flight_time: float = math.nan
    rail_exit_speed: float = math.nan
    rail_exit_time: float = math.nan
    impact_speed: float = math.nan
    total_impulse: float = math.nan
    propellant_burned: float = math.nan
    statically_stable: bool = True
    stability: str = ''
    max_alpha_time: float = math.nan
    misalignment_angle: float = math.nan
    misalignment_offset: float = math.nan
    critical_period: float = math.nan
    pitch_period: float = math.nan

    def contract(self) -> dict[str, Any]:
        """The ``srm fly --json`` summary: contract keys first, then the extra ones."""
        return {
            'range_m': self.range,
            'apogee_m': self.apogee,
            'burnout_speed_mps': self.burnout_speed,
            'max_alpha_deg': math.degrees(self.max_alpha),
            'flight_time_s': self.flight_time,
            'rail_exit_speed_mps': self.rail_exit_speed,
            'burnout_time_s': self.burnout_time,
            'rail_exit_time_s': self.rail_exit_time,
            'impact_speed_mps': self.impact_speed,
            'total_impulse_Ns': self.total_impulse,
            'propellant_burned_kg': self.propellant_burned,
            'statically_stable': self.statically_stable,
            'stability': self.stability,
            'max_alpha_time_s': self.max_alpha_time,
            'misalignment_angle_rad': self.misalignment_angle,
            'misalignment_offset_m': self.misalignment_offset,
            'misalignment_sign_convention': MISALIGNMENT_CONVENTION,
            'critical_period_s': self.critical_period,
            'pitch_period_s': self.pitch_period,
            'burn_exceeds_critical_period': (
                None
                if math.isnan(self.critical_period) or math.isnan(self.burnout_time)
                else bool(self.burnout_time - self.rail_exit_time > self.critical_period)
            ),
        }

    def as_dict(self) -> dict[str, Any]:
        """Field -> value."""
        return asdict(self)


@dataclass
class FlightResult:
    """Sampled trajectory and its summary.

    Arrays (same length): ``t`` s, ``v`` m/s, ``theta``, ``phi``, ``alpha`` rad, ``omega``
    rad/s, ``x``, ``y`` m, ``m`` kg, ``mach``, ``thrust`` N, ``phase`` (:class:`Phase`).
    """

    t: np.ndarray
    v: np.ndarray
    theta: np.ndarray
    phi: np.ndarray
    omega: np.ndarray
    x: np.ndarray
    y: np.ndarray
    m: np.ndarray
    alpha: np.ndarray
    mach: np.ndarray
    thrust: np.ndarray
    phase: np.ndarray
    summary: Summary
    elevation: float
    events: dict[str, float] = field(default_factory=dict)

    ARRAYS = ('t', 'x', 'y', 'v', 'alpha', 'omega', 'phi', 'theta', 'm', 'mach', 'thrust', 'phase')

    def decimated(self, max_points: int = 2000) -> dict[str, np.ndarray]:
        """Every array thinned to at most ``max_points`` samples (first and last kept)."""
        n = len(self.t)
        if n <= max_points:
            idx = np.arange(n)
        else:
            idx = np.unique(np.linspace(0, n - 1, max_points).round().astype(int))
        return {k: getattr(self, k)[idx] for k in self.ARRAYS}


class Flight:
    """One flight, integrated as thrust becomes known (the batch core with ``n = 1``).

    Parameters
    ----------
    rocket : Rocket
    thrust : ThrustTable
        Thrust lookup (whole curve offline; growing live).
    elevation_deg : float
        Launch elevation theta_0 in (0, 90) deg.
    options : ModelOptions, optional
    rail : bool
        Start constrained on the rail of ``rocket.rail_length`` (False: free flight at once).
    initial_speed : float
        Speed at t = 0, m/s (free start needs > 0).
    initial_alpha, initial_omega : float
        Initial incidence, rad, and pitch rate, rad/s (free start only).
    output_dt : float
        Output sampling step, s.
    rtol : float
        Relative tolerance; absolute ones are :data:`ATOL`.
    method : str
        Only ``'RK45'`` (Dormand-Prince 5(4) of :mod:`srm_flight.batch`).
    inputs : SampleInputs, optional
        The sample's inputs (default: the rocket file's, no wind); overrides
        ``elevation_deg`` and the initial state.
    wind_profile : WindProfile, optional
    t_record : float
        Output recorded up to this flight time, s.
    probe : bool
        Fly a disturbed copy alongside (its own steps; the flight is unchanged) to measure
        the initial critical period and the pitch period (:mod:`srm_flight.critical`).
    knot_steps : bool
        End the steps on every thrust sample while burning (default: the offline accuracy
        and smoothness, the same flight as ``srm fly dispersion``). False (the live node's
        CPU budget): error-controlled steps only, the range then within ~2e-4 of it.
    """

    def __init__(
        self,
        rocket: Rocket,
        thrust: ThrustTable,
        *,
        elevation_deg: float,
        options: ModelOptions | None = None,
        rail: bool = True,
        initial_speed: float = 0.0,
        initial_alpha: float = 0.0,
        initial_omega: float = 0.0,
        output_dt: float = 0.005,
        rtol: float = RTOL,
        method: str = METHOD,
        inputs: SampleInputs | None = None,
        wind_profile: WindProfile | None = None,
        t_record: float = 1200.0,
        probe: bool = True,
        knot_steps: bool = True,
    ) -> None:
        th0 = check_elevation(elevation_deg)
        if method != METHOD:
            raise FlightInputError(f'method {method!r}: only {METHOD!r} (Dormand-Prince 5(4)) is implemented')
        self.rocket = rocket
        self.thrust = thrust
        self.elevation = th0
        self.options = options or ModelOptions()
        self.output_dt = float(output_dt)
        if inputs is None:
            inputs = SampleInputs.nominal(
                rocket,
                1,
                elevation_deg=elevation_deg,
                options=self.options,
                initial_speed=initial_speed,
                initial_alpha=initial_alpha,
                initial_omega=initial_omega,
            )
        self.inputs = inputs
        self.probe = bool(probe)
        t_stop = None
        if self.probe:
            disturbed = inputs.take(np.array([0]))
            disturbed.tipoff = disturbed.tipoff + PROBE_TIPOFF
            inputs = SampleInputs.concatenate([inputs.take(np.array([0])), disturbed])
            t_stop = np.array([math.inf, PROBE_WINDOW])
        free_start = not (rail and rocket.rail_length > 0.0)
        if free_start and initial_speed <= 0.0 and inputs.initial_speed[0] <= 0.0:
            raise FlightInputError('initial_speed must be > 0 m/s for a start without launch rail')
        self._n_knots = -1
        grid = np.arange(1, math.floor(t_record / self.output_dt) + 1) * self.output_dt
        self.batch = BatchFlight(
            rocket,
            self._batch_thrust(),
            inputs,
            options=self.options,
            wind_profile=wind_profile,
            rail=rail,
            rtol=rtol,
            record_grid=grid,
            record_events=True,
            t_stop=t_stop,
        )
        self.batch.knot_steps[0] = bool(knot_steps)
        if self.probe:
            self.batch.knot_steps[1] = False  # the probe: error-controlled steps only (cheaper)
        if math.isfinite(thrust.cutoff):
            self.batch.declare_burnout(thrust.cutoff)
        self.burned_out = False
        self.burnout_time = math.nan

    def _batch_thrust(self) -> BatchThrust:
        tab = self.thrust
        self._n_knots = len(tab.t)
        return BatchThrust(tab.t, tab.F, tab.mdot)

    def _sync_thrust(self) -> None:
        if len(self.thrust.t) != self._n_knots:
            self.batch.thrust = self._batch_thrust()

    @property
    def t(self) -> float:
        """Current flight time, s."""
        return float(self.batch.t[0])

    @property
    def state(self) -> State:
        """Current state."""
        return State._make(self.batch.Y[:, 0].tolist())

    @property
    def phase(self) -> Phase:
        """Current phase."""
        return Phase(self.batch._phase_of(0))

    @property
    def events(self) -> dict[str, float]:
        """Event name -> time, s (rail_exit, burnout, apogee, impact) so far."""
        b = self.batch
        ev = {
            'rail_exit': b.ev_rail_t[0],
            'burnout': b.ev_bo_t[0],
            'apogee': b.ev_apo_t[0],
            'impact': b.ev_imp_t[0],
        }
        if self.burned_out:
            ev['burnout'] = self.burnout_time
        return {k: float(v) for k, v in ev.items() if math.isfinite(v)}

    def advance(self, t_end: float) -> None:
        """Integrate from the current time to ``t_end`` s (thrust must be known up to it)."""
        self._sync_thrust()
        self.batch.advance(float(t_end))
        if self.batch.status[0] == STEP_FAILED:
            raise FlightError(f'trajectory integration failed at t = {self.t:.4f} s: step size underflow')

    def declare_burnout(self, t_burnout: float | None = None) -> None:
        """Thrust ends: no thrust after ``t_burnout`` s (default: now)."""
        tb = self.t if t_burnout is None else float(t_burnout)
        self.thrust.cutoff = max(tb, self.t)
        self.batch.declare_burnout(self.thrust.cutoff)
        self.burnout_time = tb
        self.burned_out = True

    def finish(self, *, t_burnout: float | None = None, t_max: float = 1000.0) -> FlightResult:
        """Declare burnout, integrate the ballistic phase to impact, return the result.

        Raises
        ------
        FlightError
            The rocket never left the rail, or did not land within ``t_max`` s.
        """
        if not self.burned_out:
            self.declare_burnout(t_burnout)
        if self.phase is Phase.RAIL:
            raise FlightError(
                f'thrust ended at t = {self.burnout_time:.3f} s with the rocket still on the '
                f'launch rail (thrust too low for the rocket mass {self.rocket.m0:g} kg)'
            )
        self._sync_thrust()
        t_end = self.t + t_max
        self.batch.advance(t_end, t_max=t_end)
        st = int(self.batch.status[0])
        if st == STEP_FAILED:
            raise FlightError(f'trajectory integration failed at t = {self.t:.4f} s: step size underflow')
        if st != IMPACT:
            raise FlightError(f'no impact within {t_max:g} s of flight')
        return self.result()

    def result(self) -> FlightResult:
        """The trajectory so far and its summary (complete after :meth:`finish`)."""
        return result_from_batch(
            self.batch, 0, self.thrust, burnout_time=self.burnout_time, probe=1 if self.probe else None
        )


def result_from_batch(
    batch: BatchFlight,
    i: int,
    table: ThrustTable,
    *,
    burnout_time: float = math.nan,
    probe: int | None = None,
) -> FlightResult:
    """:class:`FlightResult` of sample ``i`` of a batch run with ``record_events``.

    ``probe``: index of the disturbed copy of sample ``i`` (critical and pitch periods).
    """
    rec = batch.record
    if rec is None or not rec.extra_t:
        raise FlightError('the batch flight was run without recording (record_events=False)')
    k = int(rec.filled[i])
    t_grid = rec.grid[:k]
    Y_grid = rec.Y[i, :, :k]
    t_ex = np.asarray(rec.extra_t[i])
    Y_ex = np.asarray(rec.extra_Y[i]).T
    ph_ex = np.asarray(rec.extra_phase[i])
    ev = {
        'rail_exit': batch.ev_rail_t[i],
        'burnout': batch.ev_bo_t[i],
        'apogee': batch.ev_apo_t[i],
        'impact': batch.ev_imp_t[i],
    }
    # phase of a grid point from the event times
    t_rail = ev['rail_exit'] if math.isfinite(ev['rail_exit']) else math.inf
    t_bo = ev['burnout'] if math.isfinite(ev['burnout']) else math.inf
    ph_grid = np.where(t_grid < t_rail, Phase.RAIL, np.where(t_grid <= t_bo, Phase.POWERED, Phase.BALLISTIC))
    if batch.status[i] == IMPACT:
        keep = t_grid < ev['impact']
        t_grid, Y_grid, ph_grid = t_grid[keep], Y_grid[:, keep], ph_grid[keep]
    t = np.concatenate([t_grid, t_ex])
    Y = np.concatenate([Y_grid, Y_ex], axis=1)
    ph = np.concatenate([ph_grid, ph_ex]).astype(int)
    order = np.argsort(t, kind='stable')
    t, Y, ph = t[order], Y[:, order], ph[order]
    keep = np.concatenate([[True], np.diff(t) > 0])
    t, Y, ph = t[keep], Y[:, keep], ph[keep]
    v, theta, phi, omega, x, y, m = Y
    alpha = batch.incidence(Y, np.full(len(t), i))
    opts = batch.options
    mach = v / isa(np.clip(y + opts.launch_altitude, -5000.0, 86000.0)).a
    tt = np.asarray(table.t)
    if len(tt) and opts.thrust:
        scale = batch.inp.time_scale[i]
        thrust = np.interp(t * scale, tt, np.asarray(table.F), left=0.0, right=0.0)
        thrust[t > batch.cutoff[i]] = 0.0
    else:
        thrust = np.zeros_like(t)
    rocket = batch.rocket
    stab = rocket.stability_report
    s = Summary(statically_stable=stab.stable, stability=stab.describe())
    s.max_alpha = float(batch.max_alpha[i])
    s.max_alpha_time = float(batch.max_alpha_t[i])
    if math.isfinite(ev['rail_exit']):
        s.rail_exit_time = float(ev['rail_exit'])
        s.rail_exit_speed = float(batch.ev_rail_v[i])
    if math.isfinite(ev['burnout']):
        s.burnout_time = float(ev['burnout']) if math.isnan(burnout_time) else float(burnout_time)
        s.burnout_speed = float(batch.ev_bo_v[i])
    s.apogee = float(max(batch.y_max[i], 0.0 if math.isnan(batch.ev_apo_y[i]) else batch.ev_apo_y[i]))
    if batch.status[i] == IMPACT:
        s.range = float(batch.ev_imp_x[i])
        s.flight_time = float(ev['impact'])
        s.impact_speed = float(batch.ev_imp_v[i])
    if len(tt) and opts.thrust:
        Fi = np.where(tt <= batch.cutoff[i] * batch.inp.time_scale[i], np.asarray(table.F), 0.0)
        s.total_impulse = float(np.trapezoid(Fi, tt) / batch.inp.time_scale[i])
    else:
        s.total_impulse = 0.0
    s.propellant_burned = float(batch.inp.m_s[i] + rocket.m_p - m[-1])
    s.misalignment_angle = float(batch.inp.delta[i])
    s.misalignment_offset = float(batch.inp.e[i])
    if probe is not None and math.isfinite(ev['rail_exit']):
        G = int(min(rec.filled[i], rec.filled[probe]))
        tg = rec.grid[:G]
        a0 = batch.incidence(rec.Y[i, :, :G], np.full(G, i))
        a1 = batch.incidence(rec.Y[probe, :, :G], np.full(G, probe))
        cp = critical_period(
            tg,
            a0,
            a1,
            t_exit=float(ev['rail_exit']),
            t_burnout=s.burnout_time,
            tipoff=float(batch.inp.tipoff[probe] - batch.inp.tipoff[i]),
        )
        s.critical_period = cp.critical_period
        s.pitch_period = cp.pitch_period
    events = {k: float(v) for k, v in ev.items() if math.isfinite(v)}
    return FlightResult(
        t=t,
        v=v,
        theta=theta,
        phi=phi,
        omega=omega,
        x=x,
        y=y,
        m=m,
        alpha=alpha,
        mach=mach,
        thrust=thrust,
        phase=ph,
        summary=s,
        elevation=float(batch.inp.elevation[i]),
        events=events,
    )


def _check_mass(rocket: Rocket, curve: ThrustCurve) -> None:
    if curve.mdot is not None:
        needed = float(np.trapezoid(curve.mdot, curve.t))
        how = 'p A_t / c*'
    else:
        needed = curve.total_impulse / (G0 * rocket.isp)
        how = f'I / (g0 Isp) with Isp {rocket.isp:g} s'
    if rocket.m_p > 0 and not (0.8 <= needed / rocket.m_p <= 1.05):
        warnings.warn(
            MassDataWarning(
                f'{rocket.source}: inconsistent mass data: {curve.source} burns {needed:.2f} kg ({how}) but '
                f'propellant.mass is {rocket.m_p:g} kg'
                + (' (mass flow stops at the empty mass)' if needed > rocket.m_p else '')
            ),
            stacklevel=3,
        )


def simulate(
    rocket: Rocket,
    curve: ThrustCurve | None,
    *,
    elevation_deg: float,
    options: ModelOptions | None = None,
    rail: bool = True,
    initial_speed: float = 0.0,
    initial_alpha: float = 0.0,
    output_dt: float = 0.005,
    rtol: float = RTOL,
    method: str = METHOD,
    inputs: SampleInputs | None = None,
    wind_profile: WindProfile | None = None,
    probe: bool = True,
) -> FlightResult:
    """Whole flight for one thrust curve: rail, powered phase to burnout, ballistic to impact.

    Parameters
    ----------
    rocket : Rocket
    curve : ThrustCurve or None
        Thrust from ignition (None: no thrust, e.g. the vacuum check).
    elevation_deg : float
        Launch elevation in (0, 90) deg.
    options, rail, initial_speed, initial_alpha, output_dt, rtol, method, inputs, wind_profile, probe
        See :class:`Flight`.

    Returns
    -------
    FlightResult
    """
    check_elevation(elevation_deg)
    if curve is None:
        table = ThrustTable()
        table.cutoff = 0.0
        t_b = 0.0
    else:
        _check_mass(rocket, curve)
        table = ThrustTable.from_curve(curve)
        t_b = curve.burnout_time
    flight = Flight(
        rocket,
        table,
        elevation_deg=elevation_deg,
        options=options,
        rail=rail,
        initial_speed=initial_speed,
        initial_alpha=initial_alpha,
        output_dt=output_dt,
        rtol=rtol,
        method=method,
        inputs=inputs,
        wind_profile=wind_profile,
        probe=probe,
    )
    if t_b > 0.0:
        flight.advance(t_b)
    result = flight.finish(t_burnout=t_b)
    if not result.summary.statically_stable:
        warnings.warn(StabilityWarning(f'{rocket.source}: {result.summary.stability}'), stacklevel=2)
    return result
