"""``srm import SOURCE -o BAG``: convert lab data into a canonical bag.

Sources: CSV/TSV tables (:mod:`srm_stand.importers.table`), NI TDMS
(:mod:`srm_stand.importers.tdms`), rosbag2 directories or ``.mcap``/``.db3`` files and
ROS 1 ``.bag`` files (:mod:`srm_stand.importers.bags`). The output is written with
:func:`srm_stand.bag_io.write_canonical_bag` into a temporary directory beside ``BAG``
and renamed at the end, so a failed import leaves nothing behind.

On a terminal, ``srm import`` shows a tqdm progress bar over its steps (read, check,
write) on stderr; ``--quiet``, or stderr not being a terminal, silences it.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import shutil
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from srm_stand.bag_io import Channel, FiringInfo, write_canonical_bag
from srm_stand.errors import BagError, DaqImportError
from srm_stand.importers.common import FORCE_UNITS, PRESSURE_UNITS, ImportOptions

__all__ = ['IMPORT_STEPS', 'clean_leftovers', 'detect_format', 'import_source', 'main']

FORMATS = ('auto', 'csv', 'tsv', 'tdms', 'rosbag2', 'rosbag1')
#: steps import_source announces through its ``progress`` callback (read, check, write)
IMPORT_STEPS = 3


def detect_format(source: Path) -> str:
    """``csv``/``tsv``/``tdms``/``rosbag2``/``rosbag1`` from the path; DaqImportError if unknown."""
    if not source.exists():
        raise DaqImportError(f'{source}: source not found')
    if source.is_dir():
        if (source / 'metadata.yaml').is_file():
            return 'rosbag2'
        raise DaqImportError(f'{source}: a directory without metadata.yaml is not a rosbag2 bag')
    suffix = source.suffix.lower()
    formats = {'.csv': 'csv', '.txt': 'csv', '.tsv': 'tsv', '.tdms': 'tdms', '.mcap': 'rosbag2',
               '.db3': 'rosbag2', '.bag': 'rosbag1'}
    if suffix not in formats:
        raise DaqImportError(f'{source}: unknown file type {suffix!r} (use --format)')
    return formats[suffix]


def import_source(source: str | Path, output: str | Path, options: ImportOptions | None = None, *,
                  fmt: str = 'auto', firing: FiringInfo | None = None, storage: str = 'mcap',
                  compress: bool = False, block_duration: float = 0.01,
                  progress: Callable[[str], None] | None = None,
                  damaged: list[Any] | None = None) -> Path:
    """Convert ``source`` into the canonical bag ``output``; returns ``output``.

    ``progress`` is called with the name of each step as it starts (``IMPORT_STEPS`` of them).

    ``damaged`` (bag sources): None, a damaged source raises DaqImportError naming the
    damaged span and pointing at ``srm verify`` / ``srm record --recover``; a list
    (``--skip-damaged``), damaged chunks are skipped and their spans appended: the missing
    samples are a gap in the output (a jump in ``first_index``, as a recorded gap), and the
    spans are noted in its ``/stand/firing`` description, so the imported bag keeps saying
    what its source lost.

    Raises
    ------
    DaqImportError
        Bad input (one line naming file and line, channel or topic); ``output`` is not
        created.
    """
    source, output = Path(source), Path(output)
    options = options or ImportOptions()
    if output.exists():
        raise DaqImportError(f'{output}: output already exists')
    if options.max_nan_run < 0:
        raise DaqImportError(f'--max-nan-run must be >= 0, got {options.max_nan_run}')
    if not 0 < options.time_tolerance < 1:
        raise DaqImportError(f'--time-tolerance must be in (0, 1), got {options.time_tolerance}')
    if options.sample_rate is not None and not options.sample_rate > 0:
        raise DaqImportError(f'--sample-rate must be > 0 Hz, got {options.sample_rate}')
    fmt = detect_format(source) if fmt == 'auto' else fmt
    if not source.exists():
        raise DaqImportError(f'{source}: source not found')
    step = progress or (lambda name: None)
    step(f'read {fmt}')
    found_firing = None
    if fmt in ('csv', 'tsv'):
        from srm_stand.importers.table import read_table

        channels = read_table(source, options)
    elif fmt == 'tdms':
        from srm_stand.importers.tdms import read_tdms

        channels = read_tdms(source, options)
    elif fmt in ('rosbag2', 'rosbag1'):
        from srm_stand.importers.bags import read_bag

        channels, found_firing = read_bag(source, options, damaged=damaged)
    else:
        raise DaqImportError(f'{source}: unknown format {fmt!r} (one of {", ".join(FORMATS[1:])})')
    step('check')
    _check_ids(source, channels)
    info = firing or found_firing or FiringInfo(description=f'imported from {source.name}')
    if damaged:
        from srm_stand.bag_io import bag_origin_ns

        origin = bag_origin_ns(source)
        lost = '; '.join(s.describe(origin) for s in damaged)
        info = dataclasses.replace(info, description=(
            f'{info.description} [source {source.name} damaged, skipped as gaps: {lost}]').strip())
    step(f'write {storage}')
    # The bag is written as TMP/NAME (so its storage file is NAME.mcap, as the finished bag's)
    # inside a hidden TMP = .NAME.importing-PID beside the target, then renamed.
    tmp = output.parent / f'.{output.name}.importing-{os.getpid()}'
    try:
        output.parent.mkdir(parents=True, exist_ok=True)
        clean_leftovers(output.parent)
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir()
        write_canonical_bag(tmp / output.name, channels, firing=info, storage=storage, compress=compress,
                            block_duration=block_duration)
        os.rename(tmp / output.name, output)   # atomic on one file system; fails if output appeared
    except (BagError, OSError) as exc:
        raise DaqImportError(f'{output}: cannot write bag ({exc})') from None
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return output


def clean_leftovers(directory: Path) -> list[Path]:
    """Remove ``.NAME.importing-PID`` directories of imports whose process is gone; returns them.

    A killed import (``kill -9``) leaves its hidden temporary directory behind; directory
    scans (``srm analyze DIR``, ``srm report DIR``) ignore hidden directories, and the next
    import into the same directory removes those of dead processes.
    """
    removed = []
    for p in directory.glob('.*.importing-*'):
        pid = p.name.rpartition('.importing-')[2]
        if not pid.isdigit() or int(pid) == os.getpid() or _alive(int(pid)):
            continue
        shutil.rmtree(p, ignore_errors=True)
        removed.append(p)
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _check_ids(source: Path, channels: Sequence[Channel]) -> None:
    seen: set[str] = set()
    for ch in channels:
        if ch.sensor_id in seen:
            raise DaqImportError(f'{source}: two channels named {ch.sensor_id!r} (rename with --sensor-id)')
        seen.add(ch.sensor_id)


def main(argv: Sequence[str] | None = None) -> int:
    """``srm import SOURCE -o BAG [options]``; returns 0, or 1 with a one-line error."""
    parser = argparse.ArgumentParser(
        prog='srm import', description='Convert CSV/TSV, NI TDMS, rosbag2 or ROS 1 bags into a canonical bag '
        '(pressure in Pa on /stand/pressure/block, thrust in N on /stand/thrust/block).')
    parser.add_argument('source', type=Path, help='CSV/TSV/TDMS file, rosbag2 dir/.mcap/.db3, or ROS 1 .bag')
    parser.add_argument('-o', '--output', type=Path, required=True, help='bag directory to create')
    parser.add_argument('--format', choices=FORMATS, default='auto')
    parser.add_argument('--pressure', action='append', default=[], metavar='NAME',
                        help='pressure column/channel (repeatable; default: by unit)')
    parser.add_argument('--unit', help=f'pressure unit ({", ".join(PRESSURE_UNITS)}) if not in the header')
    parser.add_argument('--thrust', metavar='NAME', help='thrust column/channel (default: "thrust"/"force")')
    parser.add_argument('--thrust-unit', help=f'thrust unit ({", ".join(FORCE_UNITS)})')
    parser.add_argument('--time-column', metavar='NAME', help='time column (default: t/time, in s or [ms])')
    parser.add_argument('--time-unit', choices=('s', 'ms', 'us', 'ns'),
                        help='unit of a time column whose header gives none (default s)')
    parser.add_argument('--allow-low-rate', action='store_true',
                        help='accept a pressure record sampled below 1 kHz')
    parser.add_argument('--sample-rate', type=float, metavar='HZ', help='rate when there is no time column')
    parser.add_argument('--topic', help='pressure topic of a bag (default: auto)')
    parser.add_argument('--thrust-topic', help='thrust topic of a bag (SampleBlock, WrenchStamped, Float64)')
    parser.add_argument('--sensor-id', help='sensor id of a single pressure channel')
    parser.add_argument('--frame-id', default='', help='frame_id (sensor location) of every channel')
    parser.add_argument('--time-tolerance', type=float, default=0.05,
                        help='accepted deviation of a time step from the mean step (fraction, default 0.05)')
    parser.add_argument('--max-nan-run', type=int, default=3,
                        help='longest accepted run of NaN/empty samples (default 3; isolated NaN are kept)')
    parser.add_argument('--no-plausibility', action='store_true', help='skip the pressure range check')
    parser.add_argument('--t0', type=float, help='acquisition time of the first sample, s since the epoch')
    parser.add_argument('--motor', default='')
    parser.add_argument('--propellant', default='')
    parser.add_argument('--grain-temperature', type=float, default=float('nan'), help='K')
    parser.add_argument('--scenario', default='')
    parser.add_argument('--description', default=None)
    parser.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap')
    parser.add_argument('--compress', action='store_true', help='zstd chunk compression (MCAP)')
    parser.add_argument('--block-duration', type=float, default=0.01, help='block length, s')
    parser.add_argument('--skip-damaged', action='store_true',
                        help='import around damaged chunks of a bag source (each a gap in the output)')
    parser.add_argument('-q', '--quiet', action='store_true', help='no progress bar')
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    options = ImportOptions(
        pressure=tuple(args.pressure), thrust=args.thrust, time_column=args.time_column,
        sample_rate=args.sample_rate, unit=args.unit, thrust_unit=args.thrust_unit, topic=args.topic,
        thrust_topic=args.thrust_topic, sensor_id=args.sensor_id, frame_id=args.frame_id,
        time_tolerance=args.time_tolerance, max_nan_run=args.max_nan_run,
        plausibility=not args.no_plausibility, t0=args.t0, time_unit=args.time_unit,
        allow_low_rate=args.allow_low_rate)
    firing = None
    if args.motor or args.propellant or args.scenario or args.description is not None:
        firing = FiringInfo(motor=args.motor, propellant=args.propellant,
                            grain_temperature=args.grain_temperature, scenario=args.scenario,
                            description=args.description if args.description is not None
                            else f'imported from {args.source.name}')
    bar = None
    if not args.quiet and sys.stderr.isatty():  # silent in pipes, logs and tests
        from tqdm import tqdm

        bar = tqdm(total=IMPORT_STEPS, desc=args.source.name, unit='step', leave=False, file=sys.stderr)

    def progress(name: str) -> None:
        if bar is not None:
            if bar.postfix:  # the previous step is done
                bar.update(1)
            bar.set_postfix_str(name)

    damaged: list[Any] | None = [] if args.skip_damaged else None
    try:
        out = import_source(args.source, args.output, options, fmt=args.format, firing=firing,
                            storage=args.storage, compress=args.compress, block_duration=args.block_duration,
                            progress=progress, damaged=damaged)
    except DaqImportError as exc:
        if bar is not None:
            bar.close()
        print(f'srm import: {exc}', file=sys.stderr)
        return 1
    if bar is not None:
        bar.update(1)
        bar.close()
    for note in dict.fromkeys(options.notes):
        print(f'note: {note}')
    if damaged:
        from srm_stand.bag_io import bag_origin_ns

        origin = bag_origin_ns(args.source)
        for span in damaged:
            print(f'DAMAGED, skipped (a gap in the output): {span.describe(origin)}')
    print(f'wrote {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
