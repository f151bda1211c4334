"""``srm fly dispersion``, ``srm fly sensitivity`` and ``srm fly compare --dispersion``.

``srm fly dispersion --thrust SOURCE --elevation DEG [--n 1000] [--seed S] [--json] [-o DIR]``
    Monte Carlo around the measured firing (distributions: the rocket file's
    ``dispersion`` section). Prints (or ``--json``) the centre flight, the inputs, the
    impact range mean / sigma / 0.135 and 99.865 % quantiles, apogee, maximum incidence and
    its time, the safety interval along the firing plane at ``--confidence`` with its
    bootstrap uncertainty, the fractions unstable / not completed; writes
    ``DIR/dispersion_<el>deg.json``, ``impact_histogram_<el>deg.png`` (with the interval),
    ``trajectory_fan_<el>deg.png`` and ``incidence_fan_<el>deg.png``.
``srm fly sensitivity --thrust SOURCE --elevation 45,20 [--perturbed SOURCE] [--docs FILE]``
    One-at-a-time table: each input at its centre -/+ 1 sigma, the change of range and
    apogee (and max incidence) from the centre flight; with ``--perturbed``, the file's
    misalignment on/off for both firings and their range difference. ``--docs`` rewrites
    the block between ``<!-- sensitivity:begin -->`` and ``<!-- sensitivity:end -->``.

Exit status: 0 ok; 1 bad input (one line on stderr); 2 usage; 3 the dispersion ran but
some flights were unstable or did not complete (the statistics are over the others; the
fractions say how many).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from srm_flight import plotting
from srm_flight.dispersion import (
    _UNITS,
    FAN_GRID,
    INPUTS,
    MAX_SAMPLES,
    Dispersion,
    DispersionSpec,
    TemperatureScaling,
    centre_inputs,
    describe_spec,
    estimate_noise,
    load_spec,
    run_dispersion,
)
from srm_flight.errors import FlightError
from srm_flight.rocket import Rocket, load_rocket
from srm_flight.thrust import ThrustCurve, ThrustTable, load_thrust
from srm_flight.trajectory import MISALIGNMENT_CONVENTION, FlightResult, simulate

__all__ = ['dispersion_main', 'firing_temperature', 'sensitivity_main', 'sensitivity_table']

EXIT_INCOMPLETE = 3


def _finite(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite(x) for x in v]
    if isinstance(v, (np.floating,)):
        return _finite(float(v))
    if isinstance(v, (np.integer,)):
        return int(v)
    return v


def firing_temperature(source: str, override: float | None) -> tuple[float | None, str]:
    """Grain temperature of the measured firing, K, and where it came from."""
    if override is not None:
        return float(override), '--grain-temperature'
    path = Path(source)
    if path.is_dir():
        try:
            from srm_stand.bag_io import read_firing_info

            info = read_firing_info(path)
        except Exception:  # a bag without a readable /stand/firing: fall back below
            info = None
        if info is not None and math.isfinite(info.grain_temperature):
            return float(info.grain_temperature), f'{source} /stand/firing'
    return None, 'not in the source: the propellant T_ref assumed (give --grain-temperature)'


def _centre_flight(rocket: Rocket, curve: ThrustCurve, spec: DispersionSpec, el: float) -> FlightResult:
    inp = centre_inputs(rocket, spec, elevation_deg=el)
    return simulate(rocket, curve, elevation_deg=el, inputs=inp, wind_profile=spec.wind_profile)


def _figures(out: Path, el: float, d: Dispersion, s: dict[str, Any], centre: FlightResult) -> list[Path]:
    plt = plotting.pyplot()

    tag = f'{el:g}deg'
    files = []
    o = d.outcome
    ok = o.completed & ~d.unstable
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.hist(o.range[ok] / 1e3, bins=max(10, int(math.sqrt(ok.sum()))), color='0.6')
    si = s.get('safety_interval')
    if si:
        for key in ('low', 'high'):
            ax.axvline(si[key] / 1e3, color='r')
            ax.axvspan(si[f'{key}_ci'][0] / 1e3, si[f'{key}_ci'][1] / 1e3, color='r', alpha=0.15)
        ax.set_title(
            f'impact range, theta0 = {el:g} deg: {100 * si["confidence"]:.2f} % interval '
            f'[{si["low"] / 1e3:.2f}, {si["high"] / 1e3:.2f}] km (n = {d.n})'
        )
    ax.axvline(centre.summary.range / 1e3, color='k', ls='--', label='centre flight')
    plotting.finish_axes(ax, xlabel='range X [km]', ylabel='flights', grid=False)
    files.append(plotting.save_figure(fig, out / f'impact_histogram_{tag}.png'))
    if d.fan_x is not None:
        fig, ax = plt.subplots(figsize=(8, 4.5))
        for i in range(len(d.fan_x)):
            ax.plot(d.fan_x[i] / 1e3, d.fan_y[i] / 1e3, color='C0', alpha=0.15, lw=0.7)
        ax.plot(centre.x / 1e3, centre.y / 1e3, 'k', lw=1.5, label='centre flight')
        title = f'trajectory fan ({len(d.fan_x)} of {d.n} flights), theta0 = {el:g} deg'
        plotting.finish_axes(ax, xlabel='x [km]', ylabel='y [km]', title=title)
        files.append(plotting.save_figure(fig, out / f'trajectory_fan_{tag}.png'))
        fig, ax = plt.subplots(figsize=(8, 4.5))
        sel = FAN_GRID <= 5.0
        for i in range(len(d.fan_alpha)):
            ax.plot(FAN_GRID[sel], np.degrees(d.fan_alpha[i][sel]), color='C1', alpha=0.15, lw=0.7)
        csel = centre.t <= 5.0
        ax.plot(centre.t[csel], np.degrees(centre.alpha[csel]), 'k', lw=1.5, label='centre flight')
        title = f'incidence fan, theta0 = {el:g} deg'
        plotting.finish_axes(ax, xlabel='t [s]', ylabel='alpha [deg]', title=title)
        files.append(plotting.save_figure(fig, out / f'incidence_fan_{tag}.png'))
    return files



def run_case(
    rocket: Rocket,
    curve: ThrustCurve,
    source: str,
    *,
    el: float,
    n: int,
    seed: int | None,
    T_override: float | None,
    confidence: float,
    bootstrap: int,
    workers: int | None,
    n_fan: int,
    spec: DispersionSpec,
) -> tuple[Dispersion, dict[str, Any], FlightResult, str]:
    """One dispersion at one elevation: (dispersion, statistics, centre flight, T_i origin)."""
    T_meas, T_from = firing_temperature(source, T_override)
    d = run_dispersion(
        rocket,
        curve,
        elevation_deg=el,
        n=n,
        seed=seed,
        spec=spec,
        T_meas=T_meas,
        workers=workers,
        n_fan=n_fan,
    )
    s = d.summary(confidence=confidence, bootstrap=bootstrap)
    centre = _centre_flight(rocket, curve, spec, el)
    return d, s, centre, T_from


def _print_case(
    source: str, el: float, d: Dispersion, s: dict[str, Any], *, centre: FlightResult, T_from: str
) -> None:
    c = centre.summary
    print(f'thrust {source}   elevation {el:g} deg   n {d.n}   seed {d.seed}   ({d.elapsed:.1f} s)')
    print(f'  measured firing grain temperature {d.T_meas:g} K ({T_from})')
    print(
        f'  centre flight: range {c.range:.1f} m, apogee {c.apogee:.1f} m, max |alpha| '
        f'{math.degrees(c.max_alpha):.3f} deg, misalignment {1e3 * c.misalignment_angle:+.3f} mrad / '
        f'{1e3 * c.misalignment_offset:+.3f} mm'
    )
    print('  inputs (centre, 1 sigma):')
    for row in describe_spec(d.spec, measured_noise=d.measured_noise):
        if row['sigma'] > 0:
            print(
                f'    {row["input"]:<20} {row["dist"]:<12} {row["mean"]!s:<9} '
                f'{row["sigma"]:.4g} {row["unit"]}'
            )
    if 'range_m' not in s:
        print('  fewer than 2 completed stable flights: no statistics')
        return
    for key, label, unit in (
        ('range_m', 'range X', 'm'),
        ('apogee_m', 'apogee', 'm'),
        ('max_alpha_deg', 'max |alpha|', 'deg'),
        ('max_alpha_time_s', 'time of max |alpha|', 's'),
    ):
        r = s[key]
        print(
            f'  {label:<20} mean {r["mean"]:.5g} {unit}, sigma {r["sigma"]:.4g}, '
            f'0.135 % {r["q00135"]:.5g}, median {r["median"]:.5g}, 99.865 % {r["q99865"]:.5g}'
        )
    si = s['safety_interval']
    print(
        f'  safety interval ({100 * si["confidence"]:.2f} % of impacts along the firing plane): '
        f'[{si["low"]:.0f}, {si["high"]:.0f}] m, width {si["width"]:.0f} m '
        f'(bootstrap se {si["low_se"]:.0f} / {si["high_se"]:.0f} m; 95 % ci of the limits '
        f'[{si["low_ci"][0]:.0f}, {si["low_ci"][1]:.0f}] / '
        f'[{si["high_ci"][0]:.0f}, {si["high_ci"][1]:.0f}] m)'
    )
    if si['n_tail'] < 5:
        print(
            f'  note: only ~{si["n_tail"]:.1f} flights expected beyond each limit: the limits are '
            f'close to the extremes; more samples (--n) tighten them'
        )
    print(
        f'  unstable (|alpha| > {d.spec.unstable_alpha_deg:g} deg): {100 * s["fraction_unstable"]:.2f} %   '
        f'not completed: {100 * s["fraction_not_completed"]:.2f} % {s["not_completed_reasons"] or ""}'
    )


def dispersion_main(argv: Sequence[str] | None = None) -> int:
    """``srm fly dispersion``: Monte Carlo dispersion and safety interval."""
    parser = argparse.ArgumentParser(prog='srm fly dispersion', description=dispersion_main.__doc__)
    parser.add_argument('--thrust', required=True, help='bag directory, .csv or .eng (the measured firing)')
    parser.add_argument('--elevation', required=True, help='elevation(s), deg, comma-separated')
    parser.add_argument('--n', type=int, default=1000, help=f'samples (1..{MAX_SAMPLES}, default 1000)')
    parser.add_argument('--seed', type=int, default=0, help='random seed (default 0)')
    parser.add_argument('--rocket', default='r127')
    parser.add_argument(
        '--motor', default=None, help="motor file for thrust from pressure (default: the bag's)"
    )
    parser.add_argument('--grain-temperature', type=float, default=None, help='T_i of the measured firing, K')
    parser.add_argument(
        '--confidence', type=float, default=0.9973, help='safety interval confidence (0.9973)'
    )
    parser.add_argument('--bootstrap', type=int, default=1000, help='bootstrap resamples (default 1000)')
    parser.add_argument('--workers', type=int, default=None, help='processes (default 2 for n >= 400)')
    parser.add_argument('--fan', type=int, default=200, help='flights drawn in the fans (default 200)')
    parser.add_argument('-o', '--output', type=Path, default=None, help='directory for JSON and figures')
    parser.add_argument('--json', action='store_true', help='print the JSON document on stdout')
    ns = parser.parse_args(argv)
    els = plotting.parse_elevations(ns.elevation, parser)
    if not 1 <= ns.n <= MAX_SAMPLES:
        print(f'srm fly dispersion: --n {ns.n} outside [1, {MAX_SAMPLES}]', file=sys.stderr)
        return 1
    if not 0.0 < ns.confidence < 1.0:
        print(f'srm fly dispersion: --confidence {ns.confidence} outside (0, 1)', file=sys.stderr)
        return 1
    if not 10 <= ns.bootstrap <= 100000:
        print(f'srm fly dispersion: --bootstrap {ns.bootstrap} outside [10, 100000]', file=sys.stderr)
        return 1
    if ns.workers is not None and not 1 <= ns.workers <= 64:
        print(f'srm fly dispersion: --workers {ns.workers} outside [1, 64]', file=sys.stderr)
        return 1
    docs = []
    incomplete = False
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        try:
            rocket = plotting.rocket_for(els, ns.rocket)
            spec = load_spec(rocket)
            curve = load_thrust(ns.thrust, motor=ns.motor)
            if ns.output is not None:
                ns.output.mkdir(parents=True, exist_ok=True)
            for el in els:
                d, s, centre, T_from = run_case(
                    rocket,
                    curve,
                    ns.thrust,
                    el=el,
                    n=ns.n,
                    seed=ns.seed,
                    T_override=ns.grain_temperature,
                    confidence=ns.confidence,
                    bootstrap=ns.bootstrap,
                    workers=ns.workers,
                    n_fan=ns.fan if ns.output is not None else 0,
                    spec=spec,
                )
                incomplete |= s['fraction_unstable'] > 0 or s['fraction_not_completed'] > 0
                doc = {
                    'thrust_source': ns.thrust,
                    'rocket': ns.rocket,
                    'elevation_deg': el,
                    'grain_temperature_source': T_from,
                    'misalignment_sign_convention': MISALIGNMENT_CONVENTION,
                    'inputs': describe_spec(spec, measured_noise=d.measured_noise),
                    'centre': centre.summary.contract(),
                    'dispersion': s,
                }
                if ns.output is not None:
                    files = _figures(ns.output, el, d, s, centre)
                    path = ns.output / f'dispersion_{el:g}deg.json'
                    doc['files'] = [str(p) for p in [path, *files]]
                    path.write_text(json.dumps(_finite(doc), indent=1) + '\n')
                docs.append(doc)
                if not ns.json:
                    _print_case(ns.thrust, el, d, s, centre=centre, T_from=T_from)
                    if ns.output is not None:
                        print(f'  written: {", ".join(doc["files"])}')
        except FlightError as exc:
            plotting.report_warnings(caught, 'srm fly dispersion')
            print(f'srm fly dispersion: {exc}', file=sys.stderr)
            return 1
    plotting.report_warnings(caught, 'srm fly dispersion')
    if ns.json:
        json.dump(_finite(docs[0] if len(docs) == 1 else {'cases': docs}), sys.stdout)
        sys.stdout.write('\n')
    if incomplete:
        print(
            'srm fly dispersion: some flights were unstable or did not complete: statistics are over '
            'the others (see the fractions)',
            file=sys.stderr,
        )
        return EXIT_INCOMPLETE
    return 0


# -- compare --dispersion ------------------------------------------------------------------------
def compare_dispersion(
    nominal: str,
    perturbed: str,
    elevations: list[float],
    *,
    rocket_name: str,
    n: int,
    seed: int,
    out: Path,
    confidence: float = 0.9973,
) -> list[dict[str, Any]]:
    """Dispersion of the nominal and the perturbed firing with the same draws (same seed)."""
    plt = plotting.pyplot()

    rocket = load_rocket(rocket_name)
    spec = load_spec(rocket)
    curves = {'nominal': (nominal, load_thrust(nominal)), 'perturbed': (perturbed, load_thrust(perturbed))}
    rows: list[dict[str, Any]] = []
    for el in elevations:
        stats = {}
        fig, ax = plt.subplots(figsize=(7, 4))
        for case, (src, curve) in curves.items():
            d, s, centre, _ = run_case(
                rocket,
                curve,
                src,
                el=el,
                n=n,
                seed=seed,
                T_override=None,
                confidence=confidence,
                bootstrap=1000,
                workers=None,
                n_fan=0,
                spec=spec,
            )
            stats[case] = (s, centre)
            ok = d.outcome.completed & ~d.unstable
            ax.hist(d.outcome.range[ok] / 1e3, bins=40, alpha=0.5, label=case)
            if 'safety_interval' in s:
                for key in ('low', 'high'):
                    ax.axvline(s['safety_interval'][key] / 1e3, color='C0' if case == 'nominal' else 'C1')
        title = f'impact dispersion, nominal vs perturbed thrust, theta0 = {el:g} deg (n = {n})'
        plotting.finish_axes(ax, xlabel='range X [km]', ylabel='flights', title=title, grid=False)
        plotting.save_figure(fig, out / f'dispersion_compare_{el:g}deg.png')
        for key, label in (
            ('range_m.mean', 'range mean [m]'),
            ('range_m.sigma', 'range sigma [m]'),
            ('safety_interval.low', 'safety interval low [m]'),
            ('safety_interval.high', 'safety interval high [m]'),
            ('apogee_m.mean', 'apogee mean [m]'),
            ('max_alpha_deg.q99865', 'max |alpha| 99.865 % [deg]'),
            ('fraction_unstable', 'fraction unstable'),
        ):
            vals = []
            for case in ('nominal', 'perturbed'):
                node: Any = stats[case][0]
                for part in key.split('.'):
                    node = node.get(part, math.nan) if isinstance(node, dict) else math.nan
                vals.append(float(node))
            rows.append(
                {
                    'elevation_deg': el,
                    'quantity': key,
                    'label': label,
                    'nominal': vals[0],
                    'perturbed': vals[1],
                    'difference': vals[1] - vals[0],
                }
            )
    return rows


# -- one-at-a-time sensitivities -----------------------------------------------------------------
def _oat_flights(
    rocket: Rocket, curve: ThrustCurve, spec: DispersionSpec, el: float, *, T_meas: float, seed: int
) -> dict[str, tuple[FlightResult, FlightResult]]:
    """For each input with a spread: the flights at centre - 1 sigma and + 1 sigma."""
    out: dict[str, tuple[FlightResult, FlightResult]] = {}
    noise0 = estimate_noise(curve)
    base = centre_inputs(rocket, spec, elevation_deg=el)
    rng = np.random.default_rng(seed)
    modes = len(spec.wind_profile.gust_wavelengths)
    gust_amp = spec.gust_sigma * math.sqrt(2.0 / modes) * rng.standard_normal(modes)
    gust_phase = rng.uniform(0.0, 2 * math.pi, modes)
    noise = rng.standard_normal(len(curve.F))
    for name in INPUTS:
        sd = spec.std(name, measured_noise=noise0)
        if sd == 0.0:
            continue
        pair = []
        for sign in (-1.0, 1.0):
            inp = base.take(np.array([0]))
            F = np.asarray(curve.F, float).copy()
            burn = curve.burnout_time
            scale = 1.0
            if name == 'misalignment_angle':
                inp.delta = inp.delta + sign * sd
            elif name == 'misalignment_offset':
                inp.e = inp.e + sign * sd
            elif name == 'structure_mass':
                inp.m_s = inp.m_s + sign * sd
                inp.I_s = rocket.I_s * inp.m_s / rocket.m_s
            elif name == 'drag_factor':
                inp.drag_factor = inp.drag_factor + sign * sd
            elif name == 'elevation_deg':
                inp.elevation = inp.elevation + math.radians(sign * sd)
            elif name == 'tipoff':
                inp.tipoff = inp.tipoff + sign * sd
            elif name == 'wind_surface':
                inp.wind = inp.wind + sign * sd
            elif name == 'gust':
                inp.gust_amp = sign * gust_amp[None, :]
                inp.gust_phase = gust_phase[None, :]
            elif name == 'grain_temperature':
                ts = TemperatureScaling(rocket.motor, T_meas)
                k, s = ts.factors(np.array([T_meas + sign * sd]))
                F = ts.thrust_rows(F, k)[0]
                scale = float(s[0])
            elif name == 'thrust_calibration':
                F = F * (1.0 + sign * sd)
            elif name == 'thrust_noise':
                F = np.where(F > 0, np.maximum(F + sign * sd * noise, 0.0), 0.0)
            inp.time_scale = np.array([scale])
            table = ThrustTable(curve.t, F, curve.mdot)
            table.cutoff = burn / scale
            # the sample flies the row at tau = t * scale (knots unscaled, cutoff in flight time)
            r = _simulate_inputs(rocket, table, inp, el, spec)
            pair.append(r)
        out[name] = (pair[0], pair[1])
    return out


def _simulate_inputs(
    rocket: Rocket, table: ThrustTable, inp: Any, el: float, spec: DispersionSpec
) -> FlightResult:
    from srm_flight.trajectory import Flight

    f = Flight(rocket, table, elevation_deg=el, inputs=inp, wind_profile=spec.wind_profile, probe=False)
    f.advance(table.cutoff)
    return f.finish(t_burnout=table.cutoff)


def sensitivity_table(
    rocket: Rocket, curve: ThrustCurve, source: str, elevations: list[float], *, seed: int = 0
) -> tuple[list[dict[str, Any]], dict[float, FlightResult]]:
    """Rows (elevation, input, sigma, d_range -/+, d_apogee -/+, d_max_alpha -/+) and centres."""
    spec = load_spec(rocket)
    T_meas, _ = firing_temperature(source, None)
    if T_meas is None:
        from srm_flight.thrust import nozzle_from_motor

        T_meas = float(nozzle_from_motor(rocket.motor).propellant.T_ref)
    rows = []
    centres = {}
    noise0 = estimate_noise(curve)
    for el in elevations:
        centre = _centre_flight(rocket, curve, spec, el)
        centres[el] = centre
        c = centre.summary
        for name, (lo, hi) in _oat_flights(rocket, curve, spec, el, T_meas=T_meas, seed=seed).items():
            rows.append(
                {
                    'elevation_deg': el,
                    'input': name,
                    'sigma': spec.std(name, measured_noise=noise0),
                    'unit': _UNITS[name],
                    'd_range_minus': lo.summary.range - c.range,
                    'd_range_plus': hi.summary.range - c.range,
                    'd_apogee_minus': lo.summary.apogee - c.apogee,
                    'd_apogee_plus': hi.summary.apogee - c.apogee,
                    'd_max_alpha_minus_deg': math.degrees(lo.summary.max_alpha - c.max_alpha),
                    'd_max_alpha_plus_deg': math.degrees(hi.summary.max_alpha - c.max_alpha),
                }
            )
    return rows, centres


def _misalignment_rows(
    rocket: Rocket, sources: list[tuple[str, ThrustCurve]], elevations: list[float]
) -> list[dict[str, Any]]:
    import dataclasses

    rows = []
    none = dataclasses.replace(rocket, delta=0.0, e=0.0)
    for el in elevations:
        for src, curve in sources:
            with warnings.catch_warnings():
                warnings.simplefilter('ignore')
                a = simulate(rocket, curve, elevation_deg=el).summary
                b = simulate(none, curve, elevation_deg=el).summary
            rows.append(
                {
                    'elevation_deg': el,
                    'source': src,
                    'range_file': a.range,
                    'range_none': b.range,
                    'max_alpha_file_deg': math.degrees(a.max_alpha),
                    'max_alpha_none_deg': math.degrees(b.max_alpha),
                    'critical_period_s': a.critical_period,
                    'pitch_period_s': a.pitch_period,
                    'burn_after_exit_s': a.burnout_time - a.rail_exit_time,
                }
            )
    return rows


def _markdown(
    rocket: Rocket,
    source: str,
    rows: list[dict[str, Any]],
    centres: dict[float, FlightResult],
    mis: list[dict[str, Any]],
    *,
    cmd: str,
) -> str:
    lines = [
        f'Generated by `{cmd}` (rocket {Path(rocket.source).name}, illustrative data; '
        f'centre flight: every input at the centre of its distribution, i.e. misalignment '
        f'0, no wind; each input moved alone by -/+ 1 sigma).',
        '',
    ]
    for el, c in centres.items():
        s = c.summary
        lines.append(
            f'theta_0 = {el:g} deg, {source}: centre range {s.range:.0f} m, apogee {s.apogee:.0f} m, '
            f'max |alpha| {math.degrees(s.max_alpha):.2f} deg.'
        )
    lines += [
        '',
        '| theta_0 | input | 1 sigma | d range -1s / +1s [m] | d apogee -1s / +1s [m] '
        '| d max alpha -1s / +1s [deg] |',
        '|---|---|---|---|---|---|',
    ]
    for r in rows:
        lines.append(
            f'| {r["elevation_deg"]:g} | {r["input"]} | {r["sigma"]:.4g} {r["unit"]} | '
            f'{r["d_range_minus"]:+.0f} / {r["d_range_plus"]:+.0f} | '
            f'{r["d_apogee_minus"]:+.0f} / {r["d_apogee_plus"]:+.0f} | '
            f'{r["d_max_alpha_minus_deg"]:+.2f} / {r["d_max_alpha_plus_deg"]:+.2f} |'
        )
    if mis:
        lines += [
            '',
            f"The rocket file's fixed misalignment (+{1e3 * rocket.delta:g} mrad, +{1e3 * rocket.e:g} mm, "
            'nose-down; what `srm fly` flies) against none:',
            '',
            '| theta_0 | thrust | range with / without [m] | max alpha with / without [deg] | '
            'critical period [s] | pitch period [s] | burn after rail exit [s] |',
            '|---|---|---|---|---|---|---|',
        ]
        for r in mis:
            lines.append(
                f'| {r["elevation_deg"]:g} | {Path(r["source"]).name} | '
                f'{r["range_file"]:.0f} / {r["range_none"]:.0f} | '
                f'{r["max_alpha_file_deg"]:.2f} / {r["max_alpha_none_deg"]:.2f} | '
                f'{r["critical_period_s"]:.3f} | '
                f'{r["pitch_period_s"]:.3f} | {r["burn_after_exit_s"]:.3f} |'
            )
        by = {}
        for r in mis:
            by.setdefault(r['elevation_deg'], []).append(r)
        lines.append('')
        for el, rs in by.items():
            if len(rs) == 2:
                a, b = rs
                lines.append(
                    f'theta_0 = {el:g} deg: {Path(b["source"]).name} minus {Path(a["source"]).name}: '
                    f"{b['range_file'] - a['range_file']:+.0f} m with the file's misalignment, "
                    f'{b["range_none"] - a["range_none"]:+.0f} m without.'
                )
    return '\n'.join(lines) + '\n'


BEGIN, END = '<!-- sensitivity:begin -->', '<!-- sensitivity:end -->'


def sensitivity_main(argv: Sequence[str] | None = None) -> int:
    """``srm fly sensitivity``: one-at-a-time sensitivity table (and misalignment on/off)."""
    parser = argparse.ArgumentParser(prog='srm fly sensitivity', description=sensitivity_main.__doc__)
    parser.add_argument('--thrust', required=True, help='the measured firing (bag dir, .csv, .eng)')
    parser.add_argument('--perturbed', default=None, help='a second firing for the misalignment on/off table')
    parser.add_argument('--elevation', default='45,20', help='comma-separated elevations, deg (45,20)')
    parser.add_argument('--rocket', default='r127')
    parser.add_argument('--seed', type=int, default=0, help='seed of the gust and noise realisations')
    parser.add_argument('--docs', type=Path, default=None, help=f'rewrite the {BEGIN} block of this file')
    parser.add_argument('--json', action='store_true')
    ns = parser.parse_args(argv)
    els = plotting.parse_elevations(ns.elevation, parser)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        try:
            rocket = plotting.rocket_for(els, ns.rocket)
            curve = load_thrust(ns.thrust)
            rows, centres = sensitivity_table(rocket, curve, ns.thrust, els, seed=ns.seed)
            sources = [(ns.thrust, curve)]
            if ns.perturbed:
                sources.append((ns.perturbed, load_thrust(ns.perturbed)))
            mis = _misalignment_rows(rocket, sources, els)
        except FlightError as exc:
            plotting.report_warnings(caught, 'srm fly sensitivity')
            print(f'srm fly sensitivity: {exc}', file=sys.stderr)
            return 1
    plotting.report_warnings(caught, 'srm fly sensitivity')
    cmd = 'srm fly sensitivity ' + ' '.join(a for a in (argv if argv is not None else sys.argv[2:]))
    md = _markdown(rocket, ns.thrust, rows, centres, mis, cmd=cmd.strip())
    if ns.docs is not None:
        try:
            text = ns.docs.read_text(encoding='utf-8')
        except OSError as exc:
            print(f'srm fly sensitivity: {ns.docs}: {exc.strerror}', file=sys.stderr)
            return 1
        if BEGIN not in text or END not in text:
            print(f'srm fly sensitivity: {ns.docs}: no {BEGIN} ... {END} block to rewrite', file=sys.stderr)
            return 1
        head, rest = text.split(BEGIN, 1)
        _, tail = rest.split(END, 1)
        ns.docs.write_text(head + BEGIN + '\n' + md + END + tail, encoding='utf-8')
    if ns.json:
        json.dump(_finite({'rows': rows, 'misalignment': mis}), sys.stdout)
        sys.stdout.write('\n')
    else:
        sys.stdout.write(md)
    return 0
