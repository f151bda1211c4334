"""``srm campaign DIR|BAG ... -o OUT [--workers N | --dask ADDRESS]``: many firings compared.

Finds every bag under the arguments (recursively: shipped bags, imported bags, recorder
runs; hidden directories such as ``.NAME.importing-PID`` leftovers or the campaign
generator's ``.scenarios`` are skipped), runs the per-firing task
:func:`srm_analysis.campaign_firing.summarise_firing` on each (verification, analysis,
plateau, action time, impulse, verdict, events), then the flight ranges of the usable
firings, :data:`FLIGHT_CHUNK` per task in one batched integration
(:func:`srm_analysis.campaign_firing.flight_ranges`), fits the propellants'
temperature sensitivity per motor and propellant (:mod:`srm_analysis.campaign_fit`), and
writes ``OUT/index.html`` (self-contained), ``OUT/campaign.csv``, ``OUT/campaign.parquet``
(when pyarrow is installed), ``OUT/campaign.json``, ``OUT/sensitivity.csv``, the figures
(PNG + CSV) and, unless ``--no-reports``, each firing's own report
(``OUT/reports/<firing>/report.html``, :func:`srm_analysis.report.make_report`, its offline
flight at the first ``--elevations`` value; none with ``--elevations none``). With
``--no-reports`` a row links the report ``srm report`` left beside its bag
(``BAG_report/report.html``) when there is one.

Execution: a process pool on all cores by default (``--workers N``), or the same tasks on a
Dask cluster: ``--dask tcp://host:8786`` (an existing ``dask.distributed`` scheduler) or
``--dask local:N`` (a LocalCluster of N worker processes on loopback). The tasks are the
same pure functions of the bag path (a flight task: of its fixed list of bag paths), so
the table is identical whichever runs it. At most ``2 x workers`` tasks are in flight and
each returns a small row (or the ranges of its firings), so memory does not grow with the
bags' size or number; rows are a few kB each. Progress bar (tqdm) on a terminal.

Exit status: 0 every firing usable; 3 outputs written but some firings were listed as
damaged, empty, not a firing or failed (see the page / ``excluded``); 1 nothing to do or a
fatal error (one line on stderr); 2 usage.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

from srm_analysis.campaign_firing import (
    STANDARD_ELEVATIONS,
    STATUS_OK,
    apply_ranges,
    flight_ranges,
    summarise_firing,
)
from srm_analysis.errors import AnalysisError

__all__ = [
    'FLIGHT_CHUNK',
    'CampaignError',
    'discover_bags',
    'main',
    'report_dir_name',
    'run_campaign',
    'run_reports',
]

EXIT_OK, EXIT_FATAL, EXIT_PARTIAL = 0, 1, 3
#: Firings per flight task: their ranges at every elevation in one batched integration
#: (:func:`srm_flight.ranges.fly_ranges`; the batch's cost per step hardly grows with its
#: width: ~3.0 s CPU for 50 firings x 2 elevations, ~3.2 s for 100; 200 firings make two
#: tasks, one per core). Fixed, so the tasks, hence the rows, are the same whoever runs them.
FLIGHT_CHUNK = 100


class CampaignError(AnalysisError):
    """A campaign cannot run (no bag found, bad --dask address, output not writable)."""


def _is_bag_dir(path: Path) -> bool:
    try:
        return (path / 'metadata.yaml').is_file() or any(
            q.suffix in ('.mcap', '.db3') and q.is_file() for q in path.iterdir()
        )
    except OSError:
        return False


def discover_bags(paths: Sequence[str | Path]) -> list[Path]:
    """Every bag under ``paths`` (a bag itself, or searched recursively), sorted, no repeats.

    A bag is a directory holding ``metadata.yaml`` or a ``.mcap`` / ``.db3`` file (a bag's
    own sub-directories are not searched), or a ``.mcap`` / ``.db3`` file given directly.
    Hidden directories (``.name``) are skipped: unfinished imports (``.NAME.importing-PID``),
    the generator's temporary and ``.scenarios`` directories.

    Raises
    ------
    CampaignError
        A path does not exist or is a file that is not a bag.
    """
    found: list[Path] = []
    for p in map(Path, paths):
        if not p.exists():
            raise CampaignError(f'{p}: not found')
        if p.is_file():
            if p.suffix not in ('.mcap', '.db3'):
                raise CampaignError(f'{p}: not a bag (a bag directory, .mcap or .db3 file, or a directory)')
            found.append(p)
            continue
        if _is_bag_dir(p):
            found.append(p)
            continue
        for root, dirs, _files in os.walk(p):
            dirs[:] = sorted(d for d in dirs if not d.startswith('.'))
            keep = []
            for d in dirs:
                q = Path(root) / d
                if _is_bag_dir(q):
                    found.append(q)
                else:
                    keep.append(d)
            dirs[:] = keep
    out: dict[str, Path] = {}
    for q in found:
        out.setdefault(str(q.resolve()), q)
    return sorted(out.values(), key=str)


def report_dir_name(bag: Path, roots: Sequence[Path]) -> str:
    """Unique directory name of a firing's report: its path below the argument that found it."""
    bag = Path(bag).resolve()
    for root in roots:
        r = Path(root).resolve()
        if bag == r:
            return bag.name
        if bag.is_relative_to(r):
            return '__'.join(bag.relative_to(r).parts)
    return bag.name


# --------------------------------------------------------------------------- executors


def _bounded(
    submit: Callable[[Any], Any],
    items: Sequence[Any],
    *,
    limit: int,
    wait_any: Callable[[set[Any]], tuple[set[Any], set[Any]]],
    result: Callable[[Any], Any],
) -> Iterator[tuple[Any, Any]]:
    """(item, result) as tasks finish, with at most ``limit`` in flight."""
    pending: dict[Any, Any] = {}
    it = iter(items)
    for item in it:
        pending[submit(item)] = item
        if len(pending) >= limit:
            break
    while pending:
        done, _ = wait_any(set(pending))
        for fut in done:
            item = pending.pop(fut)
            yield item, result(fut)
            nxt = next(it, None)
            if nxt is not None:
                pending[submit(nxt)] = nxt


def _local_map(
    func: Callable[..., Any], items: Sequence[Any], kwargs: dict[str, Any], workers: int
) -> Iterator[tuple[Any, Any]]:
    if workers == 1:
        for item in items:
            yield item, func(item, **kwargs)
        return
    with ProcessPoolExecutor(max_workers=workers) as pool:

        def wait_any(fs: set[Future]) -> tuple[set[Future], set[Future]]:
            done, rest = wait(fs, return_when=FIRST_COMPLETED)
            return set(done), set(rest)

        yield from _bounded(
            lambda item: pool.submit(func, item, **kwargs),
            items,
            limit=2 * workers,
            wait_any=wait_any,
            result=lambda f: f.result(),
        )


def _local_workers(address: str) -> int:
    """N of ``local:N`` (0 for a scheduler address); CampaignError for a bad ``local:``."""
    if not address.startswith('local:'):
        return 0
    try:
        n = int(address.split(':', 1)[1])
        if n < 1:
            raise ValueError
    except ValueError:
        raise CampaignError(f'--dask {address!r}: expected local:N with N >= 1 workers') from None
    return n


def _dask_client(address: str) -> tuple[Any, Any]:
    """(Client, LocalCluster or None) for ``--dask ADDRESS`` or ``--dask local:N``."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise CampaignError('--dask needs dask.distributed (pip install distributed)') from None
    n = _local_workers(address)
    if n:
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            host='127.0.0.1',
            dashboard_address=None,
            silence_logs=40,
        )
        return Client(cluster), cluster
    try:
        return Client(address, timeout='10s'), None
    except (OSError, TimeoutError, ValueError) as exc:
        text = f'--dask {address}: cannot connect to the scheduler ({exc})'
        raise CampaignError(text.splitlines()[0]) from None


def _dask_map(
    client: Any, func: Callable[..., Any], items: Sequence[Any], kwargs: dict[str, Any]
) -> Iterator[tuple[Any, Any]]:
    from distributed import wait as dwait

    nworkers = max(1, len(client.scheduler_info().get('workers', {})))

    def wait_any(fs: set[Any]) -> tuple[set[Any], set[Any]]:
        res = dwait(list(fs), return_when='FIRST_COMPLETED')
        return set(res.done), set(res.not_done)

    yield from _bounded(
        lambda item: client.submit(func, item, pure=False, **kwargs),
        items,
        limit=2 * nworkers,
        wait_any=wait_any,
        result=lambda f: f.result(),
    )


class _Runner:
    """Runs one function over items locally or on Dask, with an optional progress bar."""

    def __init__(self, *, workers: int = 0, dask: str | None = None) -> None:
        self.workers = max(1, workers or os.cpu_count() or 1)
        self.dask = dask
        self.client = self.cluster = None
        if dask:
            self.client, self.cluster = _dask_client(dask)

    def map(
        self,
        func: Callable[..., Any],
        items: Sequence[Any],
        kwargs: dict[str, Any],
        *,
        desc: str,
        progress: bool,
        size: Callable[[Any], int] | None = None,
    ) -> Iterator[tuple[Any, Any]]:
        """(item, ``func(item, **kwargs)``) as they finish; ``size``: firings of an item (bar)."""
        bar = None
        size = size or (lambda _item: 1)
        if progress and items:
            from tqdm import tqdm

            bar = tqdm(total=sum(size(i) for i in items), desc=desc, unit='firing', file=sys.stderr)
        try:
            if self.client is not None:
                gen = _dask_map(self.client, func, items, kwargs)
            else:
                gen = _local_map(func, items, kwargs, min(self.workers, max(1, len(items))))
            for pair in gen:
                if bar is not None:
                    bar.update(size(pair[0]))
                yield pair
        finally:
            if bar is not None:
                bar.close()

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()

    def __enter__(self) -> _Runner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def run_campaign(
    bags: Sequence[str | Path],
    *,
    workers: int = 0,
    dask: str | None = None,
    options: dict[str, Any] | None = None,
    progress: bool = False,
    runner: _Runner | None = None,
) -> list[dict[str, Any]]:
    """Rows of :func:`summarise_firing` for every bag (sorted by bag path), with flight ranges.

    ``workers``: local processes (0: all cores, 1: in this process); ``dask``: a scheduler
    address or ``local:N``; ``options``: keywords of :func:`summarise_firing`.
    Two passes over the same workers: one task per firing (verification, analysis, the row),
    then the flight ranges at ``options['elevations']`` (default 45 and 20 deg; ``()``: none)
    of the usable firings, :data:`FLIGHT_CHUNK` per task in one batched integration
    (:func:`~srm_analysis.campaign_firing.flight_ranges`), in bag order.
    """
    items = [str(b) for b in bags]
    opts = dict(options or {})
    elevations = tuple(opts.pop('elevations', STANDARD_ELEVATIONS))
    opts['elevations'] = ()
    own = runner is None
    run = runner or _Runner(workers=workers, dask=dask)
    try:
        done = {
            item: row
            for item, row in run.map(summarise_firing, items, opts, desc='firings', progress=progress)
        }
        rows = [done[i] for i in sorted(done)]
        if elevations:
            _fly_rows(rows, elevations, run, progress=progress)
    finally:
        if own:
            run.close()
    return rows


def _fly_rows(
    rows: list[dict[str, Any]], elevations: tuple[float, ...], run: _Runner, *, progress: bool
) -> None:
    """Flight ranges of the usable rows, :data:`FLIGHT_CHUNK` firings per task (in place)."""
    usable = [r for r in rows if r.get('status') == STATUS_OK]
    chunks = [
        tuple(r['bag'] for r in usable[a : a + FLIGHT_CHUNK]) for a in range(0, len(usable), FLIGHT_CHUNK)
    ]
    by_bag = {r['bag']: r for r in usable}
    for chunk, parts in run.map(
        flight_ranges, chunks, {'elevations': elevations}, desc='flights', progress=progress, size=len
    ):
        for bag, part in zip(chunk, parts, strict=True):
            apply_ranges(by_bag[bag], part)


def _report_task(job: tuple[str, str], *, elevation: float | None) -> tuple[str, str]:
    """One firing's report (worker side): ('', path) or (error, ''); no flight if ``elevation`` is None."""
    from srm_analysis.report import make_report

    bag, out = job
    try:
        page = make_report(bag, out, elevation=elevation or 45.0, offline_flight=elevation is not None)
        return '', str(page)
    except Exception as exc:  # one report must not lose the others
        return f'{bag}: report not written ({type(exc).__name__}: {exc})'.splitlines()[0], ''


def run_reports(
    rows: Iterable[dict[str, Any]],
    out: Path,
    *,
    runner: _Runner,
    progress: bool,
    elevation: float | None = 45.0,
) -> None:
    """Write each usable firing's report into ``out/reports/<report_dir>``; sets ``row['report']``.

    ``elevation``: launch elevation of the report's offline flight, deg (None: no flight).
    """
    jobs = {}
    by_bag = {}
    for r in rows:
        if r.get('status') == STATUS_OK and r.get('report_dir'):
            job = (r['bag'], str(out / 'reports' / r['report_dir']))
            jobs[job] = r
            by_bag[r['bag']] = r
    for job, (err, page) in runner.map(
        _report_task, list(jobs), {'elevation': elevation}, desc='reports', progress=progress
    ):
        r = jobs[job]
        if err:
            r['notes'].append(err)
        else:
            r['report'] = os.path.relpath(page, out)


def _link_existing_reports(rows: Iterable[dict[str, Any]], out: Path) -> None:
    """With ``--no-reports``: link the report ``srm report`` left beside a bag (``BAG_report/``)."""
    for r in rows:
        page = Path(r['bag']).parent / f'{Path(r["bag"]).name}_report' / 'report.html'
        if page.is_file():
            r['report'] = os.path.relpath(page.resolve(), out.resolve())


# --------------------------------------------------------------------------- command


def _elevations(text: str) -> tuple[float, ...]:
    if text.strip().lower() in ('', 'none'):
        return ()
    try:
        values = tuple(float(v) for v in text.split(',') if v.strip())
    except ValueError:
        raise CampaignError(f'--elevations {text!r}: expected degrees separated by commas') from None
    for v in values:
        if not 0.0 < v < 90.0:
            raise CampaignError(f'--elevations: {v:g} deg is not in (0, 90)')
    return values


def main(argv: Sequence[str] | None = None) -> int:
    """``srm campaign``; returns the exit status (0 ok, 3 some firings excluded, 1 fatal)."""
    parser = argparse.ArgumentParser(
        prog='srm campaign',
        description='Verify, analyse and compare many firings; fit the temperature sensitivity of each '
        'motor + propellant; write one HTML page, a CSV/Parquet table (a row per firing) and each '
        "firing's report.",
    )
    parser.add_argument('paths', nargs='+', metavar='DIR|BAG', help='bags, or directories searched for bags')
    parser.add_argument('-o', '--output', type=Path, required=True, help='output directory')
    group = parser.add_mutually_exclusive_group()
    group.add_argument('-j', '--workers', type=int, default=0, help='local processes (default: all cores)')
    group.add_argument(
        '--dask', metavar='ADDRESS', help="dask.distributed scheduler (tcp://host:8786) or 'local:N'"
    )
    parser.add_argument(
        '--elevations',
        default=','.join(f'{e:g}' for e in STANDARD_ELEVATIONS),
        help="launch elevations of the flight ranges, deg (default 45,20; 'none': no flight)",
    )
    parser.add_argument('--no-reports', action='store_true', help="do not write each firing's own report")
    parser.add_argument('-q', '--quiet', action='store_true', help='no progress bars')
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    if args.workers < 0:
        parser.exit(2, f'srm campaign: --workers must be >= 0 (0: all cores), got {args.workers}\n')
    show = not args.quiet and sys.stderr.isatty()
    t0 = time.perf_counter()
    try:
        elevations = _elevations(args.elevations)
        if args.dask:
            _local_workers(args.dask)  # a bad local:N before any work
        bags = discover_bags(args.paths)
        if not bags:
            raise CampaignError(f'no bag found under {", ".join(args.paths)}')
        out: Path = args.output
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise CampaignError(f'{out}: cannot create the output directory ({exc.strerror})') from None
        with _Runner(workers=args.workers, dask=args.dask) as runner:
            rows = run_campaign(bags, options={'elevations': elevations}, progress=show, runner=runner)
            roots = [Path(p) for p in args.paths]
            used: set[str] = set()
            for r in rows:
                name = base = report_dir_name(Path(r['bag']), roots)
                k = 1
                while name in used:  # the same relative path under two arguments
                    k += 1
                    name = f'{base}__{k}'
                used.add(name)
                r['report_dir'] = name
            t_summary = time.perf_counter() - t0
            if not args.no_reports:
                first = elevations[0] if elevations else None
                run_reports(rows, out, runner=runner, progress=show, elevation=first)
            else:
                _link_existing_reports(rows, out)
            where = f'dask {args.dask}' if args.dask else f'{runner.workers} local process(es)'
        from srm_analysis.campaign_page import write_outputs

        page = write_outputs(
            rows,
            out,
            inputs=[str(p) for p in args.paths],
            timing={'summary_s': t_summary, 'total_s': time.perf_counter() - t0, 'where': where},
        )
    except CampaignError as exc:
        print(f'srm campaign: {exc}', file=sys.stderr)
        return EXIT_FATAL
    bad = [r for r in rows if r['status'] != STATUS_OK or r.get('verify') not in ('ok', 'partial', '')]
    for r in bad:
        why = r['reason'] or r.get('verify_detail', '')
        print(
            f'srm campaign: {r["bag"]}: {r["status"] if r["status"] != STATUS_OK else r["verify"]}: {why}',
            file=sys.stderr,
        )
    print(page)
    if bad:
        print(f'srm campaign: {len(bad)} of {len(rows)} firing(s) listed as not usable', file=sys.stderr)
        return EXIT_PARTIAL
    return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
