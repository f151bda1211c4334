"""Soak test of the live graph (issue 9): N runs of ``srm run`` at rate 1 and N at rate 0, loaded.

Each run: ``srm run --bag sprm01_233K_violent --rate R --record DIR --stop-when-done`` while
``--busy`` processes spin a CPU each. Every run must exit 0 with nothing lost (its
``run_stats.json``: published == recorded on every topic, the analysis and flight nodes
consumed every block and thrust sample), give the same flight summary as every other run, and
the same recorded count on every topic whose count does not depend on wall time. The live
range is also compared with ``srm fly`` on the same bag (relative difference reported).

Run: ``source tools/env.sh && python bench/soak.py [--runs 50] [--rates 1 0] [--busy 2]``
(writes the ``soak`` section of docs/benchmarks.md; the default is the issue's 50 + 50 runs).
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

from _report import machine_line, update_section
from soak_util import VIOLENT, WALL_TIMED, busy_loops, domain_env, median, offline_range, run_graph

RANGE_RTOL = 1e-6
#: the flight node's post-burnout dispersion (issue 13: seconds of Monte Carlo) is off: this soaks the graph
FORWARD = ('--', '-p', 'dispersion_samples:=0')


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--runs', type=int, default=50, help='runs per rate (default 50)')
    p.add_argument('--rates', type=float, nargs='+', default=[1.0, 0.0], help='replay rates (default 1 0)')
    p.add_argument('--busy', type=int, default=2, help='busy-loop processes (default 2)')
    p.add_argument('--bag', type=Path, default=VIOLENT, help='bag (default the violent 233 K firing)')
    p.add_argument('--budget', type=float, default=0.0,
                   help='stop starting new runs after this many minutes (0 = no limit); '
                   'the runs made are reported')
    p.add_argument('--note', default='', help='a sentence appended to the section (e.g. the code state)')
    p.add_argument('--no-doc', action='store_true', help='do not write docs/benchmarks.md')
    args = p.parse_args(argv)
    env = domain_env()
    ref = offline_range(args.bag, env)
    work = Path(tempfile.mkdtemp(prefix='srm-soak-'))
    t_start = time.monotonic()
    results: dict[float, list] = {r: [] for r in args.rates}
    failures: list[str] = []
    stopped_early = False
    with busy_loops(args.busy):
        for i in range(args.runs):
            for rate in args.rates:
                if args.budget and time.monotonic() - t_start > args.budget * 60:
                    stopped_early = True
                    break
                rec = work / f'r{rate:g}_{i}'
                cmd = [sys.executable, '-m', 'srm_stand.cli', 'run', '--bag', str(args.bag),
                       '--rate', f'{rate:g}', '--record', str(rec), '--stop-when-done', *FORWARD]
                run = run_graph(cmd, run_dir=rec, env=env, timeout=300)
                stats = run.stats
                flight = stats.get('results', {}).get('flight', {})
                rng = float(flight.get('range', math.nan))
                lost = [t for t in stats.get('topics', []) if t.get('lost')]
                ok = run.rc == 0 and stats.get('ok') and not lost and flight.get('status') == 'COMPLETE'
                counts = {t: n for t, n in run.counts.items() if t not in WALL_TIMED}
                results[rate].append({'ok': ok, 'range': rng, 'counts': counts, 'wall': run.wall_s,
                                      'lost': sum((t.get('published') or 0) - (t.get('recorded') or 0)
                                                  for t in stats.get('topics', []))})
                if not ok:
                    tail = ' | '.join(run.output.strip().splitlines()[-4:])
                    failures.append(f'rate {rate:g} run {i + 1}: exit {run.rc}: {tail}')
                print(f'rate {rate:g} run {i + 1}: rc {run.rc} ok {ok} range {rng:.3f} m '
                      f'wall {run.wall_s:.1f} s', flush=True)
                shutil.rmtree(rec, ignore_errors=True)
            if stopped_early:
                break
    shutil.rmtree(work, ignore_errors=True)
    load = os.getloadavg()
    lines = ['## Soak of the live graph (`bench/soak.py`)', '',
             f'{machine_line()} Bag `{args.bag.name}`, {args.busy} busy-loop processes on the 2 cores during '
             f'every run (load average at the end '
             f'{load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f}). Command per run: '
             '`srm run --bag BAG --rate R --record DIR --stop-when-done -- -p dispersion_samples:=0` '
             '(the flight node\'s post-burnout dispersion off).',
             f'`srm fly --thrust BAG --elevation 45`: range {ref:.3f} m.', '',
             '| rate | runs | failed | distinct live ranges | live range, m | rel. diff. vs srm fly '
             '| counts identical* | published - recorded | median wall |',
             '|---|---|---|---|---|---|---|---|---|']
    all_ok = not failures and not stopped_early
    for rate, rs in results.items():
        if not rs:
            continue
        ranges = sorted({r['range'] for r in rs if r['ok']})
        first = next((r['counts'] for r in rs if r['ok']), {})
        same = all(r['counts'] == first for r in rs if r['ok'])
        diff = max((abs(x - ref) / ref for x in ranges), default=math.nan)
        all_ok = all_ok and same and len(ranges) == 1 and diff <= RANGE_RTOL
        shown = ', '.join(f'{x:.3f}' for x in ranges[:3]) + (' ...' if len(ranges) > 3 else '')
        lines.append(f'| {rate:g} | {len(rs)} | {sum(not r["ok"] for r in rs)} | {len(ranges)} | {shown} '
                     f'| {diff:.2e} | {"yes" if same else "NO"} | {sum(r["lost"] for r in rs)} '
                     f'| {median([r["wall"] for r in rs]):.1f} s |')
    timed = ', '.join(WALL_TIMED)
    lines += ['', f'*every topic except those whose count follows wall time ({timed}).']
    if stopped_early:
        lines.append(f'\nThe time budget ({args.budget:g} min) ended the soak before {args.runs} runs '
                     'per rate: the runs made are the ones above.')
    lines.append(f'\nRange tolerance against `srm fly`: {RANGE_RTOL:g} relative '
                 + ('(met).' if all_ok else '(see the table: met only where the difference column is '
                                           'below it).'))
    if args.note:
        lines += ['', args.note]
    if failures:
        lines += ['', 'Failed runs:'] + [f'- {f}' for f in failures[:20]]
    body = '\n'.join(lines)
    print(body)
    if not args.no_doc:
        update_section('soak', body)
    return 0 if not failures else 1


if __name__ == '__main__':
    sys.exit(main())
