"""``srm analyze BAG [BAG ...]``: the live node's instability analysis, offline, without DDS.

Reads the bag's ``/stand/pressure/block`` messages in log-time order (the order replay
delivers them), feeds them to the same :class:`~srm_analysis.pipeline.Analyzer` as the
node, and prints or writes the summary: events, dominant frequencies per zone, maximum
amplitude ratio and maximum DC shift, per sensor. Contiguous valid blocks are merged
into pieces of up to ``--chunk`` seconds (default 64 hops, 3.28 s at 20 kHz: large enough
to amortise numpy call overheads, small enough for the cache) before analysis: the
streaming analysis does not depend on block boundaries, so the numbers are those of the
live node.

Several bags, or directories holding bags (:func:`srm_analysis.report.find_runs`), are
analysed in parallel processes (``-j N``, default all cores). Progress bars (tqdm) go to
stderr only when it is a terminal and ``--quiet`` is not given: over blocks for one bag,
over bags for several.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from srm_analysis.errors import AnalysisError
from srm_analysis.pipeline import AnalysisConfig, Analyzer, build_modes, build_reference

__all__ = [
    'analyze_bag',
    'analyze_bags',
    'analyze_main',
    'expand_bags',
    'iter_pressure_blocks',
    'jsonable',
    'load_params_file',
    'unanalysed_sensors',
]


_SETTABLE = {f.name for f in fields(AnalysisConfig)} | {
    'reference',
    'reference_bag',
    'reference_sensor',
    'motor',
    'propellant',
    'grain_temperature',
}


def load_params_file(path: str | Path) -> dict[str, Any]:
    """Analysis parameters of a ROS params file (``analysis_node: ros__parameters: ...``).

    Raises
    ------
    AnalysisError
        The file is missing or not a ROS parameters file.
    """
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise AnalysisError(f'{path}: cannot read params file ({exc})') from None
    if not isinstance(data, dict):
        raise AnalysisError(f'{path}: not a ROS params file (expected a mapping)')
    for key in ('analysis_node', '/analysis_node', '/**'):
        section = data.get(key)
        if isinstance(section, dict) and isinstance(section.get('ros__parameters'), dict):
            return dict(section['ros__parameters'])
    raise AnalysisError(f'{path}: no analysis_node.ros__parameters section')


class _Chunk:
    __slots__ = ('first_index', 'sample_rate', 'samples', 'sensor_id', 'stamp_ns')

    def __init__(
        self, sensor_id: str, sample_rate: float, first_index: int, stamp_ns: int, samples: np.ndarray
    ) -> None:
        self.sensor_id, self.sample_rate, self.first_index = sensor_id, sample_rate, first_index
        self.stamp_ns, self.samples = stamp_ns, samples


def iter_pressure_blocks(
    path: str | Path,
    *,
    on_count: Callable[[int], None] | None = None,
    damaged: list[Any] | None = None,
    **source: Any,
) -> Iterator[Any]:
    """Pressure blocks of a bag in log-time order (``srm_stand.bag_io.Block``): the canonical
    SampleBlocks of ``/stand/pressure/block``, or standard messages (FluidPressure,
    Float64/Float32MultiArray, Float64) through
    :func:`srm_stand.pressure_sources.iter_pressure_blocks` (``source``: its ``topic``,
    ``sample_rate``, ``unit``, ``on_source``).

    ``on_count`` is called once with the number of such messages the bag's index announces
    (for a progress bar) before the first block. Damaged data raises
    ``srm_stand.errors.DamagedBagError``; with a ``damaged`` list (``--skip-damaged``) each
    damaged chunk is skipped and its span appended: the stream continues with a jump in
    ``first_index``, a gap at which the analysis restarts its window.
    """
    from srm_stand.pressure_sources import iter_pressure_blocks as blocks

    return blocks(path, on_count=on_count, damaged=damaged, **source)


def _coalesce(
    blocks: Iterator[Any], *, seconds: float, valid: tuple[float, float], in_samples: bool = False
) -> Iterator[Any]:
    """Merge runs of contiguous, same-rate, all-valid blocks of one sensor (order kept).

    Runs stop at ``seconds`` s (or samples, ``in_samples``)."""
    pending: dict[str, list[Any]] = {}
    sizes: dict[str, int] = {}  # samples pending per sensor
    order: list[str] = []

    def flush(sid: str) -> Iterator[Any]:
        run = pending.pop(sid, [])
        if sid in order:
            order.remove(sid)
        if len(run) == 1:
            yield run[0]
        elif run:
            b0 = run[0]
            yield _Chunk(
                sid, b0.sample_rate, b0.first_index, b0.stamp_ns, np.concatenate([b.samples for b in run])
            )

    lo, hi = valid
    for b in blocks:
        sid = b.sensor_id
        x = b.samples
        ok = x.size > 0 and bool(np.all((x >= lo) & (x <= hi)))  # NaN fails both
        run = pending.get(sid)
        if run:
            last = run[-1]
            contiguous = (
                last.first_index + len(last.samples) == b.first_index and last.sample_rate == b.sample_rate
            )
            limit = seconds if in_samples else seconds * b.sample_rate
            # pieces stay within the limit (a piece just over it would cost an extra tiny batch)
            if not (ok and contiguous) or sizes[sid] + len(x) > limit:
                # other sensors' pending runs go first only if they are older: keep it simple
                yield from flush(sid)
        if ok:
            if sid not in pending:
                sizes[sid] = 0
            pending.setdefault(sid, []).append(b)
            sizes[sid] += len(x)
            if sid not in order:
                order.append(sid)
        else:
            yield b
    for sid in list(order):
        yield from flush(sid)


def analyze_bag(
    path: str | Path,
    *,
    config: AnalysisConfig | None = None,
    reference: str = 'model',
    reference_bag: str = '',
    reference_sensor: str = '',
    motor: str = '',
    propellant: str = '',
    grain_temperature: float = math.nan,
    chunk: float | None = None,
    progress: bool = False,
    skip_damaged: bool = False,
    topic: str | None = None,
    sample_rate: float | None = None,
    unit: str = 'Pa',
    plausibility: bool = True,
) -> dict[str, Any]:
    """Summary of the analysis of one bag (see :meth:`Analyzer.summary`), plus notes and firing.

    ``chunk``: merge contiguous valid blocks into pieces of up to this many seconds before
    analysis (None: 64 hops; 0: off). ``progress``: a tqdm bar over the blocks on stderr.
    ``unit`` (``--pressure-unit``): of a numeric std_msgs pressure topic; ``plausibility``: refuse
    such a topic whose values are implausible for it
    (:func:`srm_stand.pressure_sources.check_pressure_unit`).

    Raises
    ------
    AnalysisError
        The bag holds no SampleBlock on ``/stand/pressure/block``.
    srm_stand.errors.BagError
        The bag cannot be opened or read.
    """
    from srm_stand.bag_io import read_firing_info

    cfg = config or AnalysisConfig()
    firing = read_firing_info(path, skip_damaged=skip_damaged)
    damaged: list[Any] | None = [] if skip_damaged else None  # damaged spans skipped (gaps)
    motor = motor or (firing.motor if firing else '')
    propellant = propellant or (firing.propellant if firing else '')
    if not math.isfinite(grain_temperature) and firing is not None:
        grain_temperature = float(firing.grain_temperature)
    modes, notes = build_modes(motor, propellant, n_modes=cfg.n_modes)
    ref, notes2 = build_reference(
        reference,
        motor=motor,
        propellant=propellant,
        grain_temperature=grain_temperature,
        reference_bag=reference_bag,
        reference_sensor=reference_sensor,
        config=cfg,
    )
    analyzer = Analyzer(cfg, reference=ref, modes=modes, keep_statuses=False)
    notices: list[str] = []
    bar = None

    def start_bar(total: int) -> None:
        nonlocal bar
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=total, desc=Path(path).name, unit='block', leave=False, file=sys.stderr)

    def counted(it: Iterator[Any]) -> Iterator[Any]:
        for b in it:
            if bar is not None:
                bar.update(1)
            yield b

    source_text: list[str] = []

    def on_source(src: Any, how: str) -> None:
        if not src.canonical:
            source_text.append(f'{src.topic} [{src.msgtype}] ({src.reason}; sample rate from {how})')
            if src.msgtype != 'sensor_msgs/msg/FluidPressure':
                notices.append(
                    f'{src.topic}: {src.msgtype} carries no unit: read as {unit} (--pressure-unit)'
                )

    blocks = counted(
        iter_pressure_blocks(
            path,
            on_count=start_bar,
            damaged=damaged,
            topic=topic,
            sample_rate=sample_rate,
            unit=unit,
            plausibility=plausibility,
            on_source=on_source,
        )
    )
    seconds = 64 * cfg.hop_duration if chunk is None else chunk  # None: 64 hops (3.28 s)
    if seconds > 0:
        blocks = _coalesce(blocks, seconds=seconds, valid=(cfg.valid_min, cfg.valid_max))
    fed = 0
    try:
        for b in blocks:
            notices += analyzer.feed(b).notices
            fed += 1
    finally:
        if bar is not None:
            bar.close()
    if not fed:  # e.g. a thrust-only bag: say so rather than print an empty summary
        from srm_stand.bag_io import PRESSURE_BLOCK_TOPIC, SAMPLE_BLOCK_TYPE

        raise AnalysisError(f'{path}: no {SAMPLE_BLOCK_TYPE} on {PRESSURE_BLOCK_TOPIC}')
    analyzer.finish('end_of_data')
    summary = analyzer.summary()
    summary['bag'] = str(path)
    summary['source'] = source_text[0] if source_text else ''
    summary['firing'] = (
        None
        if firing is None
        else {
            'motor': firing.motor,
            'propellant': firing.propellant,
            'grain_temperature': firing.grain_temperature,
            'scenario': firing.scenario,
        }
    )
    summary['l_star'] = None
    if motor and math.isfinite(grain_temperature):
        from srm_analysis.errors import AnalysisReferenceError
        from srm_analysis.modes import l_star_history

        try:
            ls = l_star_history(motor, propellant or None, grain_temperature=grain_temperature)
            summary['l_star'] = {k: v for k, v in ls.items() if k not in ('t', 'l_star')}
        except AnalysisReferenceError as exc:
            notes2.append(str(exc))
    summary['notes'] = notes + notes2
    summary['notices'] = notices[:200]
    if damaged:
        from srm_stand.bag_io import bag_origin_ns

        origin = bag_origin_ns(path)
        summary['damaged'] = [s.as_dict(origin) for s in damaged]
    return summary


def _num(v: Any, fmt: str = '.4g', unit: str = '') -> str:
    """``v`` formatted, or ``unknown`` (never ``nan`` in text output)."""
    try:
        x = float(v)
    except (TypeError, ValueError):
        return 'unknown'
    if not math.isfinite(x):
        return 'unknown'
    return f'{x:{fmt}}' + (f' {unit}' if unit else '')


_KIND_TEXT = {
    'axial': 'axial mode k={k} ({fk} Hz predicted)',
    'bulk': 'bulk / L* oscillation (non-acoustic: below the first axial mode)',
    'unidentified': 'not an axial mode (between predicted modes)',
    'unknown': 'mode unknown (no predicted modes)',
}


def _kind(e: dict[str, Any]) -> str:
    kind = e.get('mode_kind') or 'unknown'
    return _KIND_TEXT.get(kind, kind).format(
        k=e.get('nearest_mode'), fk=_num(e.get('nearest_mode_frequency'), '.1f')
    )


def unanalysed_sensors(summary: dict[str, Any]) -> list[str]:
    """Sensors of a summary that could not be analysed (``'id: reason'``)."""
    return [
        f'{sid}: {s.get("status", "")}'
        for sid, s in summary.get('sensors', {}).items()
        if not str(s.get('status', 'analysed')).startswith('analysed')
    ]


def _text(summary: dict[str, Any]) -> str:
    lines = [f'bag: {summary["bag"]}']
    f = summary.get('firing')
    if f:
        lines.append(
            f'firing: {f["scenario"] or "unknown"} motor {f["motor"] or "unknown"} propellant '
            f'{f["propellant"] or "unknown"} T_i {_num(f["grain_temperature"], "g", "K")}'
        )
    src = summary.get('source')
    if src:
        lines.append(f'source: {src}')
    ref = summary['reference']
    lines.append(f'reference: {ref["kind"] + " (" + ref["description"] + ")" if ref else "none"}')
    modes = summary['predicted_modes']
    lines.append(
        'predicted axial modes: '
        + (', '.join(f'{m:.1f}' for m in modes) + ' Hz' if modes else 'none (motor unknown)')
    )
    ls = summary.get('l_star')
    if ls:
        lines.append(
            f'L* = V_free / A_t: {ls["initial"]:.3g} m at ignition to {ls["final"]:.3g} m at burnout; '
            f'paper: L* < 150 (read in inches: {ls["paper_limit"]:.3g} m): {ls["remark"]}'
            + (f' (below until {ls["below_limit_until"]:.2f} s)' if ls.get('below_limit_until') else '')
        )
    for sid, s in summary['sensors'].items():
        status = s.get('status', 'analysed')
        if not str(status).startswith('analysed'):
            lines.append(f'sensor {sid}: NOT ANALYSED ({status.removeprefix("not analysed: ")})')
            continue
        st = s.get('settings') or {}
        lines.append(
            f'sensor {sid}: {len(s["events"])} event(s); '
            f'max p2p/mean {_num(s["max_amplitude_ratio"], ".4f")} '
            f'at {_num(s["max_amplitude_ratio_time"], ".3f", "s")} '
            f'({_num(s["max_amplitude_ratio_frequency"], ".1f", "Hz")}); '
            f'max DC shift {_num(s["max_dc_shift_relative"], "+.4f")} '
            f'({_num(s["max_dc_shift"], "+.4g", "Pa")})'
        )
        lines.append(
            f'  analysed at {_num(s.get("sample_rate"), "g", "Hz")}: window '
            f'{_num(st.get("window_duration"), ".4g")} s ({st.get("window_length")} samples, '
            f'{_num(st.get("bin_spacing"), ".3g")} Hz bins), hop {_num(st.get("hop_duration"), ".4g")} s'
        )
        for e in s['events']:
            edges = 'envelope' if e.get('edge_method') == 'envelope' else 'frames'
            lines.append(
                f'  event {e["event_id"]}: {e["level_name"]:<9} '
                f'{_num(e["start"], "7.3f")}-{_num(e["end"], "7.3f")} s '
                f'({edges}, p2p/mean {_num(e.get("edge_threshold"), "g")})  peak p2p/mean '
                f'{_num(e["peak_amplitude_ratio"], ".4f")} at {_num(e["peak_frequency"], ".1f", "Hz")} '
                f'(median {_num(e["median_frequency"], ".1f", "Hz")}): {_kind(e)}'
            )
            lines.append(
                f'    growth {_num(e.get("growth_rate"), ".1f", "1/s")}, '
                f'decay {_num(e.get("decay_rate"), ".1f", "1/s")}, '
                f'limit cycle p2p/mean {_num(e.get("limit_amplitude_ratio"), ".4f")}, frequency drift '
                f'{_num(e.get("frequency_drift"), "+.2f", "Hz/s")}; max DC shift '
                f'{_num(e["max_dc_shift_relative"], "+.4f")} ({_num(e["max_dc_shift"], "+.4g", "Pa")})'
            )
            for note in e.get('notes') or []:
                lines.append(f'    note: {note}')
        for tr in s.get('mode_tracks') or []:
            if tr.get('mode_kind') == 'bulk' and tr['end'] - tr['start'] >= 0.1:
                lines.append(
                    f'  mode track {_num(tr["start"], ".3f")}-{_num(tr["end"], ".3f")} s at '
                    f'{_num(tr["mean_frequency"], ".1f", "Hz")}: bulk / L* oscillation'
                )
        c = s['counts']
        issues = {
            k: v
            for k, v in c.items()
            if k in ('gaps', 'invalid_samples', 'duplicates', 'rate_changes', 'new_records') and v
        }
        if issues:
            lines.append(f'  input issues: {issues}')
        for note in s.get('notes') or []:
            lines.append(f'  note: {note}')
    shown: set[str] = set()
    extra = [
        n
        for n in (summary.get('notes') or []) + (summary.get('notices') or [])
        if not (n in shown or shown.add(n))
    ]
    for s in summary['sensors'].values():
        extra = [n for n in extra if n not in (s.get('notes') or [])]
    for n in extra[:20]:
        lines.append(f'notice: {n}')
    if len(extra) > 20:
        lines.append(f'notice: ... {len(extra) - 20} more (see --json)')
    return '\n'.join(lines)


def jsonable(obj: Any) -> Any:
    """``obj`` with numpy scalars as Python numbers and non-finite floats as None (JSON)."""
    if isinstance(obj, dict):
        return {k: jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, float | np.floating):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def expand_bags(paths: Sequence[str | Path]) -> list[Path]:
    """The bags the command's arguments name: a bag (directory or file) is itself; another
    directory is searched for bags with :func:`srm_analysis.report.find_runs`.

    Raises
    ------
    ReportError
        A directory that is not a bag holds no bag.
    """
    from srm_analysis.report import find_runs

    bags: list[Path] = []
    for p in map(Path, paths):
        # a missing path or a file goes to analyze_bag, which names the problem ('bag not found')
        bags += find_runs([p]) if p.is_dir() else [p]
    return bags


def _analyze_one(path: str, options: dict[str, Any], progress: bool) -> dict[str, Any]:
    """One bag (in a worker process when parallel): its summary, or ``{'bag', 'error'}``."""
    from srm_stand.errors import SrmStandError

    try:
        return analyze_bag(path, progress=progress, **options)
    except (AnalysisError, SrmStandError, ValueError) as exc:
        return {'bag': path, 'error': str(exc)}
    except Exception as exc:  # one bad bag must not lose the others' results
        return {'bag': path, 'error': f'{path}: {type(exc).__name__}: {exc}'.splitlines()[0]}


def analyze_bags(
    paths: Sequence[str | Path], *, jobs: int = 0, progress: bool = False, **options: Any
) -> dict[str, dict[str, Any]]:
    """Summaries of several bags, keyed by bag path (argument order), analysed in ``jobs``
    processes (0: all cores; 1: in this process). A bag that fails gives ``{'bag', 'error'}``.

    ``options`` are :func:`analyze_bag`'s keywords. ``progress``: tqdm bars on stderr (over
    bags; over blocks too when in this process).
    """
    names = [str(p) for p in paths]
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(names)))
    results: dict[str, dict[str, Any]] = {}
    if progress:
        from tqdm import tqdm
    if jobs == 1:
        outer = (
            tqdm(total=len(names), desc='bags', unit='bag', file=sys.stderr)
            if progress and len(names) > 1
            else None
        )
        for name in names:
            results[name] = _analyze_one(name, options, progress)
            if outer is not None:
                outer.update(1)
        if outer is not None:
            outer.close()
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            # every worker is started (forked) before the bar's monitor thread exists
            futures = {pool.submit(_analyze_one, name, options, False): name for name in names}
            done = as_completed(futures)
            if progress:
                done = tqdm(done, total=len(futures), desc='bags', unit='bag', file=sys.stderr)
            for fut in done:
                results[futures[fut]] = fut.result()
    return {name: results[name] for name in names}


def _convert(name: str, value: Any, kind: type) -> Any:
    """``value`` (YAML-parsed, or text such as ``'2e7'``) as parameter ``name``'s int or float.

    Raises
    ------
    AnalysisError
        Not a number, or not an integer for an integer parameter; names the parameter.
    """
    if kind not in (int, float):
        return value
    try:
        if isinstance(value, bool):
            raise TypeError
        number = float(value)
        if kind is int:
            if not number.is_integer():
                raise ValueError
            return int(number)
        return number
    except (TypeError, ValueError, OverflowError):
        raise AnalysisError(f'analysis parameter {name}: expected {kind.__name__}, got {value!r}') from None


def analyze_main(argv: Sequence[str] | None = None) -> int:
    """``srm analyze BAG [BAG ...] [--json] [-o FILE] [-j N] [--quiet]``: offline instability analysis.

    One bag: its summary (text, or JSON with ``--json`` / ``-o``). Several bags or a directory
    of bags: the text summaries one after the other, or one JSON object keyed by bag path
    (a bag that failed: ``{"bag": ..., "error": ...}``, and exit status 1).
    """
    parser = argparse.ArgumentParser(prog='srm analyze', description=analyze_main.__doc__)
    parser.add_argument('bags', nargs='+', type=Path, metavar='BAG', help='bags, or directories holding bags')
    parser.add_argument('--json', action='store_true', help='print the summary as JSON')
    parser.add_argument('-o', '--output', type=Path, help='write the summary (JSON) to FILE')
    parser.add_argument(
        '-j', '--jobs', type=int, default=0, help='parallel processes for several bags (default: all cores)'
    )
    parser.add_argument('-q', '--quiet', action='store_true', help='no progress bars')
    parser.add_argument(
        '--params-file', type=Path, help='ROS params file of the node (config/analysis_node.yaml format)'
    )
    parser.add_argument(
        '--set',
        action='append',
        default=[],
        metavar='NAME=VALUE',
        help='override one analysis parameter (repeatable)',
    )
    parser.add_argument('--reference', choices=('model', 'bag', 'none'), default=None)
    parser.add_argument('--reference-bag', default=None)
    parser.add_argument('--motor', default='')
    parser.add_argument('--propellant', default='')
    parser.add_argument('--grain-temperature', type=float, default=math.nan, help='K')
    parser.add_argument('--topic', help='pressure topic (default: the only pressure-like one)')
    parser.add_argument(
        '--sample-rate',
        type=float,
        default=None,
        help='Hz, for standard-message topics (default: from stamps)',
    )
    parser.add_argument(
        '--pressure-unit',
        '--unit',
        dest='unit',
        default='Pa',
        help='unit of a std_msgs Float64/Float32MultiArray/Float64MultiArray pressure topic: Pa (default), '
        'kPa, MPa, bar, psi (FluidPressure is Pa)',
    )
    parser.add_argument(
        '--no-plausibility',
        action='store_true',
        help='analyse such a topic even if its peak is implausible for the unit (outside 1 kPa..60 MPa)',
    )
    parser.add_argument(
        '--chunk',
        type=float,
        default=None,
        help='merge contiguous blocks up to this, s (default: 64 hops; 0: off)',
    )
    parser.add_argument(
        '--skip-damaged',
        action='store_true',
        help='analyse around damaged chunks (each is a gap, listed in the summary) instead of stopping',
    )
    args = parser.parse_args(argv)
    show = not args.quiet and sys.stderr.isatty()
    try:
        if args.jobs < 0:
            raise AnalysisError(f'--jobs must be >= 0 (0: all cores), got {args.jobs}')
        params: dict[str, Any] = load_params_file(args.params_file) if args.params_file else {}
        for item in args.set:
            name, sep, value = item.partition('=')
            if not sep:
                raise AnalysisError(f'--set {item!r}: expected NAME=VALUE')
            if name.strip() not in _SETTABLE:
                raise AnalysisError(f'unknown analysis parameter(s): {name.strip()}')
            params[name.strip()] = yaml.safe_load(value)
        names = {f.name for f in fields(AnalysisConfig)}
        cfg_values = {k: v for k, v in params.items() if k in names}
        types = {f.name: type(getattr(AnalysisConfig(), f.name)) for f in fields(AnalysisConfig)}
        cfg_values = {k: _convert(k, v, types[k]) for k, v in cfg_values.items()}
        config = AnalysisConfig.from_mapping(cfg_values)
        options = {
            'config': config,
            'reference': args.reference or params.get('reference', 'model'),
            'reference_bag': args.reference_bag or params.get('reference_bag', ''),
            'reference_sensor': params.get('reference_sensor', ''),
            'motor': args.motor or params.get('motor', ''),
            'propellant': args.propellant or params.get('propellant', ''),
            'grain_temperature': (
                args.grain_temperature
                if math.isfinite(args.grain_temperature)
                else _convert('grain_temperature', params.get('grain_temperature', math.nan), float)
            ),
            'chunk': args.chunk,
            'topic': args.topic,
            'sample_rate': args.sample_rate,
            'unit': args.unit,
            'plausibility': not args.no_plausibility,
            'skip_damaged': args.skip_damaged,
        }
        bags = expand_bags(args.bags)
        single = len(args.bags) == 1 and bags == args.bags  # one bag named directly: its own format
        if single:
            summary = analyze_bag(bags[0], progress=show, **options)
    except Exception as exc:
        from srm_stand.errors import SrmStandError

        if isinstance(exc, AnalysisError | SrmStandError | ValueError):
            print(f'srm analyze: {exc}', file=sys.stderr)
            return 1
        raise
    if single:
        data = jsonable(summary)
        if args.output:
            args.output.write_text(json.dumps(data, indent=1) + '\n')
        if args.json:
            print(json.dumps(data, indent=1))
        elif not args.output:
            print(_text(summary))
        bad = unanalysed_sensors(summary)
        for b in bad:
            print(f'srm analyze: {summary["bag"]}: sensor {b}', file=sys.stderr)
        return 1 if bad else 0
    results = analyze_bags(bags, jobs=args.jobs, progress=show, **options)
    status = 0
    for res in results.values():
        if 'error' in res:
            print(f'srm analyze: {res["error"]}', file=sys.stderr)
            status = 1
        else:
            for b in unanalysed_sensors(res):
                print(f'srm analyze: {res["bag"]}: sensor {b}', file=sys.stderr)
                status = 1
    data = jsonable(results)
    if args.output:
        args.output.write_text(json.dumps(data, indent=1) + '\n')
    if args.json:
        print(json.dumps(data, indent=1))
    elif not args.output:
        print('\n\n'.join(_text(r) for r in results.values() if 'error' not in r))
    return status


if __name__ == '__main__':
    sys.exit(analyze_main())
