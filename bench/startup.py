"""Start-up and shut-down time of ``srm demo --no-report`` (issue 9 targets).

Targets: the first pressure block recorded within 3 s of the command, and the MCAP closed
within 1 s after the flight's last message. Both are read from the recording itself: the
log (receive) time of the first ``/stand/pressure/block`` against the wall time at which
the command was started, and the time ``metadata.yaml`` was last written (at close) against
the log time of the last ``/flight/*`` message.

Run: ``source tools/env.sh && python bench/startup.py [--runs 5] [--command srm|python]``
(writes the ``startup`` section of docs/benchmarks.md).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from pathlib import Path

from _report import machine_line, update_section
from soak_util import ROOT, domain_env, median, run_graph

TARGET_FIRST_BLOCK_S = 3.0
TARGET_CLOSE_S = 1.0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--runs', type=int, default=5, help='demo runs (default 5)')
    p.add_argument('--command', choices=('srm', 'python'), default='srm',
                   help="'srm': ./srm demo (with the bootstrap check, as a user types it); "
                   "'python': python -m srm_stand.cli demo")
    p.add_argument('--note', default='', help='a sentence appended to the section (e.g. the code state)')
    p.add_argument('--no-doc', action='store_true', help='do not write docs/benchmarks.md')
    args = p.parse_args(argv)
    env = domain_env()
    cmd = ([str(ROOT / 'srm')] if args.command == 'srm' else [sys.executable, '-m', 'srm_stand.cli'])
    params = Path(tempfile.mkdtemp(prefix='srm-startup-')) / 'params.yaml'
    # the flight node's post-burnout dispersion (issue 13) runs for seconds after the flight by design
    params.write_text('flight:\n  ros__parameters:\n    dispersion_samples: 0\n')
    cmd += ['demo', '--no-report', '--params-file', str(params)]
    firsts, closes, walls, failures = [], [], [], []
    for i in range(args.runs):
        run = run_graph(cmd, run_dir=None, env=env)
        if run.rc != 0 or run.first_block_ns is None:
            tail = ' | '.join(run.output.strip().splitlines()[-3:])
            failures.append(f'run {i + 1}: exit {run.rc}: {tail}')
        else:
            firsts.append(run.first_block_s)
            closes.append(run.close_after_flight_s)
            walls.append(run.wall_s)
        print(f'run {i + 1}: rc {run.rc}, first block {run.first_block_s:.2f} s, '
              f'MCAP closed {run.close_after_flight_s:.2f} s after the last flight message, '
              f'wall {run.wall_s:.1f} s', flush=True)
        if run.run_dir is not None and run.run_dir.is_dir() and run.rc == 0:
            shutil.rmtree(run.run_dir, ignore_errors=True)
    if not firsts:
        print('no successful run:\n' + '\n'.join(failures), file=sys.stderr)
        return 1
    load = os.getloadavg()
    shown = ' '.join(['./srm' if args.command == 'srm' else 'python -m srm_stand.cli', 'demo', '--no-report',
                      '--params-file P.yaml'])
    ok1 = f"<= {TARGET_FIRST_BLOCK_S:g} s ({'met' if max(firsts) <= TARGET_FIRST_BLOCK_S else 'NOT met'})"
    m1 = f'{median(firsts):.2f} s | {max(firsts):.2f} s'
    m2 = f'{median(closes):.2f} s | {max(closes):.2f} s'
    ok2 = f"<= {TARGET_CLOSE_S:g} s ({'met' if max(closes) <= TARGET_CLOSE_S else 'NOT met'})"
    body = f"""## Start-up and shut-down of the live graph (`bench/startup.py`)

{machine_line()} Load average at the end {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} (1/5/15 min; the
machine has 2 cores and was shared with other engineers' test runs, so these are loaded-machine figures).
Command: `{shown}`
(bag `sprm01_233K_violent`, rate 1, 1.8 s firing; `P.yaml` sets the flight node's
`dispersion_samples: 0`: its post-burnout dispersion runs for seconds by design), {len(firsts)} successful
runs of {args.runs}.

| quantity | median | max | target |
|---|---|---|---|
| command start -> first `/stand/pressure/block` recorded | {m1} | {ok1} |
| last `/flight/*` message -> MCAP closed (`metadata.yaml` written) | {m2} | {ok2} |
| whole command (wall) | {median(walls):.1f} s | {max(walls):.1f} s | |
"""
    if args.note:
        body += f'\n{args.note}\n'
    if failures:
        body += '\nFailed runs:\n' + '\n'.join(f'- {f}' for f in failures) + '\n'
    print(body)
    if not args.no_doc:
        update_section('startup', body)
    return 0 if not failures else 1


if __name__ == '__main__':
    sys.exit(main())
