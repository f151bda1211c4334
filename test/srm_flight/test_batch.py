"""Vectorised trajectory core: same model as the scalar one, samples independent of each other."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from srm_flight.batch import BatchFlight, BatchThrust, SampleInputs
from srm_flight.dynamics import Dynamics, State
from srm_flight.errors import FlightInputError, MassDataWarning
from srm_flight.rocket import load_rocket
from srm_flight.thrust import ThrustTable, synthetic_thrust
from srm_flight.trajectory import simulate


@pytest.fixture(scope='module')
def rocket():
    return load_rocket()


@pytest.fixture(scope='module')
def curve():
    return synthetic_thrust(F_mean=42000.0, ripple=0.05, ripple_hz=90.0)


def test_rhs_equals_the_scalar_model(rocket) -> None:
    """Without wind the batch right-hand side is dynamics.Dynamics.rhs_free (ISA on a 2 m grid)."""
    tab = ThrustTable([0.0, 2.0], [30000.0, 38000.0])
    dyn = Dynamics(rocket, tab, elevation=0.7)
    rng = np.random.default_rng(5)
    n = 40
    Y = np.array(
        [
            rng.uniform(50, 900, n),
            rng.uniform(-0.5, 1.2, n),
            rng.uniform(-0.5, 1.2, n),
            rng.uniform(-1, 1, n),
            rng.uniform(0, 1e4, n),
            rng.uniform(0, 9000, n),
            rng.uniform(rocket.m_s + 0.1, rocket.m0, n),
        ]
    )
    Y[2] = Y[1] + rng.uniform(-0.3, 0.3, n)
    t = rng.uniform(0, 2.5, n)
    b = BatchFlight(rocket, BatchThrust(tab.t, tab.F), SampleInputs.nominal(rocket, n, elevation_deg=40.0))
    dY, _, _ = b.rhs(t, Y, np.arange(n), np.zeros(n, bool))
    for i in range(n):
        ref = dyn.rhs_free(float(t[i]), Y[:, i])
        assert dY[:, i] == pytest.approx(ref, rel=2e-7, abs=1e-9), State._fields


def test_identical_samples_give_the_deterministic_flight_exactly(rocket, curve) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', MassDataWarning)
        det = simulate(rocket, curve, elevation_deg=30.0).summary
    n = 50
    b = BatchFlight(
        rocket,
        BatchThrust(curve.t, curve.F, burnout=curve.burnout_time),
        SampleInputs.nominal(rocket, n, elevation_deg=30.0),
    )
    b.declare_burnout(curve.burnout_time)
    out = b.run()
    assert np.all(out.completed)
    for key, ref in (
        ('range', det.range),
        ('apogee', det.apogee),
        ('max_alpha', det.max_alpha),
        ('flight_time', det.flight_time),
        ('burnout_speed', det.burnout_speed),
        ('rail_exit_speed', det.rail_exit_speed),
    ):
        assert np.max(np.abs(getattr(out, key) - ref)) <= 1e-9 * abs(ref), key


def test_a_sample_does_not_depend_on_its_neighbours(rocket, curve) -> None:
    """Per-sample step control: a flight is the same alone or among very different ones."""
    inp = SampleInputs.nominal(rocket, 3, elevation_deg=45.0)
    inp.elevation = np.radians([45.0, 20.0, 70.0])
    inp.delta = np.array([0.0, 0.004, -0.003])
    inp.wind = np.array([0.0, -8.0, 5.0])
    thrust = BatchThrust(curve.t, curve.F, burnout=curve.burnout_time)
    together = BatchFlight(rocket, thrust, inp)
    together.declare_burnout(curve.burnout_time)
    all3 = together.run()
    for i in range(3):
        alone = BatchFlight(rocket, thrust, inp.take(np.array([i])))
        alone.declare_burnout(curve.burnout_time)
        one = alone.run()
        assert one.range[0] == pytest.approx(all3.range[i], rel=1e-12)
        assert one.max_alpha[0] == pytest.approx(all3.max_alpha[i], rel=1e-12)


def test_bad_batch_inputs(rocket) -> None:
    inp = SampleInputs.nominal(rocket, 2, elevation_deg=45.0)
    inp.elevation = np.radians([45.0, 95.0])
    with pytest.raises(FlightInputError, match=r'elevation outside \(0, 90\) deg in the samples'):
        BatchFlight(rocket, BatchThrust([], np.zeros((1, 0))), inp)
    inp = SampleInputs.nominal(rocket, 1, elevation_deg=45.0)
    with pytest.raises(FlightInputError, match=r'initial_speed must be > 0 m/s'):
        BatchFlight(rocket, BatchThrust([], np.zeros((1, 0))), inp, rail=False)


def test_scalar_loop_equals_the_array_loop(rocket, curve) -> None:
    """srm fly and the live node run the float loop (n <= 4): it is the array loop's computation."""
    from srm_flight.dispersion import load_spec, sample_inputs

    spec = load_spec(rocket)
    inp = sample_inputs(rocket, spec, n=3, elevation_deg=35.0, T_meas=288.0, seed=9).inputs
    thrust = BatchThrust(curve.t, curve.F, burnout=curve.burnout_time)
    out = {}
    for scalar in (True, False):
        b = BatchFlight(rocket, thrust, inp, scalar=scalar, wind_profile=spec.wind_profile)
        b.declare_burnout(curve.burnout_time)
        out[scalar] = b.run()
    # libm and numpy may round cos/atan2 of the gusts one ulp apart: 1e-8 with wind and gusts
    # (the windless flights of srm fly agree to ~1e-13)
    for key in ('range', 'apogee', 'max_alpha', 'max_alpha_time', 'flight_time', 'rail_exit_speed'):
        a, v = getattr(out[True], key), getattr(out[False], key)
        assert np.max(np.abs(a - v)) <= 1e-8 * np.max(np.abs(v)), key
