"""``srm generate``: write synthetic SPRM-01 firings as canonical rosbag2 MCAP bags.

Examples::

    srm generate --all --force            # regenerate the four shipped bags in bags/
    srm generate sprm01_313K_hf --out /tmp/bags
    srm generate my_scenario.yaml --out /tmp/bags
    srm generate --campaign --out /tmp/campaign --temperatures 233:323:10 --repeats 2

``--campaign`` writes a test campaign (:mod:`srm_stand.synthetic_campaign`): one firing per
propellant, grain temperature, Kn variant and repeat, into ``--out`` (required: a campaign
never goes into the shipped ``bags/``).

An existing bag is never overwritten unless ``--force`` is given; then the new bag is
written into a temporary directory next to the target and swapped in by renames, so an
interrupted run leaves either the old or the new bag, never a half-written one.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

from srm_stand.errors import SrmStandError

__all__ = ['default_out_dir', 'generate_to', 'main']


def default_out_dir() -> Path:
    """The repository's ``bags/`` folder (source checkout), else ``./bags``."""
    repo = Path(__file__).resolve().parents[3]
    return repo / 'bags' if (repo / 'bags').is_dir() else Path.cwd() / 'bags'


def generate_to(scenario: str, out_dir: Path, *, force: bool = False) -> Path:
    """Generate one scenario into ``out_dir/<scenario name>``; returns the bag path.

    Raises
    ------
    SrmStandError
        The bag exists and ``force`` is False, or the scenario / generation fails.
    """
    from srm_stand.synthetic import generate, load_scenario, write_firing

    sc = load_scenario(scenario)
    target = out_dir / sc.name
    if (target.exists() or target.is_symlink()) and not force:
        raise SrmStandError(f'{target}: bag exists (use --force to replace it)')
    firing = generate(sc)
    out_dir.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f'.{sc.name}.', dir=out_dir))
    try:
        write_firing(firing, tmp / sc.name)  # rosbags names the .mcap after the directory
        if target.exists() or target.is_symlink():
            os.replace(target, tmp / 'old')  # same file system: renames, no copy
        os.replace(tmp / sc.name, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return target


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``srm generate``; returns the exit code."""
    from srm_stand.synthetic import shipped_scenarios

    parser = argparse.ArgumentParser(
        prog='srm generate', description='Generate synthetic SPRM-01 firings as rosbag2 MCAP bags.')
    parser.add_argument('scenarios', nargs='*', metavar='SCENARIO',
                        help='shipped scenario name or path to a scenario YAML')
    parser.add_argument('--all', action='store_true', help='every shipped scenario')
    parser.add_argument('--out', type=Path, default=None,
                        help=f'output directory (default: {default_out_dir()})')
    parser.add_argument('--force', action='store_true', help='replace existing bags (atomically)')
    parser.add_argument('--list', action='store_true', help='list the shipped scenarios and exit')
    camp = parser.add_argument_group('campaign (--campaign)')
    camp.add_argument('--campaign', action='store_true',
                      help='write a synthetic test campaign over a grain-temperature grid into --out')
    camp.add_argument('--temperatures', default='233:323:10',
                      help="grain temperatures, K: 'T1,T2,...' or 'START:STOP:STEP' (default 233:323:10)")
    camp.add_argument('--propellants', default='dbp01,dbp02', help='propellants (default dbp01,dbp02)')
    camp.add_argument('--motor', default='sprm01', help='motor (default sprm01)')
    camp.add_argument('--repeats', type=int, default=1, help='firings per propellant and temperature')
    camp.add_argument('--seed', type=int, default=14000, help='noise seed of the first firing (then +1)')
    camp.add_argument('--sample-rate', type=float, default=None, help='Hz (default: 20000)')
    camp.add_argument(
        '--kn', default='', help="initial Kn variants, e.g. '300,335.14' (default: the motor's)",
    )
    camp.add_argument('-j', '--jobs', type=int, default=0, help='processes (default: all cores)')
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    if args.list:
        print('\n'.join(shipped_scenarios()))
        return 0
    if args.campaign:
        return _campaign(args)
    names = list(args.scenarios) + (shipped_scenarios() if args.all else [])
    if not names:
        parser.print_usage(sys.stderr)
        print('srm generate: give SCENARIO names/paths or --all', file=sys.stderr)
        return 2
    out_dir = args.out if args.out is not None else default_out_dir()
    status = 0
    for name in dict.fromkeys(names):
        try:
            path = generate_to(name, out_dir, force=args.force)
        except SrmStandError as exc:
            print(f'srm generate: {exc}', file=sys.stderr)
            status = 1
            continue
        size = sum(f.stat().st_size for f in path.rglob('*') if f.is_file())
        print(f'{path}  ({size / 1e6:.1f} MB)')
    return status


def _campaign(args: argparse.Namespace) -> int:
    """``srm generate --campaign``: every firing of the campaign; exit 1 if any failed."""
    from srm_stand.synthetic_campaign import campaign_scenarios, parse_temperatures, write_campaign

    if args.out is None:
        print('srm generate: --campaign needs --out DIR (a campaign never goes into bags/)', file=sys.stderr)
        return 2
    if args.scenarios or args.all:
        print('srm generate: --campaign takes no SCENARIO and no --all', file=sys.stderr)
        return 2
    try:
        kn = [float(v) for v in args.kn.split(',') if v.strip()]
    except ValueError:
        print(f'srm generate: --kn {args.kn!r}: expected numbers separated by commas', file=sys.stderr)
        return 2
    try:
        plans = campaign_scenarios(
            temperatures=parse_temperatures(args.temperatures),
            propellants=[p.strip() for p in args.propellants.split(',') if p.strip()],
            repeats=args.repeats, seed=args.seed, motor=args.motor, sample_rate=args.sample_rate,
            kn=kn, motor_dir=args.out / '.motors')
        bags, errors = write_campaign(plans, args.out, force=args.force, jobs=args.jobs,
                                      progress=sys.stderr.isatty())
    except SrmStandError as exc:
        print(f'srm generate: {exc}', file=sys.stderr)
        return 1
    for e in errors:
        print(f'srm generate: {e}', file=sys.stderr)
    print(f'{args.out}: {len(bags)} of {len(plans)} firings written (scenarios in {args.out / ".scenarios"})')
    return 1 if errors else 0


if __name__ == '__main__':
    sys.exit(main())
