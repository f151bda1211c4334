"""``srm campaign`` on a 200-firing synthetic campaign: summary time, page render time, sigma_p.

Run: ``python bench/campaign.py`` (in the env; ``--firings N``, ``--keep DIR`` to keep or
reuse the bags). Writes the ``campaign`` section of docs/benchmarks.md.

1. ``srm generate --campaign``: 10 grain temperatures (233-323 K) x DBP-01/DBP-02 x
   ``N / 20`` repeats at 20 kHz (1.0-2.1 s records);
2. the target: the default ``srm campaign DIR -o OUT --no-reports`` (flight ranges at 45
   and 20 deg included) as a subprocess on all cores, wall time from start to exit,
   interpreter start-up included, and the CPU time of the command and its workers; the
   sigma_p recovered against the generating value; then the same with
   ``--elevations none`` (no flights);
3. the page rendered in headless Chromium (``test/srm_analysis/_chromium.py``): navigation
   start to the end of the load event (Navigation Timing), best and median of 3, and the
   wall time including the browser's start-up - target under 2 s;
4. where the time goes: the command's start-up, and on ``--subset`` firings in this
   process (one core, CPU time per firing) ``srm verify``, the full decode, the rest of the
   per-firing summary, the flights per firing (the difference of the two runs), the page;
5. each firing's own report on the subset (outside the target).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(ROOT / 'test' / 'srm_analysis'))
from _report import machine_line, update_section  # noqa: E402

from srm_analysis.campaign import FLIGHT_CHUNK  # noqa: E402


def _run(args: list[str]) -> tuple[float, int]:
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, '-m', *args], capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    if proc.returncode not in (0, 3):
        raise SystemExit(f'{" ".join(args)} failed ({proc.returncode}): {proc.stderr.strip()}')
    return wall, proc.returncode


def _cpu_children() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _campaign(bags_dir: Path, out: Path, *extra: str) -> dict:
    """Run ``srm campaign`` (subprocess): wall s, CPU s (with its workers), its JSON, exit code."""
    c0 = _cpu_children()
    wall, code = _run(['srm_analysis.campaign', str(bags_dir), '-o', str(out), '--no-reports', '-q', *extra])
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    doc = json.loads((out / 'campaign.json').read_text())
    return {
        'wall': wall,
        'cpu': ru.ru_utime + ru.ru_stime - c0,
        'code': code,
        'doc': doc,
        'rss_mb': ru.ru_maxrss / 1024,
    }


def _breakdown(bags: list[Path]) -> dict[str, float]:
    """CPU s per firing of the parts of the summary, in this process (one core)."""
    from srm_analysis.campaign_firing import summarise_firing
    from srm_stand.bag_io import read_channels, read_firing_info
    from srm_stand.integrity import verify_bag

    summarise_firing(bags[0], elevations=())  # imports, data-file and table caches
    parts = {}
    for name, func in (
        ('verify', verify_bag),
        ('decode', lambda b: (read_channels(b), read_firing_info(b))),
        ('summary', lambda b: summarise_firing(b, elevations=())),
    ):
        t0 = time.process_time()
        for b in bags:
            func(b)
        parts[name] = (time.process_time() - t0) / len(bags)
    parts['analysis'] = parts['summary'] - parts['verify'] - parts['decode']
    t0 = time.perf_counter()
    subprocess.run([sys.executable, '-m', 'srm_analysis.campaign', '--help'], capture_output=True, check=True)
    parts['startup'] = time.perf_counter() - t0
    return parts


def _page_time(out: Path) -> float:
    """Wall s of the command's last step (its import included) for the rows of ``out``: fits,
    figures, page, CSV/Parquet/JSON, run again in a fresh process."""
    proc = subprocess.run(
        [
            sys.executable,
            '-c',
            'import json, sys, time; from pathlib import Path; t0 = time.perf_counter(); '
            'from srm_analysis.campaign_page import write_outputs; '
            'write_outputs(json.loads(Path(sys.argv[1]).read_text())["firings"], Path(sys.argv[2])); '
            'print(time.perf_counter() - t0)',
            str(out / 'campaign.json'),
            str(out / 'again'),
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    return float(proc.stdout.split()[-1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--firings', type=int, default=200, help='multiple of 20 (default 200)')
    parser.add_argument('--subset', type=int, default=10, help='firings for the breakdown and report timings')
    parser.add_argument('--keep', type=Path, help='keep the generated bags here')
    args = parser.parse_args()
    repeats = max(1, args.firings // 20)
    work = Path(tempfile.mkdtemp(prefix='srm-bench-campaign-'))
    bags_dir = args.keep or work / 'bags'
    load_before = os.getloadavg()
    try:
        t0 = time.perf_counter()
        reused = bags_dir.is_dir() and any(bags_dir.glob('sprm01_*'))
        if not reused:
            subprocess.run(
                [
                    sys.executable,
                    '-m',
                    'srm_stand.synthetic_cli',
                    '--campaign',
                    '--out',
                    str(bags_dir),
                    '--temperatures',
                    '233:323:10',
                    '--repeats',
                    str(repeats),
                ],
                check=True,
                capture_output=True,
            )
        t_gen = time.perf_counter() - t0
        bags = sorted(p for p in bags_dir.iterdir() if p.name.startswith('sprm01_'))
        n = len(bags)
        record_s = []
        from srm_stand.bag_io import read_channels

        for b in bags[:: max(1, n // 20)]:
            ch = read_channels(b)['p_head']
            record_s.append(ch.duration)
        out = work / 'out'
        full = _campaign(bags_dir, out)
        bare = _campaign(bags_dir, work / 'bare', '--elevations', 'none')
        doc = full['doc']
        wall, cpu, code = full['wall'], full['cpu'], full['code']
        summary_s = doc['timing']['summary_s']
        ok = sum(r['status'] == 'ok' for r in doc['firings'])
        ranged = sum(
            math.isfinite(r.get('range_45deg', math.nan)) and math.isfinite(r.get('range_20deg', math.nan))
            for r in doc['firings']
        )
        fits = doc['sensitivity']
        # page in Chromium
        from _chromium import chromium_path, render

        renders, loads = [], []
        if chromium_path():
            for _ in range(3):
                t1 = time.perf_counter()
                res = render(out / 'index.html')
                renders.append(time.perf_counter() - t1)
                loads.append(res['load_ms'] / 1e3)
                assert not res['errors'], res['errors']
                assert all(img[1] and img[2] > 0 for img in res['images'])
        page_kb = (out / 'index.html').stat().st_size / 1024
        sub_bags = bags[:: max(1, n // args.subset)][: args.subset]
        parts = _breakdown(sub_bags)
        page_s = _page_time(out)
        sub = [str(b) for b in sub_bags]
        wall_rep, _ = _run(
            ['srm_analysis.campaign', *sub, '-o', str(work / 'rep'), '--elevations', 'none', '-q']
        )
    finally:
        shutil.rmtree(work, ignore_errors=True)
    load_after = os.getloadavg()
    cores = os.cpu_count() or 1
    if n < 200:
        verdict = 'n/a (fewer firings)'
    elif wall < 60:
        verdict = 'met'
    else:
        verdict = (
            f'NOT met at this load (the work itself: CPU {cpu:.0f} s = {cpu / cores:.0f} s per core; '
            f'the rest of the wall time is waiting for the shared cores)'
        )
    loaded = max(load_before[0], load_after[0]) > 0.5 * cores
    flights_cpu = (full['cpu'] - bare['cpu']) / max(1, ok)
    lines = [
        '## Test campaigns (`bench/campaign.py`)',
        '',
        f'{machine_line()} {cores} cores. Load average (1, 5, 15 min) before: '
        f'{", ".join(f"{v:.1f}" for v in load_before)}; after: {", ".join(f"{v:.1f}" for v in load_after)}'
        + (
            ' (the machine was shared with other engineers running tests and benchmarks: wall times are '
            'inflated by contention; the CPU times are the work itself).'
            if loaded
            else '.'
        ),
        '',
        'Command: `python bench/campaign.py` (generates the campaign, runs `srm campaign` as a subprocess, '
        'renders the page in headless Chromium).',
        '',
        f'Campaign: {n} synthetic firings (`srm generate --campaign --temperatures 233:323:10 --repeats '
        f'{repeats}`: 10 grain temperatures x DBP-01/DBP-02 x {repeats}), 20 kHz, records '
        f'{min(record_s):.2f}-{max(record_s):.2f} s (p_head + thrust); '
        + ('generated by an earlier run (`--keep`).' if reused else f'generated in {t_gen:.0f} s.'),
        '',
        '| what | measured | target |',
        '|---|---|---|',
        f'| `srm campaign DIR -o OUT --no-reports` (the default: flight ranges at 45 and 20 deg), all cores: '
        f'wall time of the command (start-up, discovery, `srm verify` + full decode + analysis + '
        f'plateau/impulse per firing, the ranges in batched flights of {FLIGHT_CHUNK} firings, fits, page, '
        f'CSV/Parquet/JSON) | **{wall:.1f} s** for {n} firings ({ok} analysed, {ranged} with both ranges; '
        f'summary step {summary_s:.1f} s; CPU {cpu:.1f} s with the workers; largest process '
        f'{full["rss_mb"]:.0f} MB RSS) | < 60 s: {verdict} |',
        f'| the same without flights (`--elevations none`) | {bare["wall"]:.1f} s (summary step '
        f'{bare["doc"]["timing"]["summary_s"]:.1f} s; CPU {bare["cpu"]:.1f} s) | |',
    ]
    if renders:
        lines.append(
            f'| page ({page_kb:.0f} kB, {n} rows, 3 figures) in headless Chromium: navigation start to '
            f'the end of the load event (every image decoded) | best {min(loads):.3f} s, median '
            f'{statistics.median(loads):.3f} s (with the browser start-up: median '
            f'{statistics.median(renders):.2f} s) | < 2 s: '
            f'{"met" if statistics.median(loads) < 2 else "NOT met"} |'
        )
    for f in fits:
        lines.append(
            f'| sigma_p {f["motor"]} / {f["propellant"]} ({f["firings"]} firings) | '
            f'{1e3 * f["sigma_p"]:.4f} ± {1e3 * f["sigma_p_ci"]:.4f} e-3/K vs {1e3 * f["sigma_p_file"]:.4f} '
            f'generating: {100 * f["deviation_file"]:+.3f} % (textbook (1-n) pi_K: '
            f'{100 * (f["sigma_p_textbook"] / f["sigma_p_file"] - 1):+.2f} %) | within 3 %: '
            f'{"met" if abs(f["deviation_file"]) < 0.03 else "NOT met"} |'
        )
    k = len(sub)
    lines += [
        '',
        f'Where the time goes (CPU per firing in one process, on {k} of the firings; the start-up and the '
        'page once per command):',
        '',
        '| part | s |',
        '|---|---|',
        f'| start-up of the command (`python -m srm_analysis.campaign --help`: numpy, scipy.signal, the '
        f'analysis modules) | {parts["startup"]:.2f} once |',
        f'| `srm verify` (integrity.verify_bag: CRCs, records, CDR decode) | {parts["verify"]:.3f} |',
        f'| full decode (`read_channels` + `read_firing_info`) | {parts["decode"]:.3f} |',
        f'| analysis, plateau, action time, impulse, events (the rest of `summarise_firing`) | '
        f'{parts["analysis"]:.3f} |',
        f'| flight ranges at 45 and 20 deg (batched; CPU of the two runs above, difference per firing) | '
        f'{flights_cpu:.3f} |',
        f'| fits, figures, page, CSV/Parquet/JSON (`campaign_page.write_outputs` with its import, wall) | '
        f'{page_s:.2f} once |',
        '',
        f"Each firing's own report (outside the target; `--elevations none`, reports on, {k} firings, all "
        f'cores): {wall_rep:.1f} s, {wall_rep / k:.2f} s per firing.',
    ]
    update_section('campaign', '\n'.join(lines))
    print('\n'.join(lines))
    return 0 if code in (0, 3) else 1


if __name__ == '__main__':
    sys.exit(main())
