"""CSV/TSV tables: a header line, an optional time column, pressure (and thrust) columns.

Dialects as LabVIEW, DEWESoft and spreadsheets write them:

* lines starting with ``#`` before the header are skipped (DAQ preambles);
* delimiter ``,``, ``;`` or tab (the one every sample line has the same number of), and a
  decimal comma (``0,5``) when the delimiter is not a comma;
* units from the header: ``p_head [MPa]``, ``p_head (kPa)``, ``p_head in bar``, or an
  underscore suffix that is a known unit (``p_kPa``, ``time_ms``); else ``--unit`` /
  ``--thrust-unit`` / ``--time-unit``;
* time in s, ms, us (``--time-unit`` when the header has none) or as ISO 8601 timestamps
  (``2024-05-14T12:00:00.000050``, UTC), which also give ``t0``;
* UTF-8 (a byte-order mark is fine); other 8-bit files are read as Latin-1 (said in the
  notes); binary or UTF-16 files are refused in one line.

Empty cells and ``nan`` are NaN. Line numbers in errors are 1-based file lines.
"""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np

from srm_stand.bag_io import Channel
from srm_stand.errors import DaqImportError
from srm_stand.importers.common import (
    TIME_UNITS,
    ImportOptions,
    canonical_unit,
    check_nan_runs,
    check_plausible_pressure,
    check_plausible_rate,
    force_factor,
    pressure_factor,
    split_header_unit,
    uniform_rate,
)

__all__ = ['read_table', 'read_text']

_TIME_NAMES = ('t', 'time', 'time_s', 'timestamp', 'zeit', 'datetime', 'date_time', 'temps', 'tiempo')
_THRUST_NAMES = ('thrust', 'force', 'f', 'load', 'load_cell', 'schub')
_DECIMAL_COMMA = re.compile(r'^[-+]?\d*,\d+([eE][-+]?\d+)?$')


def read_text(path: Path, options: ImportOptions | None = None) -> str:
    """The file's text: UTF-8 (BOM allowed), else Latin-1 (noted); binary refused in one line."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise DaqImportError(f'{path}: cannot read ({exc.strerror or exc})') from None
    nul = data.find(b'\x00', 0, 1 << 16)
    if nul >= 0:
        raise DaqImportError(
            f'{path}: not a text table (NUL byte at offset {nul}: binary or UTF-16); export it as CSV text'
        )
    try:
        return data.decode('utf-8-sig')
    except UnicodeDecodeError as exc:
        if options is not None:
            options.notes.append(f'{path}: not UTF-8 (byte {exc.start}): read as Latin-1')
        return data.decode('latin-1')


def _dialect(path: Path, lines: list[str]) -> tuple[str, bool]:
    """Delimiter and whether decimals are written with a comma."""
    if path.suffix.lower() == '.tsv':
        delim = '\t'
    else:
        delim = ','
        for cand in (';', '\t'):
            counts = {ln.count(cand) for ln in lines if ln.strip()}
            if len(counts) == 1 and counts != {0}:
                delim = cand
                break
        else:
            try:
                delim = csv.Sniffer().sniff('\n'.join(lines), delimiters=',;\t').delimiter
            except csv.Error:
                delim = ','
    comma = False
    if delim != ',':
        cells = [c.strip() for ln in lines[1:] for c in ln.split(delim) if c.strip()]
        comma = bool(cells) and sum(bool(_DECIMAL_COMMA.match(c)) for c in cells) >= 0.3 * len(cells)
    return delim, comma


def _iso_times(col: list[str]) -> np.ndarray | None:
    """ns since the epoch of ISO 8601 cells (UTC), or None if the cells are not timestamps."""
    first = col[0].strip()
    if not re.match(r'^\d{4}-\d{2}-\d{2}[T ]\d{2}:\d{2}', first):
        return None
    try:
        return np.array(
            [c.strip().rstrip('Z').replace(' ', 'T') for c in col], dtype='datetime64[ns]'
        ).astype(np.int64)
    except ValueError:
        return None


def read_table(path: Path, options: ImportOptions) -> list[Channel]:
    """Channels (pressure in Pa, thrust in N) of a CSV/TSV file.

    Raises
    ------
    DaqImportError
        Missing columns, wrong or unknown units, non-numeric cells, non-monotonic or
        non-uniform time, too long NaN runs, implausible pressures or rates (file and
        line or column named).
    """
    text = read_text(path, options)
    lines = text.splitlines()
    first = next((i for i, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith('#')), None)
    if first is None:
        raise DaqImportError(f'{path}: no header line')
    delim, decimal_comma = _dialect(path, lines[first : first + 20])
    header = [h.strip() for h in next(csv.reader([lines[first]], delimiter=delim))]
    names_units = [split_header_unit(h) for h in header]
    names = [n for n, _ in names_units]
    rows = [(i + 1, ln) for i, ln in enumerate(lines[first + 1 :], start=first + 1) if ln.strip()]
    if not rows:
        raise DaqImportError(f'{path}: no data line after the header (line {first + 1})')
    line_no = np.array([r[0] for r in rows])
    cells = list(csv.reader([r[1] for r in rows], delimiter=delim))
    for (ln, _), row in zip(rows, cells, strict=True):
        if len(row) != len(header):
            raise DaqImportError(f'{path}: line {ln}: {len(row)} fields, the header has {len(header)}')

    def column_index(name: str, role: str) -> int:
        for k, n in enumerate(names):
            if n == name or header[k] == name:
                return k
        raise DaqImportError(f'{path}: no {role} column {name!r} (columns: {", ".join(header)})')

    def raw(k: int) -> list[str]:
        return [row[k].strip() for row in cells]

    def values(k: int) -> np.ndarray:
        col = [c or 'nan' for c in raw(k)]
        if decimal_comma:
            col = [c.replace(',', '.') for c in col]
        try:
            return np.array(col, dtype=np.float64)
        except ValueError:
            for j, c in enumerate(col):
                try:
                    float(c)
                except ValueError:
                    raise DaqImportError(
                        f'{path}: line {line_no[j]}: column {header[k]!r}: not a number: {raw(k)[j]!r}'
                    ) from None
            raise

    def line_of(i: int) -> int:
        return int(line_no[i])

    # time
    t_idx = None
    if options.time_column:
        t_idx = column_index(options.time_column, 'time')
    else:
        t_idx = next((k for k, n in enumerate(names) if n.lower() in _TIME_NAMES), None)
    t0_ns = 0
    if t_idx is not None:
        t_where = f'{path}: time column {header[t_idx]!r}'
        iso = _iso_times(raw(t_idx))
        head_unit = names_units[t_idx][1]
        if iso is not None:
            t = (iso - iso[0]) * 1e-9
            t0_ns = int(iso[0])
            how = f'time column {header[t_idx]!r}, ISO timestamps'
        else:
            if (
                head_unit
                and options.time_unit
                and canonical_unit(head_unit) != canonical_unit(options.time_unit)
            ):
                raise DaqImportError(
                    f'{t_where}: header unit {head_unit} contradicts --time-unit {options.time_unit}'
                )
            t_unit = canonical_unit(head_unit or options.time_unit or 's')
            if t_unit not in TIME_UNITS:
                known = ', '.join(u for u in TIME_UNITS if u != 'µs')
                raise DaqImportError(f'{t_where}: unknown time unit {t_unit!r} (use {known})')
            t = values(t_idx) * TIME_UNITS[t_unit]
            t0_ns = round(t[0] * 1e9)
            how = f'time column {header[t_idx]!r} read in {t_unit}' + (
                '' if head_unit or options.time_unit else ' (no unit: --time-unit)'
            )
        rate = uniform_rate(t, where=str(path), tolerance=options.time_tolerance, line_of=line_of)
        if options.sample_rate and abs(rate - options.sample_rate) > 0.01 * options.sample_rate:
            raise DaqImportError(
                f'{path}: time column gives {rate:.6g} Hz, --sample-rate says {options.sample_rate:.6g} Hz'
            )
    elif options.sample_rate:
        rate = float(options.sample_rate)
        how = '--sample-rate'
    else:
        raise DaqImportError(f'{path}: no time column (t, time, ...) and no --sample-rate given')
    if options.t0 is not None:
        t0_ns = round(options.t0 * 1e9)

    # thrust
    th_idx = None
    if options.thrust:
        th_idx = column_index(options.thrust, 'thrust')
    else:
        th_idx = next((k for k, n in enumerate(names) if n.lower() in _THRUST_NAMES and k != t_idx), None)

    # pressure
    if options.pressure:
        p_idx = [column_index(n, 'pressure') for n in options.pressure]
    else:
        with_unit = [
            k
            for k, (n, u) in enumerate(names_units)
            if k not in (t_idx, th_idx) and u is not None and _is_pressure_unit(u)
        ]
        if with_unit:
            p_idx = with_unit
        elif options.unit:
            # every column but time and thrust, except those whose header unit is not a pressure one
            p_idx = [
                k
                for k, (_, u) in enumerate(names_units)
                if k not in (t_idx, th_idx) and (u is None or _is_pressure_unit(u))
            ]
        else:
            p_idx = []
        if not p_idx:
            unknown = [
                header[k]
                for k, (_, u) in enumerate(names_units)
                if u is not None and k not in (t_idx, th_idx)
            ]
            extra = f'; unrecognised units: {", ".join(map(repr, unknown))}' if unknown else ''
            raise DaqImportError(
                f'{path}: no pressure column (no header like "p_head [MPa]"; '
                f'name it with --pressure and give --unit{extra})'
            )

    channels = []
    for k in p_idx:
        name, head_unit = names_units[k]
        unit = _resolve_unit(path, header[k], head_unit, options.unit, pressure=True)
        where = f'{path}: column {header[k]!r}'
        p = values(k) * pressure_factor(unit, where)
        check_nan_runs(p, where=where, max_run=options.max_nan_run, line_of=line_of)
        if options.plausibility:
            check_plausible_pressure(p, unit=unit, where=where)
        check_plausible_rate(rate, where=where, how=how, options=options)
        sid = options.sensor_id if options.sensor_id and len(p_idx) == 1 else name
        channels.append(
            Channel(
                sensor_id=sid,
                frame_id=options.frame_id,
                quantity='pressure',
                unit='Pa',
                sample_rate=rate,
                t0_ns=t0_ns,
                samples=p,
            )
        )
    if th_idx is not None:
        name, head_unit = names_units[th_idx]
        unit = _resolve_unit(path, header[th_idx], head_unit, options.thrust_unit, pressure=False)
        where = f'{path}: column {header[th_idx]!r}'
        f = values(th_idx) * force_factor(unit, where)
        check_nan_runs(f, where=where, max_run=options.max_nan_run, line_of=line_of)
        channels.append(
            Channel(
                sensor_id='thrust',
                frame_id=options.frame_id,
                quantity='force',
                unit='N',
                sample_rate=rate,
                t0_ns=t0_ns,
                samples=f,
            )
        )
    if decimal_comma:
        options.notes.append(f'{path}: delimiter {delim!r} with decimal commas')
    return channels


def _is_pressure_unit(unit: str) -> bool:
    from srm_stand.importers.common import PRESSURE_UNITS

    return canonical_unit(unit) in PRESSURE_UNITS


def _resolve_unit(
    path: Path, column: str, header_unit: str | None, option_unit: str | None, *, pressure: bool
) -> str:
    kind, flag = ('pressure', '--unit') if pressure else ('force', '--thrust-unit')
    if header_unit and option_unit and canonical_unit(header_unit) != canonical_unit(option_unit):
        raise DaqImportError(
            f'{path}: column {column!r}: header unit {header_unit} contradicts {flag} {option_unit}'
        )
    unit = header_unit or option_unit
    if not unit:
        raise DaqImportError(f'{path}: column {column!r}: no {kind} unit in the header; give {flag}')
    return unit
