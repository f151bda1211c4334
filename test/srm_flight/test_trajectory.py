"""Trajectory checks: vacuum parabola, energy, damping of incidence, events, chunked = one-shot."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from srm_flight.atmosphere import G0
from srm_flight.dynamics import ModelOptions
from srm_flight.errors import FlightError, FlightInputError, MassDataWarning, StabilityWarning
from srm_flight.rocket import load_rocket
from srm_flight.thrust import ThrustTable, synthetic_thrust
from srm_flight.trajectory import ATOL, RTOL, Flight, simulate


@pytest.fixture(scope='module')
def rocket():
    return load_rocket()


@pytest.mark.parametrize('el', [20.0, 45.0, 70.0])
def test_vacuum_parabola(rocket, el) -> None:
    o = ModelOptions(thrust=False, drag=False, lift=False, moments=False, gravity_varying=False)
    v0 = 300.0
    r = simulate(rocket, None, elevation_deg=el, options=o, rail=False, initial_speed=v0)
    th = math.radians(el)
    # rtol 1e-5: the smooth vacuum flight is then within a few 1e-6 of the parabola
    assert r.summary.range == pytest.approx(v0**2 * math.sin(2 * th) / G0, rel=1e-5)
    assert r.summary.apogee == pytest.approx((v0 * math.sin(th)) ** 2 / (2 * G0), rel=1e-5)
    assert r.summary.flight_time == pytest.approx(2 * v0 * math.sin(th) / G0, rel=1e-5)


def test_energy_without_drag(rocket) -> None:
    """KE + PE changes only by the thrust work and the energy carried by the burned mass."""
    o = ModelOptions(drag=False, gravity_varying=False)
    curve = synthetic_thrust(F_mean=40000.0)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', MassDataWarning)
        r = simulate(rocket, curve, elevation_deg=45.0, options=o, output_dt=2e-4)
    sel = r.t <= curve.t[-1] + 0.5  # powered phase and a bit of coasting
    t, v, m, y, alpha = r.t[sel], r.v[sel], r.m[sel], r.y[sel], r.alpha[sel]
    E = 0.5 * m * v**2 + m * G0 * y
    F = np.interp(t, curve.t, curve.F, right=0.0)
    F[t > curve.burnout_time] = 0.0
    mdot = np.where(m > rocket.m_s + 1e-9, F / (G0 * rocket.isp), 0.0)
    on_rail = r.phase[sel] == 0
    c_t = np.where(on_rail, math.cos(rocket.delta), np.cos(alpha + rocket.delta))
    power = F * v * c_t - (0.5 * v**2 + G0 * y) * mdot
    from scipy.integrate import cumulative_trapezoid

    work = cumulative_trapezoid(power, t, initial=0.0)
    err = np.max(np.abs((E - E[0]) - work)) / np.max(np.abs(E - E[0]))
    assert err < 2e-5, err


def test_stable_configuration_damps_initial_incidence(rocket) -> None:
    r = simulate(
        rocket,
        None,
        elevation_deg=45.0,
        options=ModelOptions(thrust=False),
        rail=False,
        initial_speed=400.0,
        initial_alpha=math.radians(3.0),
    )
    a = np.abs(r.alpha)
    first = a[r.t < 0.5].max()
    later = a[(r.t > 4.0) & (r.t < 5.0)].max()
    assert first == pytest.approx(math.radians(3.0), rel=1e-6)
    assert later < 0.2 * first


@pytest.mark.filterwarnings('ignore::srm_flight.errors.AeroTableWarning')
def test_unstable_configuration_diverges(rocket) -> None:
    import dataclasses

    tail_heavy = dataclasses.replace(rocket, x_s=2.6)
    with pytest.warns(StabilityWarning, match=r'STATICALLY UNSTABLE \(centre of pressure ahead of CG\)'):
        r = simulate(
            tail_heavy,
            None,
            elevation_deg=45.0,
            options=ModelOptions(thrust=False),
            rail=False,
            initial_speed=400.0,
            initial_alpha=math.radians(0.5),
        )
    assert not r.summary.statically_stable
    assert r.summary.max_alpha > math.radians(5.0)


def test_events_order_and_summary(rocket) -> None:
    curve = synthetic_thrust(F_mean=42000.0)
    r = simulate(rocket, curve, elevation_deg=45.0)
    ev = r.events
    assert 0 < ev['rail_exit'] < ev['burnout'] < ev['apogee'] < ev['impact']
    s = r.summary
    assert s.flight_time == ev['impact'] and s.range == pytest.approx(r.x[-1]) and abs(r.y[-1]) < 1e-6
    assert s.apogee >= r.y.max() and s.apogee == pytest.approx(r.y.max(), rel=1e-6)
    x_exit = np.interp(ev['rail_exit'], r.t, np.hypot(r.x, r.y))
    assert x_exit == pytest.approx(rocket.rail_length, rel=1e-6)
    assert s.propellant_burned == pytest.approx(curve.total_impulse / (G0 * rocket.isp), rel=1e-4)
    dec = r.decimated(2000)
    assert len(dec['t']) <= 2000 and dec['t'][0] == 0.0 and dec['t'][-1] == r.t[-1]
    assert RTOL == 1e-5 and len(ATOL) == 7


def test_chunked_advance_equals_one_shot(rocket) -> None:
    """The live node's way (thrust arriving in 20 ms chunks) gives the offline result."""
    curve = synthetic_thrust(F_mean=42000.0)
    one = simulate(rocket, curve, elevation_deg=20.0).summary
    tab = ThrustTable()
    f = Flight(rocket, tab, elevation_deg=20.0)
    for k in range(len(curve.t)):
        tab.append(curve.t[k], curve.F[k])
        if k % 20 == 0 and curve.t[k] <= curve.burnout_time:
            f.advance(min(curve.t[k], curve.burnout_time))
    f.advance(curve.burnout_time)
    chunked = f.finish(t_burnout=curve.burnout_time).summary
    # the chunks end steps every 20 ms: a different step sequence, same accuracy (1e-4 of range)
    assert chunked.range == pytest.approx(one.range, rel=1e-4)
    assert chunked.max_alpha == pytest.approx(one.max_alpha, rel=1e-4)


def test_bad_inputs(rocket) -> None:
    for el in (0.0, 90.0, -5.0, 120.0):
        with pytest.raises(FlightInputError, match=rf'elevation {el!r} deg outside \(0, 90\)'):
            simulate(rocket, None, elevation_deg=el, rail=False, initial_speed=10.0)
    with pytest.raises(
        FlightInputError, match=r'initial_speed must be > 0 m/s for a start without launch rail'
    ):
        Flight(rocket, ThrustTable(), elevation_deg=45.0, rail=False)
    weak = synthetic_thrust(F_mean=300.0)
    with (
        pytest.raises(FlightError, match=r'with the rocket still on the launch rail'),
        warnings.catch_warnings(),
    ):
        warnings.simplefilter('ignore', MassDataWarning)
        simulate(rocket, weak, elevation_deg=45.0)
    with pytest.warns(MassDataWarning, match=r'inconsistent mass data: synthetic burns 9.\d+ kg'):
        simulate(rocket, synthetic_thrust(F_mean=20000.0), elevation_deg=45.0)
