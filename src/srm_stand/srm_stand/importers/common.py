"""Shared pieces of the DAQ importers: units, uniform-time and NaN checks, plausibility.

Every check raises :class:`srm_stand.errors.DaqImportError` with one line naming the file
and the line (text tables), channel (TDMS) or topic and message (bags) at fault.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from srm_stand.errors import DaqImportError

__all__ = [
    'FORCE_UNITS',
    'MIN_PRESSURE_RATE',
    'PLAUSIBLE_PA',
    'PRESSURE_UNITS',
    'TIME_UNITS',
    'ImportOptions',
    'check_nan_runs',
    'check_plausible_pressure',
    'check_plausible_rate',
    'force_factor',
    'pressure_factor',
    'split_header_unit',
    'uniform_rate',
]

#: Pa per unit. psi = 6894.757293168 Pa (NIST SP 811, lbf/in^2); bar = 1e5 Pa exactly.
PRESSURE_UNITS: dict[str, float] = {
    'Pa': 1.0, 'kPa': 1e3, 'MPa': 1e6, 'bar': 1e5, 'psi': 6894.757293168,
}
#: N per unit. lbf = 4.4482216152605 N (NIST SP 811).
FORCE_UNITS: dict[str, float] = {'N': 1.0, 'kN': 1e3, 'lbf': 4.4482216152605}

#: Plausible range of max |p| of a motor record, Pa: below 1 kPa the unit is almost surely
#: wrong (MPa values read as Pa); above 60 MPa too (SRM chambers run at 1-30 MPa; the
#: paper's DB motors below about 20 MPa, high-pressure tactical motors reach 40 MPa): a
#: psi-labelled column holding kPa is 6.9 times too high. `--no-plausibility` skips it.
PLAUSIBLE_PA = (1e3, 6e7)
#: Lowest plausible rate of a chamber-pressure record, Hz: piezoelectric transducers are
#: sampled at 5-200 kHz; below 1 kHz the time unit is almost surely wrong (milliseconds
#: read as seconds). `--allow-low-rate` accepts it.
MIN_PRESSURE_RATE = 1000.0
#: seconds per time unit (``--time-unit``, header units)
TIME_UNITS: dict[str, float] = {'s': 1.0, 'ms': 1e-3, 'us': 1e-6, 'µs': 1e-6, 'ns': 1e-9, 'min': 60.0}


@dataclass(slots=True)
class ImportOptions:
    """What the user told ``srm import`` (see :func:`srm_stand.daq_import.main`)."""

    pressure: tuple[str, ...] = ()
    thrust: str | None = None
    time_column: str | None = None
    sample_rate: float | None = None
    unit: str | None = None
    thrust_unit: str | None = None
    topic: str | None = None
    thrust_topic: str | None = None
    sensor_id: str | None = None
    frame_id: str = ''
    time_tolerance: float = 0.05
    max_nan_run: int = 3
    plausibility: bool = True
    t0: float | None = None
    time_unit: str | None = None
    allow_low_rate: bool = False
    notes: list[str] = field(default_factory=list)  # what the readers had to assume (printed)


def _lookup(table: dict[str, float], unit: str, kind: str, where: str) -> float:
    for name, factor in table.items():
        if name.lower() == unit.strip().lower():
            return factor
    raise DaqImportError(f'{where}: unknown {kind} unit {unit!r} (use one of {", ".join(table)})')


def pressure_factor(unit: str, where: str) -> float:
    """Pa per ``unit`` (case-insensitive), or DaqImportError naming ``where``."""
    return _lookup(PRESSURE_UNITS, unit, 'pressure', where)


def force_factor(unit: str, where: str) -> float:
    """N per ``unit`` (case-insensitive), or DaqImportError naming ``where``."""
    return _lookup(FORCE_UNITS, unit, 'force', where)


def canonical_unit(unit: str) -> str:
    """The spelling of ``unit`` used in the tables above (``mpa`` -> ``MPa``), else as given."""
    for name in (*PRESSURE_UNITS, *FORCE_UNITS, *TIME_UNITS):
        if name.lower() == unit.strip().lower():
            return name
    return unit.strip()


_UNIT_RE = re.compile(r'^\s*(?P<name>.*?)\s*[\[(](?P<unit>[^\])]*)[\])]\s*$')
_IN_RE = re.compile(r'^\s*(?P<name>.*?)\s+in\s+(?P<unit>\S+)\s*$', re.IGNORECASE)


def _known_unit(unit: str) -> bool:
    u = unit.strip().lower()
    return any(u == k.lower() for k in (*PRESSURE_UNITS, *FORCE_UNITS, *TIME_UNITS))


def split_header_unit(header: str) -> tuple[str, str | None]:
    """Name and unit of a column header; no unit -> None.

    ``'p_head [MPa]'``, ``'p_head (MPa)'`` (any unit text), ``'p_head in MPa'``,
    ``'p_head_MPa'`` / ``'time_ms'`` (an underscore suffix that is a known pressure, force or
    time unit: ``p_head`` stays a name) all give ``('p_head', 'MPa')`` etc.
    """
    match = _UNIT_RE.match(header)
    if match:
        return match.group('name'), match.group('unit').strip()
    match = _IN_RE.match(header)
    if match and _known_unit(match.group('unit')):
        return match.group('name'), match.group('unit').strip()
    name, sep, suffix = header.strip().rpartition('_')
    if sep and name and _known_unit(suffix):
        return name, suffix
    return header.strip(), None


def uniform_rate(t: np.ndarray, *, where: str, tolerance: float, line_of: Callable[[int], int] | None = None,
                 what: str = 'line') -> float:
    """Sample rate, Hz, of strictly increasing, uniformly spaced times ``t`` (s).

    Parameters
    ----------
    t : numpy.ndarray
        Sample times, s.
    where : str
        File (and channel or topic) for error messages.
    tolerance : float
        Largest accepted deviation of one step from the mean step, as a fraction of it.
    line_of : callable, optional
        Maps a sample index to the line (or message) number reported in errors.

    Raises
    ------
    DaqImportError
        Fewer than 2 samples, time not increasing, or a step off by more than
        ``tolerance`` (the first offending line is named).
    """
    line_of = line_of or (lambda i: i)
    if len(t) < 2:
        raise DaqImportError(f'{where}: need at least 2 samples to know the sample rate')
    if not np.all(np.isfinite(t)):
        i = int(np.flatnonzero(~np.isfinite(t))[0])
        raise DaqImportError(f'{where}: {what} {line_of(i)}: time is not a number')
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise DaqImportError(f'{where}: {what} {line_of(i)}: time is not increasing '
                           f'({t[i - 1]:.9g} s then {t[i]:.9g} s)')
    period = (t[-1] - t[0]) / (len(t) - 1)
    off = np.flatnonzero(np.abs(dt - period) > tolerance * period)
    if off.size:
        i = int(off[0]) + 1
        raise DaqImportError(
            f'{where}: {what} {line_of(i)}: non-uniform time step {dt[i - 1]:.6g} s, expected '
            f'{period:.6g} s within {tolerance:.0%} (resample before importing)')
    return float(1.0 / period)


def check_nan_runs(x: np.ndarray, *, where: str, max_run: int, line_of: Callable[[int], int] | None = None,
                   what: str = 'line') -> None:
    """Reject runs of more than ``max_run`` consecutive NaN (isolated NaN are kept).

    Raises
    ------
    DaqImportError
        Naming the first line (or sample) of the first run that is too long.
    """
    line_of = line_of or (lambda i: i)
    nan = np.isnan(x)
    if not nan.any():
        return
    if nan.all():
        raise DaqImportError(f'{where}: every value is NaN or empty')
    edges = np.diff(np.concatenate(([0], nan.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)
    long = np.flatnonzero(ends - starts > max_run)
    if long.size:
        s, e = int(starts[long[0]]), int(ends[long[0]])
        raise DaqImportError(f'{where}: {what} {line_of(s)}: {e - s} consecutive NaN/empty values '
                           f'(more than {max_run} allowed)')


def check_plausible_rate(rate: float, *, where: str, how: str, options: ImportOptions) -> None:
    """Reject a pressure record below :data:`MIN_PRESSURE_RATE` unless ``--allow-low-rate``.

    ``how`` says where the rate came from (e.g. ``"time column 'time' in s"``).
    """
    if options.allow_low_rate or rate >= MIN_PRESSURE_RATE:
        return
    raise DaqImportError(
        f'{where}: implied sample rate {rate:.6g} Hz ({how}) is below {MIN_PRESSURE_RATE:g} Hz for a '
        f'piezoelectric chamber-pressure record; check the time unit (--time-unit ms or us) '
        f'or pass --allow-low-rate'
    )


def check_plausible_pressure(p_pa: np.ndarray, *, unit: str, where: str) -> None:
    """Reject a channel whose largest |p| (Pa) is outside :data:`PLAUSIBLE_PA`, with a hint."""
    peak = float(np.nanmax(np.abs(p_pa))) if np.isfinite(p_pa).any() else 0.0
    lo, hi = PLAUSIBLE_PA
    if lo <= peak <= hi:
        return
    raw = peak / PRESSURE_UNITS[canonical_unit(unit)]
    fits = [u for u, f in PRESSURE_UNITS.items() if 1e5 <= raw * f <= hi]
    hint = f'; did you mean --unit {fits[0]}?' if fits else ''
    raise DaqImportError(
        f'{where}: implausible pressure: peak {raw:.6g} {canonical_unit(unit)} = {peak:.6g} Pa, outside '
        f'{lo:.0e}..{hi:.0e} Pa for a motor record{hint} (or --no-plausibility)')
