"""``srm fly``: pitch-plane trajectory of the rocket from a thrust source, offline.

``srm fly --thrust SOURCE --elevation DEG [--rocket FILE] [--json]``
    One flight. JSON: ``summary`` (range_m, apogee_m, burnout_speed_mps, max_alpha_deg,
    flight_time_s, rail_exit_speed_mps, plus extra keys) and ``trajectory`` (arrays t, x, y,
    v, alpha, omega, phi, theta, at most 2000 points; SI, angles rad).
``srm fly compare --nominal SOURCE --perturbed SOURCE --elevation 45,20 [-o DIR]``
    Nominal vs perturbed firing at each elevation: table of differences (stdout and
    ``DIR/summary.csv``), trajectories (``DIR/trajectory_<case>_<el>deg.csv``) and the
    figures behind the paper's Figs. 23-26 (``DIR/fig23_v_x_y_<el>deg.png``,
    ``fig24_alpha_omega_<el>deg.png``, ``fig25_phi_theta_<el>deg.png``, ``fig26_range.png``).

SOURCE is a canonical bag directory, a ``.csv`` (time s, thrust N) or a RASP ``.eng`` file.
Exit status: 0 ok, 1 bad input (one-line message on stderr; a damaged bag names the damaged
span and points at ``srm verify`` / ``srm record --recover``), 2 usage error, 3 flown with
``--skip-damaged`` but INCOMPLETE: damaged data inside the burn was bridged linearly, so
the range is an estimate (the summary states the bridged time and impulse).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from srm_flight.errors import FlightError
from srm_flight.plotting import (
    finish_axes,
    parse_elevations,
    pyplot,
    report_warnings,
    rocket_for,
    save_figure,
)
from srm_flight.rocket import load_rocket
from srm_flight.thrust import ThrustCurve, ThrustDamage, load_thrust
from srm_flight.trajectory import MISALIGNMENT_CONVENTION, FlightResult, check_elevation, simulate

__all__ = [
    'SUMMARY_KEYS', 'TRAJECTORY_KEYS', 'compare_main', 'damage_json', 'damage_lines', 'fly', 'fly_curve',
    'main',
]

SUMMARY_KEYS = (
    'range_m',
    'apogee_m',
    'burnout_speed_mps',
    'max_alpha_deg',
    'flight_time_s',
    'rail_exit_speed_mps',
)
TRAJECTORY_KEYS = ('t', 'x', 'y', 'v', 'alpha', 'omega', 'phi', 'theta')


def _finite(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def fly(thrust: str, elevation_deg: float, rocket: str = 'r127', *, motor: str | None = None,
        damaged: list[Any] | None = None) -> FlightResult:
    """Load the rocket and the thrust source, and fly (see :func:`srm_flight.trajectory.simulate`).

    ``damaged``: as in :func:`srm_flight.thrust.load_thrust` (a list: ``--skip-damaged``).
    """
    return fly_curve(thrust, elevation_deg, rocket, motor=motor, damaged=damaged)[0]


def fly_curve(thrust: str, elevation_deg: float, rocket: str = 'r127', *, motor: str | None = None,
              damaged: list[Any] | None = None, skip_hint: bool = False) -> tuple[FlightResult, ThrustCurve]:
    """:func:`fly`, also returning the thrust curve flown (its ``damage`` with ``damaged``;
    ``skip_hint``: see :func:`srm_flight.thrust.load_thrust`)."""
    check_elevation(elevation_deg)
    r = load_rocket(rocket)
    curve = load_thrust(thrust, motor=motor, damaged=damaged, skip_hint=skip_hint)
    return simulate(r, curve, elevation_deg=elevation_deg), curve


def damage_lines(result: FlightResult, dmg: ThrustDamage | None) -> list[str]:
    """What ``--skip-damaged`` skipped, for the text output (empty when nothing was damaged)."""
    if dmg is None or not dmg.spans:
        return []
    if dmg.in_burn:
        total = result.summary.contract().get('total_impulse_Ns', math.nan)
        share = f' of {total:.4g} N s ({100 * dmg.bridged_impulse / total:.1f} %)' if total else ''
        head = (f'  INCOMPLETE: damaged thrust data inside the burn, bridged linearly over '
                f'{dmg.bridged_s:.3f} s: {dmg.bridged_impulse:.4g} N s{share} interpolated (or the record '
                'cut while burning); the range is an estimate')
    else:
        head = '  damaged data outside the burn skipped (a gap carrying no thrust): the flight is unaffected'
    return [head] + [f'    DAMAGED, skipped: {s}' for s in dmg.spans]


def damage_json(dmg: ThrustDamage | None) -> dict[str, Any] | None:
    """``--skip-damaged`` part of the JSON document (None without the option)."""
    if dmg is None:
        return None
    return {'complete': not dmg.in_burn, 'spans': list(dmg.spans), 'bridged_s': dmg.bridged_s,
            'bridged_impulse_Ns': dmg.bridged_impulse}



def result_json(result: FlightResult, *, thrust: str, rocket: str, max_points: int = 2000) -> dict[str, Any]:
    """The JSON document of one flight (contract of ``srm fly --json``)."""
    dec = result.decimated(max_points)
    return {
        'elevation_deg': math.degrees(result.elevation),
        'thrust_source': thrust,
        'rocket': rocket,
        'summary': {k: _finite(v) for k, v in result.summary.contract().items()},
        'events_s': result.events,
        'trajectory': {k: dec[k].tolist() for k in TRAJECTORY_KEYS},
    }


def main(argv: Sequence[str] | None = None) -> int:
    """``srm fly ...`` (or ``srm fly compare ...``); returns the exit status."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args and args[0] == 'compare':
        return compare_main(args[1:])
    if args and args[0] in ('dispersion', 'sensitivity'):
        from srm_flight import dispersion_cli

        sub = dispersion_cli.dispersion_main if args[0] == 'dispersion' else dispersion_cli.sensitivity_main
        return sub(args[1:])
    parser = argparse.ArgumentParser(
        prog='srm fly',
        description='Pitch-plane trajectory from a thrust source (bag dir, .csv, .eng). '
        "'srm fly compare --help' for nominal vs perturbed, 'srm fly dispersion --help' for the "
        "Monte Carlo dispersion and safety interval, 'srm fly sensitivity --help' for the "
        'one-at-a-time sensitivities.',
    )
    parser.add_argument('--thrust', required=True, help='bag directory, .csv (time s, thrust N) or .eng')
    parser.add_argument('--elevation', required=True, type=float, help='launch elevation, deg, in (0, 90)')
    parser.add_argument('--rocket', default='r127', help='rocket data file or shipped name (default r127)')
    parser.add_argument(
        '--motor', default=None, help="motor file for thrust from pressure (default: the bag's)"
    )
    parser.add_argument('--json', action='store_true', help='print the JSON document on stdout')
    parser.add_argument('--max-points', type=int, default=2000, help='trajectory points in JSON (<= 2000)')
    parser.add_argument('--skip-damaged', action='store_true',
                        help='fly around damaged chunks of a bag: each is a gap bridged linearly and listed; '
                        'exit 3 (INCOMPLETE) when one falls inside the burn')
    ns = parser.parse_args(args)
    if not 2 <= ns.max_points <= 2000:
        parser.error('--max-points must be in [2, 2000]')
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        try:
            result, curve = fly_curve(ns.thrust, ns.elevation, ns.rocket, motor=ns.motor,
                                      damaged=[] if ns.skip_damaged else None, skip_hint=True)
        except FlightError as exc:
            report_warnings(caught, 'srm fly')
            print(f'srm fly: {exc}', file=sys.stderr)
            return 1
    report_warnings(caught, 'srm fly')
    dmg = damage_json(curve.damage)
    status = 3 if dmg is not None and not dmg['complete'] else 0
    if ns.json:
        doc = result_json(result, thrust=ns.thrust, rocket=ns.rocket, max_points=ns.max_points)
        if dmg is not None:
            doc['damaged'] = dmg
        json.dump(doc, sys.stdout)
        sys.stdout.write('\n')
        return status
    s = result.summary.contract()
    print(f'thrust {ns.thrust}   elevation {ns.elevation:g} deg   rocket {ns.rocket}')
    sm = result.summary
    print(
        f'  misalignment: delta {1e3 * sm.misalignment_angle:+.3f} mrad, '
        f'e {1e3 * sm.misalignment_offset:+.3f} mm '
        f'(rocket file; {MISALIGNMENT_CONVENTION})'
    )
    if math.isfinite(sm.critical_period):
        verdict = 'exceeds' if s['burn_exceeds_critical_period'] else 'does NOT exceed'
        print(
            f'  initial critical period {sm.critical_period:.3f} s after rail exit (incidence response to a '
            f'unit tip-off decayed to 1/e), pitch period {sm.pitch_period:.3f} s: the burn after rail exit '
            f'({sm.burnout_time - sm.rail_exit_time:.3f} s) {verdict} it'
        )
    for k, v in s.items():
        if k == 'misalignment_sign_convention':
            continue
        print(f'  {k:<30} {v:.6g}' if isinstance(v, float) else f'  {k:<30} {v}')
    for line in damage_lines(result, curve.damage):
        print(line)
    return status


_COMPARE_ROWS = (
    ('range_m', 'range X', 'm'),
    ('apogee_m', 'apogee', 'm'),
    ('burnout_speed_mps', 'burnout speed', 'm/s'),
    ('burnout_time_s', 'burnout time', 's'),
    ('max_alpha_deg', 'max |alpha|', 'deg'),
    ('flight_time_s', 'time of flight', 's'),
    ('rail_exit_speed_mps', 'rail-exit speed', 'm/s'),
    ('impact_speed_mps', 'impact speed', 'm/s'),
    ('total_impulse_Ns', 'total impulse', 'N s'),
)


def _write_traj(path: Path, r: FlightResult) -> None:
    cols = ('t', 'v', 'x', 'y', 'alpha', 'omega', 'phi', 'theta', 'm', 'mach', 'thrust')
    data = np.column_stack([getattr(r, c) for c in cols])
    header = 't_s,v_mps,x_m,y_m,alpha_rad,omega_radps,phi_rad,theta_rad,m_kg,mach,thrust_N'
    np.savetxt(path, data, delimiter=',', header=header, comments='', fmt='%.9g')


def _stack(fig: Any, axes: Any, path: Path, title: str) -> Path:
    """Finish a column of time plots sharing t (legend and title on top) and save it."""
    for ax in axes:
        finish_axes(ax, legend=False)
    finish_axes(axes[0], title=title, grid=False)
    finish_axes(axes[-1], xlabel='t [s]', grid=False, legend=False)
    return save_figure(fig, path)


def _figures(out: Path, el: float, nom: FlightResult, per: FlightResult) -> list[Path]:
    plt = pyplot()
    tag = f'{el:g}deg'
    files = []
    t_pow = 1.5 * max(nom.summary.burnout_time, per.summary.burnout_time) + 0.5
    fig, axes = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    for ax, key, label in zip(axes, ('v', 'x', 'y'), ('v [m/s]', 'x [m]', 'y [m]'), strict=True):
        for r, name, style in ((nom, 'nominal', '-'), (per, 'perturbed', '--')):
            sel = r.t <= t_pow
            ax.plot(r.t[sel], getattr(r, key)[sel], style, label=name)
        ax.set_ylabel(label)
    title = f'Fig. 23: ballistic parameters on the powered trajectory, theta0 = {el:g} deg'
    files.append(_stack(fig, axes, out / f'fig23_v_x_y_{tag}.png', title))
    t_dyn = min(nom.t[-1], 10.0)
    fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for ax, key, label, k in (
        (axes[0], 'alpha', 'alpha [deg]', 180 / math.pi),
        (axes[1], 'omega', 'omega [deg/s]', 180 / math.pi),
    ):
        for r, name, style in ((nom, 'nominal', '-'), (per, 'perturbed', '--')):
            sel = (r.t <= t_dyn) & (r.phase >= 1)
            ax.plot(r.t[sel], getattr(r, key)[sel] * k, style, label=name)
        ax.set_ylabel(label)
    title = f'Fig. 24: incidence and pitch rate, theta0 = {el:g} deg'
    files.append(_stack(fig, axes, out / f'fig24_alpha_omega_{tag}.png', title))
    fig, ax = plt.subplots(figsize=(7, 4))
    for r, name, style in ((nom, 'nominal', '-'), (per, 'perturbed', '--')):
        ax.plot(r.t, np.degrees(r.phi), style, label=f'phi {name}')
        ax.plot(r.t, np.degrees(r.theta), style, label=f'theta {name}', alpha=0.7)
    title = f'Fig. 25: pitch and flight-path angles, theta0 = {el:g} deg'
    finish_axes(ax, xlabel='t [s]', ylabel='angle [deg]', title=title)
    files.append(save_figure(fig, out / f'fig25_phi_theta_{tag}.png'))
    return files


def compare_main(argv: Sequence[str] | None = None) -> int:
    """``srm fly compare``: nominal vs perturbed thrust at several elevations."""
    parser = argparse.ArgumentParser(prog='srm fly compare', description=compare_main.__doc__)
    parser.add_argument('--nominal', required=True, help='nominal thrust source (bag dir, .csv, .eng)')
    parser.add_argument('--perturbed', required=True, help='perturbed thrust source')
    parser.add_argument(
        '--elevation', default='45,20', help='comma-separated elevations, deg (default 45,20)'
    )
    parser.add_argument('--rocket', default='r127')
    parser.add_argument('-o', '--output', type=Path, default=Path('flight_compare'), help='output directory')
    parser.add_argument('--json', action='store_true', help='print the table as JSON on stdout')
    parser.add_argument(
        '--dispersion',
        action='store_true',
        help='also a Monte Carlo dispersion of both firings (same draws) side by side',
    )
    parser.add_argument('--n', type=int, default=1000, help='dispersion samples (with --dispersion)')
    parser.add_argument('--seed', type=int, default=0, help='dispersion seed (with --dispersion)')
    ns = parser.parse_args(argv)
    elevations = parse_elevations(ns.elevation, parser)
    rows: list[dict[str, Any]] = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        try:
            rocket = rocket_for(elevations, ns.rocket)
            curves = {'nominal': load_thrust(ns.nominal), 'perturbed': load_thrust(ns.perturbed)}
            ns.output.mkdir(parents=True, exist_ok=True)
            results = {}
            for el in elevations:
                res = {k: simulate(rocket, c, elevation_deg=el) for k, c in curves.items()}
                results[el] = res
                for case, r in res.items():
                    _write_traj(ns.output / f'trajectory_{case}_{el:g}deg.csv', r)
                _figures(ns.output, el, res['nominal'], res['perturbed'])
                sn, sp = res['nominal'].summary.contract(), res['perturbed'].summary.contract()
                for key, label, unit in _COMPARE_ROWS:
                    a, b = sn[key], sp[key]
                    rows.append(
                        {
                            'elevation_deg': el,
                            'quantity': key,
                            'label': label,
                            'unit': unit,
                            'nominal': a,
                            'perturbed': b,
                            'difference': b - a,
                            'relative': (b - a) / a if a else math.nan,
                        }
                    )
                rows.append(
                    {
                        'elevation_deg': el,
                        'quantity': 'stable_flight',
                        'label': 'statically stable',
                        'unit': '',
                        'nominal': float(sn['statically_stable']),
                        'perturbed': float(sp['statically_stable']),
                        'difference': 0.0,
                        'relative': 0.0,
                    }
                )
            _range_figure(ns.output, results)
            disp_rows = []
            if ns.dispersion:
                from srm_flight.dispersion import MAX_SAMPLES
                from srm_flight.dispersion_cli import compare_dispersion
                from srm_flight.errors import DispersionError

                if not 1 <= ns.n <= MAX_SAMPLES:
                    raise DispersionError(f'--n {ns.n} outside [1, {MAX_SAMPLES}]')
                disp_rows = compare_dispersion(
                    ns.nominal,
                    ns.perturbed,
                    elevations,
                    rocket_name=ns.rocket,
                    n=ns.n,
                    seed=ns.seed,
                    out=ns.output,
                )
        except FlightError as exc:
            report_warnings(caught, 'srm fly compare')
            print(f'srm fly compare: {exc}', file=sys.stderr)
            return 1
    report_warnings(caught, 'srm fly compare')
    with open(ns.output / 'summary.csv', 'w', newline='') as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    if disp_rows:
        with open(ns.output / 'dispersion_summary.csv', 'w', newline='') as fh:
            w = csv.DictWriter(fh, fieldnames=list(disp_rows[0]))
            w.writeheader()
            w.writerows(disp_rows)
    if ns.json:
        json.dump(
            {'nominal': ns.nominal, 'perturbed': ns.perturbed, 'rows': rows, 'dispersion': disp_rows},
            sys.stdout,
            default=lambda o: None,
        )
        sys.stdout.write('\n')
        return 0
    print(f'nominal   {ns.nominal}\nperturbed {ns.perturbed}\n')
    print(f'{"theta0":>7} {"quantity":<18} {"nominal":>12} {"perturbed":>12} {"difference":>12} {"rel":>8}')
    for r in rows:
        if r['quantity'] == 'stable_flight':
            continue
        print(
            f'{r["elevation_deg"]:>7g} {r["label"] + " [" + r["unit"] + "]":<18} {r["nominal"]:>12.5g} '
            f'{r["perturbed"]:>12.5g} {r["difference"]:>12.4g} {100 * r["relative"]:>7.2f}%'
        )
    if disp_rows:
        print(f'\ndispersion (n = {ns.n}, seed {ns.seed}, same draws for both firings)')
        print(f'{"theta0":>7} {"quantity":<28} {"nominal":>12} {"perturbed":>12} {"difference":>12}')
        for r in disp_rows:
            print(
                f'{r["elevation_deg"]:>7g} {r["label"]:<28} {r["nominal"]:>12.5g} {r["perturbed"]:>12.5g} '
                f'{r["difference"]:>12.4g}'
            )
    print(f'\nwritten: {ns.output}/summary.csv, trajectory_*.csv, fig23-26 *.png')
    if disp_rows:
        print(f'         {ns.output}/dispersion_summary.csv, dispersion_compare_*deg.png')
    return 0


def _range_figure(out: Path, results: dict[float, dict[str, FlightResult]]) -> Path:
    fig, ax = pyplot().subplots(figsize=(8, 4.5))
    for el, res in results.items():
        for case, style in (('nominal', '-'), ('perturbed', '--')):
            r = res[case]
            ax.plot(
                r.x / 1e3, r.y / 1e3, style, label=f'{el:g} deg {case}: X = {r.summary.range / 1e3:.3f} km'
            )
    ax.set_aspect('equal', adjustable='datalim')
    finish_axes(
        ax, xlabel='x [km]', ylabel='y [km]', title='Fig. 26: influence of the perturbed thrust on the range',
        legend_size=8,
    )
    return save_figure(fig, out / 'fig26_range.png')


if __name__ == '__main__':
    sys.exit(main())
