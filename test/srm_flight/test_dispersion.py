"""Dispersion: collapse to the deterministic flight, directions, seeds, convergence, known answers,
bad input."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from srm_flight.atmosphere import G0, isa
from srm_flight.batch import BatchFlight, BatchThrust, SampleInputs, WindProfile
from srm_flight.dispersion import (
    DispersionSpec,
    TemperatureScaling,
    bootstrap_interval,
    load_spec,
    run_dispersion,
    spec_from_dict,
)
from srm_flight.dynamics import ModelOptions
from srm_flight.errors import DispersionError, MassDataWarning
from srm_flight.rocket import load_rocket, rocket_from_dict
from srm_flight.thrust import synthetic_thrust
from srm_flight.trajectory import simulate

BAGS = Path(__file__).resolve().parents[2] / 'bags'


@pytest.fixture(scope='module')
def rocket():
    return load_rocket()


@pytest.fixture(scope='module')
def spec(rocket) -> DispersionSpec:
    return load_spec(rocket)


@pytest.fixture(scope='module')
def curve():
    # a short, clean burn (fewer knots: quick flights); not a shipped firing
    c = synthetic_thrust(F_mean=42000.0, rate=250.0)
    return c


def _quiet(fn, *a, **k):
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', MassDataWarning)
        return fn(*a, **k)


def test_zero_spread_collapses_to_the_deterministic_flight(rocket, spec, curve) -> None:
    zero = spec.with_nominal_centres().zero()
    d = run_dispersion(rocket, curve, elevation_deg=30.0, n=6, seed=1, spec=zero, T_meas=288.0, workers=1)
    det = _quiet(simulate, rocket, curve, elevation_deg=30.0).summary
    o = d.outcome
    assert np.all(o.completed)
    for key in ('range', 'apogee', 'max_alpha', 'flight_time', 'burnout_speed', 'rail_exit_speed'):
        ref = getattr(det, key)
        assert np.max(np.abs(getattr(o, key) - ref)) <= 1e-9 * abs(ref), key
    # the rocket file's centres (misalignment 0) collapse to srm fly with that misalignment
    d0 = run_dispersion(rocket, curve, elevation_deg=30.0, n=3, seed=1, spec=spec.zero(), T_meas=288.0)
    straight = _quiet(simulate, dataclasses.replace(rocket, delta=0.0, e=0.0), curve, elevation_deg=30.0)
    assert np.max(np.abs(d0.outcome.range - straight.summary.range)) <= 1e-9 * straight.summary.range


@pytest.mark.parametrize(
    ('name', 'sign'),
    [
        ('wind_surface', +1),  # tail wind (> 0) lengthens the range
        ('drag_factor', -1),
        ('structure_mass', -1),
        ('elevation_deg', +1),  # below 45 deg
        ('thrust_calibration', +1),
        ('misalignment_angle', -1),  # positive: nose-down moment, lower trajectory
        ('tipoff', +1),  # positive: nose-up pitch rate at rail exit
        ('grain_temperature', +1),  # warmer grain: shorter, stronger burn, less gravity loss
    ],
)
def test_each_spread_alone_moves_the_range_the_expected_way(rocket, spec, curve, name, sign) -> None:
    d = run_dispersion(
        rocket, curve, elevation_deg=20.0, n=12, seed=3, spec=spec.only(name), T_meas=288.0, workers=1
    )
    x = d.draws[name]
    assert np.std(x) > 0
    r = np.corrcoef(x, d.outcome.range)[0, 1]
    assert sign * r > 0.9, (name, r)


def test_gust_and_noise_spread_the_range(rocket, spec, curve) -> None:
    base = run_dispersion(rocket, curve, elevation_deg=20.0, n=4, seed=3, spec=spec.zero(), T_meas=288.0)
    assert np.ptp(base.outcome.range) == 0.0
    g = run_dispersion(rocket, curve, elevation_deg=20.0, n=8, seed=3, spec=spec.only('gust'), T_meas=288.0)
    assert np.std(g.outcome.range) > 1.0
    nz = run_dispersion(
        rocket, curve, elevation_deg=20.0, n=6, seed=3, spec=replace_noise(spec, 200.0), T_meas=288.0
    )
    # white noise on every sample averages out: tiny but real
    assert 0.0 < np.std(nz.outcome.range) < 1e-3 * np.mean(nz.outcome.range)


def replace_noise(spec: DispersionSpec, sigma: float) -> DispersionSpec:
    return dataclasses.replace(spec.only('thrust_noise'), noise_sigma=sigma, noise_scale=1.0)


def test_seeds_make_runs_reproducible(rocket, spec, curve) -> None:
    s = spec.only('wind_surface', 'drag_factor', 'grain_temperature', 'tipoff')
    a = run_dispersion(rocket, curve, elevation_deg=20.0, n=8, seed=11, spec=s, T_meas=288.0, workers=1)
    b = run_dispersion(rocket, curve, elevation_deg=20.0, n=8, seed=11, spec=s, T_meas=288.0, workers=2)
    c = run_dispersion(rocket, curve, elevation_deg=20.0, n=8, seed=12, spec=s, T_meas=288.0, workers=1)
    np.testing.assert_array_equal(
        a.outcome.range,
        run_dispersion(
            rocket, curve, elevation_deg=20.0, n=8, seed=11, spec=s, T_meas=288.0, workers=1
        ).outcome.range,
    )
    # split over two processes (chunks of 4 run the float loop): the same flights to 1e-9
    np.testing.assert_allclose(a.outcome.range, b.outcome.range, rtol=1e-9)
    for k in ('wind_surface', 'drag_factor', 'grain_temperature'):
        np.testing.assert_array_equal(a.draws[k], b.draws[k])
    assert not np.array_equal(a.outcome.range, c.outcome.range)
    # switching one spread off leaves the others' draws unchanged (one stream per input)
    a2 = run_dispersion(
        rocket, curve, elevation_deg=20.0, n=8, seed=11, spec=spec.only('wind_surface'), T_meas=288.0
    )
    np.testing.assert_array_equal(a.draws['wind_surface'], a2.draws['wind_surface'])


def test_quantiles_converge_as_n_grows() -> None:
    """The interval limits and their bootstrap error shrink like 1/sqrt(n) on a known law."""
    rng = np.random.default_rng(0)
    errs, ses = [], []
    for n in (200, 3200):
        x = rng.normal(1000.0, 50.0, n)
        si = bootstrap_interval(x, confidence=0.9, n_boot=400, seed=1)
        errs.append(abs(si['high'] - (1000.0 + 1.6448536 * 50.0)))
        ses.append(si['high_se'])
        assert si['low'] < 1000.0 < si['high'] and si['low_ci'][0] <= si['low'] <= si['low_ci'][1]
    assert ses[1] < 0.5 * ses[0]  # 16 x the samples: ~1/4 of the error
    assert errs[1] < 3 * ses[1] + 1e-9


def test_dispersion_statistics_converge(rocket, spec, curve) -> None:
    s = spec.only('wind_surface', 'drag_factor')
    small = run_dispersion(rocket, curve, elevation_deg=20.0, n=40, seed=5, spec=s, T_meas=288.0).summary(
        bootstrap=200
    )
    big = run_dispersion(rocket, curve, elevation_deg=20.0, n=160, seed=6, spec=s, T_meas=288.0).summary(
        bootstrap=200
    )
    se_mean = big['range_m']['sigma'] / math.sqrt(40)
    assert abs(small['range_m']['mean'] - big['range_m']['mean']) < 4 * se_mean
    assert big['safety_interval']['low_se'] < small['safety_interval']['low_se'] * 1.5
    assert big['range_m']['sigma'] == pytest.approx(small['range_m']['sigma'], rel=0.5)


def test_temperature_scaling_goes_through_the_ballistics() -> None:
    from srm_stand import ballistics

    ts = TemperatureScaling('sprm01', 288.0)
    k, s = ts.factors(np.array([233.0, 288.0, 313.0]))
    prop = ts.prop
    p233 = ballistics.equilibrium_pressure(ts.motor, prop, T_i=233.0)
    p288 = ballistics.equilibrium_pressure(ts.motor, prop, T_i=288.0)
    assert k[0] == pytest.approx(p233 / p288, rel=1e-12) and k[1] == 1.0 and k[2] > 1.0
    # the paper's law: p ~ exp(sigma_p dT / (1 - n)) (textbook equilibrium, within the gas-density term)
    assert k[0] == pytest.approx(math.exp(prop.sigma_p * (233.0 - 288.0) / (1 - prop.n)), rel=0.01)
    assert s[0] < 1.0 < s[2]
    F = np.array([0.0, 20000.0, 40000.0])
    rows = ts.thrust_rows(F, np.array([1.0, 1.2]))
    assert rows[0] == pytest.approx(F, rel=1e-9, abs=1e-6)
    assert rows[1, 0] == 0.0 and rows[1, 2] > 1.2 * 40000.0 * 0.99


def test_known_answer_vacuum_constant_thrust_rocket_equation_then_parabola(rocket) -> None:
    o = ModelOptions(drag=False, lift=False, moments=False, misalignment=False, gravity_varying=False)
    F, tb, v0, el = 20000.0, 0.5, 50.0, 40.0
    inp = SampleInputs.nominal(rocket, 1, elevation_deg=el, options=o, initial_speed=v0)
    b = BatchFlight(rocket, BatchThrust([0.0, tb], [F, F], burnout=tb), inp, options=o, rail=False)
    b.declare_burnout(tb)
    out = b.run()
    c = G0 * rocket.isp
    q = F / c
    m0 = rocket.m0
    mb = m0 - q * tb
    th = math.radians(el)
    speed = v0 + c * math.log(m0 / mb)
    dist = v0 * tb + c * (tb - (mb / q) * math.log(m0 / mb))
    xb, yb = dist * math.cos(th), dist * math.sin(th) - 0.5 * G0 * tb**2
    vx, vy = speed * math.cos(th), speed * math.sin(th) - G0 * tb
    T = (vy + math.sqrt(vy**2 + 2 * G0 * yb)) / G0
    assert out.burnout_speed[0] == pytest.approx(math.hypot(vx, vy), rel=1e-6)
    assert out.range[0] == pytest.approx(xb + vx * T, rel=1e-4)
    assert out.flight_time[0] == pytest.approx(tb + T, rel=1e-4)
    assert out.apogee[0] == pytest.approx(yb + vy**2 / (2 * G0), rel=1e-4)


def _drag_only_rocket(rocket):
    """The R-127 with C_x independent of alpha (so the body attitude does not matter)."""
    from srm_stand.datafiles import load_yaml

    data = load_yaml('rockets', 'r127', package='srm_flight')
    src = data.pop('_path')
    aero = data['aero']
    aero['C_x'] = [[row[0]] * len(row) for row in aero['C_x']]
    return rocket_from_dict(data, source=src)


@pytest.mark.parametrize('wind', [-10.0, 10.0])
def test_known_answer_head_and_tail_wind_by_the_drag_model(rocket, wind) -> None:
    r = _drag_only_rocket(rocket)
    o = ModelOptions(thrust=False, lift=False, moments=False, misalignment=False, gravity_varying=False)
    v0, el = 300.0, 45.0
    flat = WindProfile(kind='table', altitude=(0.0, 1e5), factor=(1.0, 1.0))
    res = {}
    for w in (0.0, wind):
        inp = SampleInputs.nominal(r, 1, elevation_deg=el, options=o, initial_speed=v0)
        inp.wind = np.array([w])
        b = BatchFlight(r, BatchThrust([], np.zeros((1, 0))), inp, options=o, rail=False, wind_profile=flat)
        b.declare_burnout(0.0)
        res[w] = b.run().range[0]

    def point_mass(t, s, w):
        _x, y, vx, vy = s
        ax_, ay = vx - w, vy
        va = math.hypot(ax_, ay)
        atm = isa(max(y, -4999.0))
        cx = float(r.aero.evaluate(np.array([va / atm.a]), np.array([0.0]))['C_x'][0])
        k = 0.5 * atm.rho * va * r.S * cx / r.m0
        return [vx, vy, -k * ax_, -k * ay - G0]

    def ground(t, s, w):
        return s[1] if t > 0 else 1.0

    ground.terminal, ground.direction = True, -1
    th = math.radians(el)
    ref = {}
    for w in (0.0, wind):
        sol = solve_ivp(
            point_mass,
            (0, 200),
            [0, 0, v0 * math.cos(th), v0 * math.sin(th)],
            args=(w,),
            events=ground,
            rtol=1e-10,
            atol=1e-8,
        )
        ref[w] = sol.y_events[0][0][0]
    assert res[wind] == pytest.approx(ref[wind], rel=1e-4)
    assert res[0.0] == pytest.approx(ref[0.0], rel=1e-4)
    change = res[wind] - res[0.0]
    assert change == pytest.approx(ref[wind] - ref[0.0], rel=0.01)
    assert (change > 0) == (wind > 0)  # tail wind lengthens, head wind shortens


def test_bad_dispersion_inputs(rocket, curve) -> None:
    with pytest.raises(
        DispersionError, match=r'r\.yaml: dispersion\.drag_factor\.sigma = -0\.1 must be >= 0'
    ):
        spec_from_dict({'drag_factor': {'dist': 'normal', 'mean': 1.0, 'sigma': -0.1}}, source='r.yaml')
    with pytest.raises(DispersionError, match=r'half_width = -1 must be >= 0'):
        spec_from_dict({'grain_temperature': {'dist': 'uniform', 'half_width': -1}}, source='r.yaml')
    with pytest.raises(DispersionError, match=r"dist = 'cauchy' is not 'normal' or 'uniform'"):
        spec_from_dict({'tipoff': {'dist': 'cauchy', 'sigma': 1}}, source='r.yaml')
    with pytest.raises(DispersionError, match=r'unknown input\(s\) winds'):
        spec_from_dict({'winds': {}}, source='r.yaml')
    with pytest.raises(DispersionError, match=r"sigma = 'big' is not a number or 'measured'"):
        spec_from_dict({'thrust_noise': {'sigma': 'big'}}, source='r.yaml')
    for n in (0, -3, 10**9):
        with pytest.raises(DispersionError, match=rf'n = {n} samples outside \[1, 100000\]'):
            run_dispersion(rocket, curve, elevation_deg=30.0, n=n)
    wide = dataclasses.replace(
        load_spec(rocket).only('grain_temperature'),
        inputs={
            'grain_temperature': load_spec(rocket)
            .inputs['grain_temperature']
            .__class__('uniform', 'measured', 0.0, 40.0)
        },
    )
    with pytest.raises(
        DispersionError,
        match=r'grain temperature band: grain temperature T_i = .* outside the accepted 223-323 K',
    ):
        run_dispersion(rocket, curve, elevation_deg=30.0, n=50, seed=0, spec=wide, T_meas=300.0)


def _srm(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, '-m', 'srm_stand.cli', 'fly', *args],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


@pytest.fixture(scope='module')
def csv_source(tmp_path_factory, curve) -> Path:
    p = tmp_path_factory.mktemp('disp') / 'firing.csv'
    np.savetxt(p, np.column_stack([curve.t, curve.F]), delimiter=',', header='time_s,thrust_N', comments='')
    return p


def test_cli_dispersion_json_and_files(csv_source, tmp_path) -> None:
    res = _srm(
        'dispersion',
        '--thrust',
        str(csv_source),
        '--elevation',
        '30',
        '--n',
        '12',
        '--seed',
        '4',
        '--json',
        '-o',
        str(tmp_path),
        '--grain-temperature',
        '288',
        '--bootstrap',
        '50',
    )
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    d = doc['dispersion']
    assert d['n'] == 12 and d['completed'] == 12 and d['fraction_unstable'] == 0.0
    for key in ('mean', 'sigma', 'q00135', 'q99865'):
        assert math.isfinite(d['range_m'][key])
    si = d['safety_interval']
    assert si['low'] <= d['range_m']['median'] <= si['high'] and si['confidence'] == 0.9973
    assert 'max_alpha_deg' in d and 'max_alpha_time_s' in d and 'apogee_m' in d
    c = doc['centre']
    assert c['misalignment_angle_rad'] == 0.0 and c['critical_period_s'] > 0 and c['pitch_period_s'] > 0
    for f in doc['files']:
        assert Path(f).stat().st_size > 1000, f
    again = _srm(
        'dispersion',
        '--thrust',
        str(csv_source),
        '--elevation',
        '30',
        '--n',
        '12',
        '--seed',
        '4',
        '--json',
        '--grain-temperature',
        '288',
        '--bootstrap',
        '50',
    )
    assert json.loads(again.stdout)['dispersion']['range_m'] == d['range_m']


def test_cli_dispersion_bad_inputs(csv_source, tmp_path) -> None:
    for n in ('0', '200000'):
        res = _srm('dispersion', '--thrust', str(csv_source), '--elevation', '30', '--n', n)
        assert (
            res.returncode == 1 and res.stderr.strip() == f'srm fly dispersion: --n {n} outside [1, 100000]'
        )
    bad = tmp_path / 'bin.csv'
    bad.write_bytes(b'\x00\x01\x02binary')
    res = _srm('dispersion', '--thrust', str(bad), '--elevation', '30', '--n', '5')
    assert res.returncode == 1
    assert res.stderr.strip() == f'srm fly dispersion: {bad}: binary file (NUL bytes), not a text thrust file'
    rocket_file = tmp_path / 'neg.yaml'
    from srm_stand.datafiles import load_yaml

    data = load_yaml('rockets', 'r127', package='srm_flight')
    data.pop('_path')
    data['dispersion']['wind_surface']['sigma'] = -2.0
    import yaml

    rocket_file.write_text(yaml.safe_dump(data))
    res = _srm(
        'dispersion',
        '--thrust',
        str(csv_source),
        '--elevation',
        '30',
        '--n',
        '5',
        '--rocket',
        str(rocket_file),
    )
    assert res.returncode == 1
    assert (
        res.stderr.strip()
        == f'srm fly dispersion: {rocket_file}: dispersion.wind_surface.sigma = -2 must be >= 0'
    )


def test_thrust_files_not_utf8_and_negative_time(tmp_path) -> None:
    from srm_flight.errors import ThrustDataError, ThrustDataWarning
    from srm_flight.thrust import load_thrust

    p = tmp_path / 'latin1.csv'
    p.write_bytes('Zeit [s];Schub [µN]\n'.encode('latin-1') + b'-0.05,0\n0,0\n0.1,1000\n0.4,1000\n0.5,0\n')
    with pytest.warns(
        ThrustDataWarning, match=r'latin1\.csv: not UTF-8 \(byte 0xb5 at offset 16\): read as Latin-1'
    ):
        c = load_thrust(p)
    # negative times (pre-trigger) are accepted: the curve is re-based at ignition
    assert c.t[0] == 0.0 and c.burnout_time == pytest.approx(0.4) and c.F[0] == 0.0
    eng = tmp_path / 'neg.eng'
    eng.write_text('; x\nM1 127 2900 0 21 60 X\n-0.1 100\n0.5 1000\n1.0 0\n')
    with pytest.raises(ThrustDataError, match=r'neg\.eng: RASP time -0\.1 s < 0'):
        load_thrust(eng)


@pytest.mark.skipif(not (BAGS / 'sprm01_288K_nominal').is_dir(), reason='shipped bags absent')
def test_dispersion_of_a_shipped_firing_reads_its_grain_temperature(rocket, spec) -> None:
    from srm_flight.dispersion_cli import firing_temperature

    T, src = firing_temperature(str(BAGS / 'sprm01_233K_violent'), None)
    assert T == 233.0 and src.endswith('/stand/firing')


def test_cli_compare_dispersion_side_by_side(csv_source, tmp_path) -> None:
    per = tmp_path / 'perturbed.csv'
    c = synthetic_thrust(F_mean=42000.0, rate=250.0, shift=(0.1, 0.5, -0.3))
    np.savetxt(per, np.column_stack([c.t, c.F]), delimiter=',', header='time_s,thrust_N', comments='')
    res = _srm(
        'compare',
        '--nominal',
        str(csv_source),
        '--perturbed',
        str(per),
        '--elevation',
        '30',
        '--dispersion',
        '--n',
        '6',
        '--seed',
        '2',
        '-o',
        str(tmp_path / 'cmp'),
        '--json',
    )
    assert res.returncode == 0, res.stderr
    rows = {r['quantity']: r for r in json.loads(res.stdout)['dispersion']}
    assert rows['range_m.mean']['perturbed'] < rows['range_m.mean']['nominal']  # 30 % less thrust for 0.4 s
    assert rows['range_m.sigma']['nominal'] > 0 and rows['fraction_unstable']['nominal'] == 0.0
    assert (tmp_path / 'cmp' / 'dispersion_summary.csv').stat().st_size > 100
    assert (tmp_path / 'cmp' / 'dispersion_compare_30deg.png').stat().st_size > 1000
