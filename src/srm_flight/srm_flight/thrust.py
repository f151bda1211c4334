"""Thrust sources for the trajectory: canonical bags, CSV files, RASP ``.eng`` files.

Every source becomes a :class:`ThrustCurve`: thrust ``F`` (N) at times ``t`` (s) counted
from ignition, plus, when the thrust was derived from chamber pressure, the nozzle mass
flow ``mdot = p A_t / c*`` (kg/s). Ignition is the first sample at or above
``ignition_fraction`` of the peak thrust (the sample before it is kept, so the curve
starts near zero); burnout is the last sample at or above that level.

Sources
-------
bag directory
    ``thrust`` force channel of a canonical bag (``srm_stand.bag_io.read_channels``),
    block-averaged to ``rate`` (default 1 kHz, as the replay node's ``/stand/thrust``).
    Without a load cell, thrust is derived from the head-end pressure channel:
    ``F = C_F(p) p A_t`` and the nozzle mass flow (``p A_t / c*`` when choked) with C_F,
    A_t and c* of ``srm_stand.ballistics`` for the bag's motor (:func:`nozzle_from_motor`).
``.csv``
    Two columns: time s, thrust N (optional header line; ``#`` comments). Times may be
    negative (a DAQ export with t = 0 at the trigger and a pre-trigger record): every
    curve is re-based at ignition, so only the spacing matters. Text is UTF-8 (a BOM is
    accepted); a file that is not UTF-8 is read as Latin-1 with a warning (headers such as
    ``Schub [N]`` or ``µs`` from European DAQ exports); a binary file is an error.
``.eng``
    RASP engine file: ``;`` comments, one header line, then ``time thrust`` pairs (times
    from ignition, >= 0: a negative time is an error).

Validation: NaN or significantly negative samples (below ``-negative_fraction`` of the
peak) and time going backwards are one-line :class:`~srm_flight.errors.ThrustDataError`
naming the input; small negative samples (load-cell offset) are clipped to 0. Gaps in a
bag channel (missing blocks) are bridged linearly with a
:class:`~srm_flight.errors.ThrustDataWarning` up to ``max_gap`` and rejected beyond; time
steps longer than ``max_gap`` in a CSV are interpolated across with a warning. A record
that ends with the thrust still above 10 % of the peak is warned (no burnout).
"""

from __future__ import annotations

import bisect
import dataclasses
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from srm_flight.errors import ThrustDataError, ThrustDataWarning

__all__ = [
    'Nozzle',
    'ThrustCurve',
    'ThrustDamage',
    'ThrustTable',
    'condition_thrust',
    'load_thrust',
    'nozzle_from_motor',
    'synthetic_thrust',
]


@dataclass(frozen=True, slots=True)
class ThrustDamage:
    """Damaged bag data skipped in a thrust record (``load_thrust(..., damaged=[])``, ``srm fly
    --skip-damaged``).

    A damaged chunk of the bag is a hole in the thrust (or pressure) channel. A hole inside
    the record is bridged linearly, whatever its length; a hole at either end shortens the
    record. The flight is *complete* only when no hole falls inside the burn (ignition to
    burnout, with 50 ms margin) and the record is not cut while the motor still burns:
    then the bridged samples carry no thrust and the trajectory is unaffected.

    Attributes
    ----------
    spans : tuple of str
        Each damaged span as ``srm verify`` describes it (record time s, bytes, reason).
    in_burn : bool
        A hole falls inside the burn or cuts it: the impulse there is interpolated (or
        missing) and the flight is INCOMPLETE.
    bridged_s : float
        Time of the burn bridged linearly across damaged data, s.
    bridged_impulse : float
        Impulse over the bridged samples, N s (of the curve's total impulse).
    """

    spans: tuple[str, ...]
    in_burn: bool
    bridged_s: float
    bridged_impulse: float


@dataclass(frozen=True, slots=True)
class ThrustCurve:
    """Thrust history of one firing, from ignition.

    Attributes
    ----------
    t : ndarray
        Times, s, strictly increasing, ``t[0] = 0`` at ignition.
    F : ndarray
        Thrust, N, >= 0.
    source : str
        Input it came from (path), for messages.
    burnout_time : float
        Last time with thrust at or above the ignition threshold, s.
    mdot : ndarray or None
        Nozzle mass flow, kg/s, when derived from chamber pressure (c* route); None when
        the mass flow follows from thrust and specific impulse.
    note : str
        How the thrust was obtained (e.g. ``'C_F p A_t from p_head (srm_stand.ballistics ...)'``).
    """

    t: np.ndarray
    F: np.ndarray
    source: str
    burnout_time: float
    mdot: np.ndarray | None = None
    note: str = ''
    damage: ThrustDamage | None = None

    @property
    def total_impulse(self) -> float:
        """Integral of F dt, N s (trapezoid)."""
        return float(np.trapezoid(self.F, self.t))

    @property
    def peak(self) -> float:
        """Maximum thrust, N."""
        return float(np.max(self.F))


class ThrustTable:
    """Piecewise-linear thrust (and mass flow) lookup that can grow: offline and live use.

    Thrust is 0 before the first and after the last sample, and after ``cutoff`` (burnout
    declared). Appending samples (the live node) keeps earlier lookups unchanged.
    """

    def __init__(
        self,
        t: Sequence[float] = (),
        F: Sequence[float] = (),
        mdot: Sequence[float] | None = None,
    ) -> None:
        self.t: list[float] = [float(v) for v in t]
        self.F: list[float] = [float(v) for v in F]
        self.mdot: list[float] | None = None if mdot is None else [float(v) for v in mdot]
        self.cutoff = math.inf

    @classmethod
    def from_curve(cls, curve: ThrustCurve) -> ThrustTable:
        """Table of a whole :class:`ThrustCurve`, cut off at its burnout time."""
        table = cls(curve.t, curve.F, curve.mdot)
        table.cutoff = curve.burnout_time
        return table

    def append(self, t: float, F: float) -> None:
        """Add one sample (``t`` s after ignition, strictly after the last one; ``F`` N)."""
        self.t.append(float(t))
        self.F.append(float(F))

    @property
    def t_last(self) -> float:
        """Time of the last sample, s (-inf if empty)."""
        return self.t[-1] if self.t else -math.inf

    def at(self, t: float) -> tuple[float, float]:
        """``(F N, mdot kg/s or NaN)`` at time ``t`` s (linear between samples)."""
        ts = self.t
        if not ts or t < ts[0] or t > ts[-1] or t > self.cutoff:
            return 0.0, (0.0 if self.mdot is not None else math.nan)
        i = bisect.bisect_right(ts, t) - 1
        if i >= len(ts) - 1:
            return self.F[-1], (self.mdot[-1] if self.mdot is not None else math.nan)
        w = (t - ts[i]) / (ts[i + 1] - ts[i])
        F = self.F[i] + w * (self.F[i + 1] - self.F[i])
        if self.mdot is None:
            return F, math.nan
        return F, self.mdot[i] + w * (self.mdot[i + 1] - self.mdot[i])


# -- conditioning -----------------------------------------------------------------------------
def _bridge_nan(F: np.ndarray, dt: float, max_gap: float, name: str) -> np.ndarray:
    bad = ~np.isfinite(F)
    if not bad.any():
        return F
    if bad.all():
        raise ThrustDataError(f'{name}: every thrust sample is NaN')
    edges = np.flatnonzero(np.diff(np.concatenate([[0], bad.view(np.int8), [0]])))
    starts, stops = edges[::2], edges[1::2]
    longest = int(np.argmax(stops - starts))
    if (stops[longest] - starts[longest]) * dt > max_gap:
        raise ThrustDataError(
            f'{name}: gap of {(stops[longest] - starts[longest]) * dt * 1e3:.1f} ms in the thrust at '
            f't = {starts[longest] * dt:.4f} s exceeds max_gap {max_gap * 1e3:.0f} ms'
        )
    warnings.warn(
        ThrustDataWarning(
            f'{name}: {len(starts)} gap(s) in the thrust ({int(bad.sum())} samples, first at '
            f't = {starts[0] * dt:.4f} s) bridged linearly'
        ),
        stacklevel=3,
    )
    idx = np.arange(len(F))
    out = F.copy()
    out[bad] = np.interp(idx[bad], idx[~bad], F[~bad])
    return out


def condition_thrust(
    t: np.ndarray,
    F: np.ndarray,
    *,
    name: str,
    ignition_fraction: float = 0.02,
    negative_fraction: float = 0.02,
    max_gap: float = 0.05,
    check_gaps: bool = True,
    mdot: np.ndarray | None = None,
    note: str = '',
) -> ThrustCurve:
    """Validate a thrust record and cut it to ignition..burnout (see module docstring).

    Parameters
    ----------
    t, F : ndarray
        Times s and thrust N (NaN not allowed here: bridge bag gaps first).
    name : str
        Input name for messages.
    ignition_fraction : float
        Ignition/burnout threshold as a fraction of the peak thrust.
    negative_fraction : float
        Samples below ``-negative_fraction * peak`` are an error; smaller negatives are 0.
    max_gap : float
        Time steps longer than this, s, are reported as gaps (warning), when ``check_gaps``
        (off for RASP files, which are sparse by design).
    mdot : ndarray, optional
        Mass flow kg/s sampled with F.

    Raises
    ------
    ThrustDataError
        Empty, NaN, time not strictly increasing, significant negative thrust, no thrust.
    """
    t = np.asarray(t, float)
    F = np.asarray(F, float)
    if len(t) < 2 or len(F) != len(t):
        raise ThrustDataError(f'{name}: need at least 2 (time, thrust) samples, got {len(F)}')
    nan = np.flatnonzero(~np.isfinite(F) | ~np.isfinite(t))
    if len(nan):
        raise ThrustDataError(
            f'{name}: NaN/inf in sample {nan[0]} (t = {t[nan[0]]:g} s) and {len(nan) - 1} more'
        )
    back = np.flatnonzero(np.diff(t) <= 0)
    if len(back):
        k = back[0] + 1
        raise ThrustDataError(
            f'{name}: time goes backwards (or repeats) at sample {k}: {t[k]:g} s after {t[k - 1]:g} s'
        )
    peak = float(F.max())
    if peak <= 0.0:
        raise ThrustDataError(f'{name}: no positive thrust')
    neg = np.flatnonzero(-negative_fraction * peak > F)
    if len(neg):
        raise ThrustDataError(
            f'{name}: negative thrust {F[neg[0]]:.4g} N at t = {t[neg[0]]:g} s '
            f'(below -{negative_fraction:g} of the peak {peak:.4g} N)'
        )
    F = np.clip(F, 0.0, None)
    dt = np.diff(t)
    if check_gaps:
        gaps = np.flatnonzero(dt > max(max_gap, 10.0 * float(np.median(dt))))
        if len(gaps):
            warnings.warn(
                ThrustDataWarning(
                    f'{name}: {len(gaps)} gap(s) in the thrust time base, first {dt[gaps[0]] * 1e3:.1f} ms '
                    f'at t = {t[gaps[0]]:g} s: thrust interpolated linearly across'
                ),
                stacklevel=2,
            )
    above = np.flatnonzero(ignition_fraction * peak <= F)
    if F[-1] >= 0.1 * peak:
        # record cut before the tail-off: the thrust stops abruptly at the last sample
        warnings.warn(
            ThrustDataWarning(
                f'{name}: no burnout in the record: thrust still {F[-1]:.4g} N '
                f'({100 * F[-1] / peak:.0f} % of the peak) at its end t = {t[-1]:g} s, burnout taken there'
            ),
            stacklevel=2,
        )
    i0 = max(int(above[0]) - 1, 0)
    i1 = min(int(above[-1]) + 1, len(F) - 1)
    t0 = t[i0]
    sl = slice(i0, i1 + 1)
    return ThrustCurve(
        t=t[sl] - t0,
        F=F[sl],
        source=name,
        burnout_time=float(t[above[-1]] - t0),
        mdot=None if mdot is None else np.asarray(mdot, float)[sl],
        note=note,
    )


def _block_mean(x: np.ndarray, k: int) -> np.ndarray:
    n = len(x) // k
    return x[: n * k].reshape(n, k).mean(axis=1) if n else x[:0]


# -- nozzle (thrust from chamber pressure) ----------------------------------------------------
class Nozzle:
    """Nozzle of a srm_stand motor as ``srm_stand.ballistics`` models it (no model of its own).

    ``F = C_F(p) p A_t`` (:func:`srm_stand.ballistics.thrust_coefficient`) and the nozzle mass
    flow (:func:`srm_stand.ballistics.nozzle_mass_flow`: ``p A_t / c*`` when choked).

    Attributes
    ----------
    motor, propellant : srm_stand.ballistics.Motor, Propellant
        The motor file and its propellant's file.
    A_t : float
        Throat area, m^2.
    c_star : float
        Characteristic velocity, m/s (with its efficiency).
    source : str
        Where the values came from.
    """

    def __init__(self, motor: str) -> None:
        from srm_stand import ballistics

        self._b = ballistics
        self.motor = ballistics.load_motor(motor)
        self.propellant = ballistics.load_propellant(self.motor.propellant)
        self.A_t = self.motor.throat_area
        self.c_star = self.propellant.c_star
        self.source = f'motor {motor} (srm_stand.ballistics C_F and A_t)'

    def thrust_coefficient(self, p: np.ndarray) -> np.ndarray:
        """C_F at chamber pressure(s) ``p`` Pa, dimensionless (>= 0)."""
        # p <= 0 (before ignition, offset) overflows p_a/p to inf inside; C_F is clipped to 0 there
        with np.errstate(over='ignore'):
            return self._b.thrust_coefficient(self.motor, self.propellant, p=np.asarray(p, float))

    def thrust(self, p: np.ndarray) -> np.ndarray:
        """Thrust C_F p A_t, N, at chamber pressure(s) ``p`` Pa (negative pressures give 0)."""
        p = np.asarray(p, float)
        return np.clip(self.thrust_coefficient(p) * p * self.A_t, 0.0, None)

    def mass_flow(self, p: np.ndarray) -> np.ndarray:
        """Nozzle mass flow, kg/s, at chamber pressure(s) ``p`` Pa."""
        return self._b.nozzle_mass_flow(self.motor, self.propellant, p=np.asarray(p, float))


def nozzle_from_motor(motor: str = 'sprm01') -> Nozzle:
    """The :class:`Nozzle` of a srm_stand motor file (shipped stem or path).

    Raises
    ------
    ThrustDataError
        The motor or its propellant file is missing or malformed (one line naming the motor).
    """
    from srm_stand.errors import SrmStandError

    try:
        return Nozzle(motor)
    except SrmStandError as exc:
        raise ThrustDataError(
            f'motor {motor!r}: srm_stand.ballistics cannot build its nozzle ({exc})'
        ) from None


# -- readers ------------------------------------------------------------------------------------
def _read_text(path: Path) -> str:
    """Text of a thrust file: UTF-8, else Latin-1 with a warning; binary files rejected."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ThrustDataError(f'{path}: cannot read ({exc.strerror})') from None
    if b'\x00' in raw[:65536]:
        raise ThrustDataError(f'{path}: binary file (NUL bytes), not a text thrust file')
    try:
        return raw.decode('utf-8-sig')
    except UnicodeDecodeError as exc:
        warnings.warn(
            ThrustDataWarning(
                f'{path}: not UTF-8 (byte 0x{raw[exc.start]:02x} at offset {exc.start}): read as Latin-1'
            ),
            stacklevel=3,
        )
        return raw.decode('latin-1')


def _read_csv(path: Path) -> tuple[np.ndarray, np.ndarray]:
    rows: list[tuple[float, float]] = []
    for lineno, line in enumerate(_read_text(path).splitlines(), 1):
        s = line.split('#', 1)[0].strip()
        if not s:
            continue
        parts = [p.strip() for p in s.replace(';', ',').split(',')]
        if len(parts) < 2:
            raise ThrustDataError(f'{path}:{lineno}: expected two columns (time s, thrust N)')
        try:
            rows.append((float(parts[0]), float(parts[1])))
        except ValueError:
            if rows:
                raise ThrustDataError(f'{path}:{lineno}: not a number: {s[:40]!r}') from None
            continue  # header line
    if not rows:
        raise ThrustDataError(f'{path}: no (time, thrust) rows')
    arr = np.asarray(rows)
    return arr[:, 0], arr[:, 1]


def _read_eng(path: Path) -> tuple[np.ndarray, np.ndarray]:
    lines = [ln.split(';', 1)[0].strip() for ln in _read_text(path).splitlines()]
    lines = [ln for ln in lines if ln]
    if len(lines) < 2:
        raise ThrustDataError(f'{path}: RASP file needs a header line and data points')
    rows = []
    for k, ln in enumerate(lines[1:], 2):
        parts = ln.split()
        try:
            rows.append((float(parts[0]), float(parts[1])))
        except (ValueError, IndexError):
            raise ThrustDataError(f'{path}: RASP data line {k} is not "time thrust": {ln[:40]!r}') from None
    arr = np.asarray(rows)
    t, F = arr[:, 0], arr[:, 1]
    if t[0] < 0.0:
        raise ThrustDataError(f'{path}: RASP time {t[0]:g} s < 0 (times count from ignition, >= 0)')
    if t[0] > 0.0:  # RASP files start implicitly at (0, 0)
        t, F = np.concatenate([[0.0], t]), np.concatenate([[0.0], F])
    return t, F


def _damage_mask(ch: Any, spans: Sequence[Any]) -> np.ndarray:
    """Samples of ``ch`` inside the NaN gaps that damaged chunks left (a gap within 50 ms of a
    damaged span's record-time bounds; other gaps are the recording's own)."""
    mask = np.zeros(len(ch.samples), dtype=bool)
    tol = 50_000_000
    for index, missing in ch.gaps:
        a = ch.t0_ns + round((index - ch.first_index) * 1e9 / ch.sample_rate)
        b = a + round(missing * 1e9 / ch.sample_rate)
        for sp in spans:
            lo = -math.inf if sp.start_ns is None else sp.start_ns - tol
            hi = math.inf if sp.end_ns is None else sp.end_ns + tol
            if a <= hi and b >= lo:
                k = index - ch.first_index
                mask[k:k + missing] = True
                break
    return mask


def _bridge_damage(ch: Any, spans: Sequence[Any]) -> tuple[np.ndarray, np.ndarray]:
    """Samples with the damaged gaps bridged linearly (any length), and their mask."""
    x = np.asarray(ch.samples, float)
    mask = _damage_mask(ch, spans)
    if mask.any():
        good = ~mask & np.isfinite(x)
        if not good.any():
            raise ThrustDataError(f'{ch.sensor_id!r}: every sample is damaged')
        idx = np.arange(len(x))
        x = x.copy()
        x[mask] = np.interp(idx[mask], idx[good], x[good])
    return x, mask


def _assess_damage(ch: Any, spans: Sequence[Any], mask: np.ndarray, F: np.ndarray, *, k: int,
                   ignition_fraction: float, origin_ns: int | None) -> ThrustDamage:
    """Whether the skipped damaged data falls inside the burn (see :class:`ThrustDamage`)."""
    dt = k / ch.sample_rate
    lost = _block_mean(mask.astype(float), k) > 0
    peak = float(np.nanmax(F)) if len(F) else 0.0
    above = np.flatnonzero(ignition_fraction * peak <= F) if peak > 0 else np.array([], int)
    in_burn, bridged = False, np.zeros(len(F), dtype=bool)
    if len(above):
        burn = np.zeros(len(F), dtype=bool)
        m = max(1, round(0.05 / dt))
        burn[max(0, above[0] - m):above[-1] + m + 1] = True
        bridged = lost & burn
        in_burn = bool(bridged.any())
        t_start = ch.t0_ns
        t_end = ch.t0_ns + round(len(ch.samples) * 1e9 / ch.sample_rate)
        for sp in spans:   # a hole at either end of the record while the motor burns there
            if sp.start_ns is None or sp.start_ns >= t_end - 50_000_000:
                in_burn |= bool(F[-1] >= ignition_fraction * peak)
            if sp.end_ns is None or sp.end_ns <= t_start + 50_000_000:
                in_burn |= bool(F[0] >= ignition_fraction * peak)
    return ThrustDamage(spans=tuple(sp.describe(origin_ns) for sp in spans), in_burn=in_burn,
                        bridged_s=float(bridged.sum() * dt), bridged_impulse=float(F[bridged].sum() * dt))


def _read_bag(
    path: Path, *, rate: float, max_gap: float, motor: str | None, name: str, ignition_fraction: float,
    damaged: list[Any] | None = None,
) -> ThrustCurve:
    from srm_stand.bag_io import bag_origin_ns, read_channels, read_firing_info

    channels = read_channels(path, damaged=damaged)
    force = [c for c in channels.values() if c.quantity == 'force']
    pressure = [c for c in channels.values() if c.quantity == 'pressure']
    spans = list(damaged or ())
    if force:
        ch = channels['thrust'] if 'thrust' in channels else force[0]
        k = max(1, round(ch.sample_rate / rate))
        x, mask = _bridge_damage(ch, spans)
        F = _bridge_nan(x, 1.0 / ch.sample_rate, max_gap, f'{name} channel {ch.sensor_id!r}')
        Fb = _block_mean(F, k)
        t = (np.arange(len(Fb)) + 0.5) * k / ch.sample_rate
        curve = condition_thrust(
            t,
            Fb,
            name=name,
            ignition_fraction=ignition_fraction,
            max_gap=max_gap,
            note=f'load cell {ch.sensor_id!r}, {k}-sample block mean',
        )
        if damaged is None:
            return curve
        damage = _assess_damage(ch, spans, mask, Fb, k=k, ignition_fraction=ignition_fraction,
                                origin_ns=bag_origin_ns(path))
        return dataclasses.replace(curve, damage=damage)
    if not pressure:
        raise ThrustDataError(f'{name}: bag has neither a force nor a pressure channel')
    ch = channels['p_head'] if 'p_head' in channels else pressure[0]
    if motor is None:
        info = read_firing_info(path, skip_damaged=damaged is not None)
        motor = info.motor if info is not None and info.motor else 'sprm01'
    noz = nozzle_from_motor(motor)
    k = max(1, round(ch.sample_rate / rate))
    x, mask = _bridge_damage(ch, spans)
    p = _block_mean(_bridge_nan(x, 1.0 / ch.sample_rate, max_gap, f'{name} channel {ch.sensor_id!r}'), k)
    t = (np.arange(len(p)) + 0.5) * k / ch.sample_rate
    curve = condition_thrust(
        t,
        noz.thrust(p),
        name=name,
        ignition_fraction=ignition_fraction,
        max_gap=max_gap,
        mdot=noz.mass_flow(p),
        note=f'C_F p A_t from {ch.sensor_id!r} ({noz.source}), mdot = p A_t / c*',
    )
    if damaged is None:
        return curve
    damage = _assess_damage(ch, spans, mask, noz.thrust(p), k=k, ignition_fraction=ignition_fraction,
                            origin_ns=bag_origin_ns(path))
    return dataclasses.replace(curve, damage=damage)


def load_thrust(
    source: str | Path,
    *,
    rate: float = 1000.0,
    max_gap: float = 0.05,
    ignition_fraction: float = 0.02,
    motor: str | None = None,
    damaged: list[Any] | None = None,
    skip_hint: bool = False,
) -> ThrustCurve:
    """Load a thrust source: canonical bag directory, ``.csv`` or RASP ``.eng`` file.

    Parameters
    ----------
    source : path
        The input.
    rate : float
        Bag channels are block-averaged to this rate, Hz.
    max_gap : float
        Longest gap bridged (bags) or accepted without warning (CSV), s.
    ignition_fraction : float
        Ignition/burnout threshold, fraction of the peak thrust.
    motor : str, optional
        Motor data file for thrust from pressure (default: the bag's /stand/firing motor).
    damaged : list, optional
        Bags only. None (default): damaged bag data raises ThrustDataError (one line naming
        the span, pointing at ``srm verify`` / ``srm record --recover``). A list
        (``--skip-damaged``): damaged chunks are skipped, their
        ``srm_stand.integrity.DamagedSpan`` appended, the holes bridged linearly and
        assessed in :attr:`ThrustCurve.damage` (:class:`ThrustDamage`).
    skip_hint : bool
        Keep the damage message's "or add --skip-damaged" ending (only ``srm fly`` itself has
        the option; ``compare``, ``dispersion`` and others do not).

    Raises
    ------
    ThrustDataError
        Unknown kind of source, unreadable, or invalid data (see module docstring).
    """
    path = Path(source)
    name = str(path)
    if path.is_dir():
        from srm_stand.errors import BagError

        try:
            return _read_bag(
                path, rate=rate, max_gap=max_gap, motor=motor, name=name, ignition_fraction=ignition_fraction,
                damaged=damaged,
            )
        except BagError as exc:
            from srm_stand.integrity import SKIP_HINT

            raise ThrustDataError(str(exc) if skip_hint else str(exc).replace(SKIP_HINT, '')) from None
    if not path.exists():
        raise ThrustDataError(f'{name}: thrust source not found')
    suffix = path.suffix.lower()
    if suffix == '.csv':
        t, F = _read_csv(path)
        return condition_thrust(
            t, F, name=name, ignition_fraction=ignition_fraction, max_gap=max_gap, note='CSV'
        )
    if suffix == '.eng':
        t, F = _read_eng(path)
        return condition_thrust(
            t,
            F,
            name=name,
            ignition_fraction=ignition_fraction,
            max_gap=max_gap,
            check_gaps=False,
            note='RASP .eng',
        )
    raise ThrustDataError(f'{name}: unknown thrust source (expected a bag directory, .csv or .eng)')


def synthetic_thrust(
    *,
    F_mean: float = 45000.0,
    burn_time: float = 0.95,
    rate: float = 1000.0,
    rise: float = 0.03,
    tail: float = 0.08,
    ripple: float = 0.0,
    ripple_hz: float = 300.0,
    shift: tuple[float, float, float] | None = None,
    name: str = 'synthetic',
) -> ThrustCurve:
    """A smooth neutral-burning thrust curve for tests and examples (not a measurement).

    Parameters
    ----------
    F_mean : float
        Plateau thrust, N.
    burn_time : float
        Time from ignition to the start of tail-off, s.
    rise, tail : float
        Ignition rise and tail-off durations, s.
    ripple, ripple_hz : float
        Relative amplitude and frequency (Hz) of a sinusoidal thrust oscillation.
    shift : (t_start, t_end, fraction), optional
        Relative change of the mean thrust between t_start and t_end (perturbed operation);
        the burn time is unchanged, so the total impulse changes with it.
    """
    t = np.arange(0.0, burn_time + tail + 0.05, 1.0 / rate)
    F = F_mean * np.clip(t / rise, 0.0, 1.0) * np.clip((burn_time + tail - t) / tail, 0.0, 1.0)
    if shift is not None:
        t_a, t_b, frac = shift
        F = F * (1.0 + frac * ((t >= t_a) & (t < t_b)))
    F = F * (1.0 + ripple * np.sin(2 * np.pi * ripple_hz * t))
    F = np.clip(F, 0.0, None)
    F[0] = 0.0
    return condition_thrust(t, F, name=name, note='synthetic')
