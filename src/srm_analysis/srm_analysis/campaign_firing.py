"""One firing of a test campaign: verification, analysis and the numbers of its table row.

:func:`summarise_firing` is the per-firing task of ``srm campaign``: a pure function of the
bag path and the options (no rclpy, no global state), run in a worker process or on a Dask
worker; it never raises for bad input: a bag that cannot be used gives a row with
``status`` other than ``'ok'`` and the ``reason``. Its row is a flat dict of scalars (SI
units) plus ``events`` (list of dicts) and ``notes`` (list of str); fields other modules add
later (an event's mode kind or growth rate) are carried through as they are.

Quantities (t = 0 at the first pressure sample):

* **plateau pressure** ``plateau_pressure`` (Pa): the mean, over the *steady part*, of the
  kernel-smoothed mean pressure of the analysis frames (the live analysis' Gaussian kernel,
  ``smoothing_sigma``). Steady part: the frames where the detection is armed (quasi-steady:
  after ignition and ``settle_time``, no short average below ``(1 - max_drop)`` x mean, which
  also leaves out the tail-off) or where the mean has settled (below ``SETTLE_SLOPE``, 2 %/s,
  towards both neighbours, above ``min_mean_pressure`` and half the peak), at least
  ``guard`` (0.15 s) away from every instability event (whose mean-pressure shift would bias
  it), and beyond while the mean is still settling after (or rising before) the event.
  For the synthetic firings this is the equilibrium pressure **with** the gas-density term,
  ``p^(1-n) = Kn a(T_i) c* (rho_p - p / (R T)_eff)`` (:func:`srm_stand.ballistics.equilibrium_pressure`);
* **action time** ``action_time`` (s): from the first rise above to the last fall below 10 %
  of the peak of the pressure smoothed with a narrower Gaussian (``ACTION_SIGMA``, 5 ms: the
  ramps are steep; the acoustics are still taken out), as :func:`srm_stand.ballistics.simulate`
  defines it;
* **total impulse** ``total_impulse`` (N s): the thrust channel integrated over the record,
  minus its pre-ignition offset;
* **peak pressure** ``peak_pressure`` (Pa): the largest valid raw sample;
  ``peak_mean_pressure``: the largest kernel-smoothed mean;
* **verdict**: the worst event level (STABLE when no event), with the events (level, start,
  end, peak amplitude ratio, peak and median frequency, nearest axial mode, DC shift and
  whatever else the analysis gives an event);
* **flight range** ``range_<el>deg`` (m) at the standard elevations (45 and 20 deg, as the
  paper's Figs. 25-26) from the recorded thrust (:func:`srm_flight.ranges.fly_ranges`: the
  thrust and flight of ``srm fly --thrust BAG --elevation E``, rocket r127, in the batch core;
  ``srm campaign`` flies many firings per batch, :func:`flight_ranges`).

Verification: :func:`srm_stand.integrity.verify_bag` (``srm verify``: every chunk CRC, record
length and message decode) when srm_stand has it, then the whole bag is decoded (every
SampleBlock of ``/stand/pressure/block`` and ``/stand/thrust/block``); damage or a read
error makes the firing ``damaged``, index gaps make it ``gaps`` (listed, kept out of the
fits).
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from srm_analysis.detection import LEVEL_NAMES
from srm_analysis.pipeline import AnalysisConfig, Analyzer, build_modes, build_reference

__all__ = [
    'ACTION_SIGMA',
    'SETTLE_SLOPE',
    'STANDARD_ELEVATIONS',
    'STATUS_OK',
    'action_time',
    'apply_ranges',
    'firing_kn',
    'flight_ranges',
    'plateau_pressure',
    'summarise_firing',
    'total_impulse',
    'verify_bag',
]

#: Launch elevations of the flight ranges, deg (the paper's Figs. 25-26: 45 and 20 deg).
STANDARD_ELEVATIONS = (45.0, 20.0)
#: Relative rate (1/s) of the smoothed mean below which it counts as settled after an event.
SETTLE_SLOPE = 0.02
#: Gaussian kernel (s) of the pressure whose 10 % crossings bound the action time.
ACTION_SIGMA = 0.005
#: ``status`` of a usable firing; the others: 'damaged', 'empty', 'not_a_firing', 'error'.
STATUS_OK = 'ok'
#: Event fields copied into the row's event list (others with scalar values are kept too).
_EVENT_KEYS = (
    'event_id',
    'level_name',
    'start',
    'end',
    'duration',
    'peak_amplitude_ratio',
    'peak_time',
    'peak_frequency',
    'median_frequency',
    'nearest_mode',
    'nearest_mode_frequency',
    'max_dc_shift',
    'max_dc_shift_relative',
    'close_reason',
)
_NAN = float('nan')


def _scalar(v: Any) -> bool:
    return v is None or isinstance(v, str | bool | int | float | np.integer | np.floating)


def _f(v: Any) -> float:
    try:
        out = float(v)
    except (TypeError, ValueError):
        return _NAN
    return out


def verify_bag(path: str | Path) -> dict[str, Any]:
    """Integrity of a bag: ``{'verify', 'verify_detail', 'verify_method', 'channels', 'firing'}``.

    ``verify``: ``'ok'``, ``'gaps'`` (index gaps: samples missing), ``'partial'`` (every
    chunk CRC, SampleBlock and FiringInfo checks out, but messages of other topics do not
    decode: the firing is analysed, the detail says which), ``'damaged'`` (cannot be read
    to the end, a CRC or a SampleBlock fails, or not found) or ``'empty'`` (no SampleBlock
    on the sample topics: an empty recording or a bag of other data). The channels (``bag_io.Channel`` by
    sensor id) and the FiringInfo are returned so the analysis reads the bag once.
    """
    from srm_stand.bag_io import SAMPLE_BLOCK_TYPE, read_channels, read_firing_info
    from srm_stand.errors import BagError

    out: dict[str, Any] = {'verify_method': 'full decode', 'channels': {}, 'firing': None}
    try:
        from srm_stand.integrity import verify_bag as _integrity_verify
    except ImportError:  # an srm_stand without srm verify: the full decode below is the check
        _integrity_verify = None
    if _integrity_verify is not None:
        out['verify_method'] = 'srm verify + full decode'
        try:
            check = _integrity_verify(path)
        except BagError as exc:
            out['verify'], out['verify_detail'] = 'damaged', str(exc)
            return out
        except Exception as exc:  # the verifier must not stop the campaign either
            out['verify'] = 'damaged'
            out['verify_detail'] = f'{path}: srm verify failed ({type(exc).__name__}: {exc})'.splitlines()[0]
            return out
        if not check.ok:
            spans = check.spans
            text = (
                f'{path}: DAMAGED, {len(spans)} damaged range(s): {spans[0].describe(check.origin_ns)}'
                + (' ...' if len(spans) > 1 else '')
            )
            if all(_other_topic_decode(sp.reason) for sp in spans):
                # every chunk CRC and every SampleBlock / FiringInfo checked out: the firing's data
                # are intact, only messages of other topics (e.g. /analysis/* of another
                # message version) do not decode
                out['verify'] = 'partial'
                out['verify_detail'] = text.replace('DAMAGED', 'other topics damaged', 1)
            else:
                out['verify'] = 'damaged'
                out['verify_detail'] = text
                return out
    try:
        out['channels'] = read_channels(path)
    except BagError as exc:
        text = str(exc)
        out['verify'] = 'empty' if f'no {SAMPLE_BLOCK_TYPE} on' in text else 'damaged'
        out['verify_detail'] = text
        return out
    except Exception as exc:  # a corrupt file can raise anything from the reader
        out['verify'] = 'damaged'
        out['verify_detail'] = f'{path}: {type(exc).__name__}: {exc}'.splitlines()[0]
        return out
    try:
        out['firing'] = read_firing_info(path)
    except Exception as exc:
        out['verify'] = 'damaged'
        text = f'{path}: /stand/firing unreadable ({type(exc).__name__}: {exc})'
        out['verify_detail'] = text.splitlines()[0]
        return out
    missing = {sid: sum(m for _, m in ch.gaps) for sid, ch in out['channels'].items() if ch.gaps}
    if missing:
        out['verify'] = 'gaps'
        out['verify_detail'] = '; '.join(f'{sid}: {m} sample(s) missing' for sid, m in missing.items())
    elif out.get('verify') != 'partial':
        out['verify'] = 'ok'
        out['verify_detail'] = ''
    return out


def _other_topic_decode(reason: str) -> bool:
    """A damaged span that is only a message of another type than the firing's failing to decode."""
    from srm_stand.bag_io import FIRING_INFO_TYPE, SAMPLE_BLOCK_TYPE

    return ' does not decode' in reason and SAMPLE_BLOCK_TYPE not in reason and FIRING_INFO_TYPE not in reason


def firing_kn(firing: Any) -> float:
    """Initial Kn of the fired motor: the bag's embedded motor definition, else its data file."""
    if firing is None:
        return _NAN
    if firing.definition_yaml:
        import yaml

        try:
            # libyaml when PyYAML has it (10x faster than the pure-Python loader, same result)
            doc = yaml.load(firing.definition_yaml, Loader=getattr(yaml, 'CSafeLoader', yaml.SafeLoader))
            return _f(doc['motor']['nozzle']['kn_initial'])
        except (yaml.YAMLError, KeyError, TypeError):
            pass
    if firing.motor:
        from srm_stand import ballistics
        from srm_stand.errors import SrmStandError

        try:
            return float(ballistics.load_motor(firing.motor).kn_initial)
        except SrmStandError:
            return _NAN
    return _NAN


def _smoothed(
    samples: np.ndarray, fs: float, sigma: float, step: float = 1e-3
) -> tuple[np.ndarray, np.ndarray]:
    """(t, kernel-smoothed mean) of a whole channel on a ``step`` grid (NaN gaps interpolated)."""
    from srm_analysis.smoothing import smooth_series

    x = np.asarray(samples, dtype=np.float64)
    good = np.isfinite(x)
    if not good.all():
        idx = np.arange(len(x))
        x = np.interp(idx, idx[good], x[good])
    dec = max(1, round(step * fs))
    n = len(x) // dec * dec
    xd = x[:n].reshape(-1, dec).mean(axis=1)
    sm = smooth_series(xd, sigma=sigma, fs=fs / dec)
    t = (np.arange(len(sm)) * dec + (dec - 1) / 2.0) / fs
    return t, sm


def action_time(t: np.ndarray, p_mean: np.ndarray, *, fraction: float = 0.1) -> tuple[float, float]:
    """(start, end), s: first rise above and last fall below ``fraction`` of the peak of ``p_mean``.

    Crossings are interpolated linearly; (nan, nan) when the curve never rises above 0.
    """
    if p_mean.size < 2 or not np.isfinite(p_mean).any():
        return _NAN, _NAN
    peak = float(np.nanmax(p_mean))
    if not peak > 0:
        return _NAN, _NAN
    level = fraction * peak
    above = np.flatnonzero(p_mean >= level)
    if above.size == 0:
        return _NAN, _NAN
    i, j = int(above[0]), int(above[-1])
    start = float(t[i]) if i == 0 else float(np.interp(level, p_mean[i - 1 : i + 1], t[i - 1 : i + 1]))
    end = (
        float(t[j])
        if j == len(t) - 1
        else float(np.interp(level, p_mean[j : j + 2][::-1], t[j : j + 2][::-1]))
    )
    return start, end


def plateau_pressure(
    time: np.ndarray,
    mean: np.ndarray,
    armed: np.ndarray,
    events: Sequence[dict[str, Any]],
    *,
    guard: float = 0.15,
    settle_slope: float = SETTLE_SLOPE,
    floor: float = 0.0,
) -> tuple[float, float, int]:
    """Plateau pressure (Pa), its frame-to-frame standard deviation (Pa) and frame count.

    Mean of the kernel-smoothed mean ``mean`` over the steady frames: ``armed`` (the
    detection's quasi-steady test), or *settled* (the mean moves slower than ``settle_slope``,
    relative, 1/s, towards both neighbouring frames: e.g. the plateau before the detection's
    ``settle_time`` has passed), at or above ``floor`` (Pa) and half the peak mean; and at
    least ``guard`` s away from every event's [start, end] (an open event: to the end; the
    widest of the refined ``start``/``end`` and the detection's ``detect_start``/``detect_end``
    edges). The excluded span then grows, frame by frame on both sides, while the mean still
    moves faster than ``settle_slope``: the tail of a zone's mean-pressure shift, which decays
    over tens of ms after the oscillation stops (a firing whose shift never settles before
    tail-off has no steady part after the event).
    """
    time = np.asarray(time, dtype=float)
    mean = np.asarray(mean, dtype=float)
    n_all = len(time)
    with np.errstate(divide='ignore', invalid='ignore'):
        slope = np.abs(np.diff(mean)) / (np.diff(time) * 0.5 * np.abs(mean[1:] + mean[:-1]))
    moving = ~(slope <= settle_slope)  # slope[i]: between frames i and i + 1 (NaN: moving)
    still = ~np.concatenate(([False], moving)) & ~np.concatenate((moving, [False]))
    finite = np.isfinite(mean)
    peak = float(np.max(mean[finite])) if finite.any() else math.nan
    with np.errstate(invalid='ignore'):
        high = finite & (mean >= floor) & (mean >= 0.5 * peak)
    keep = (np.asarray(armed, dtype=bool) | still) & high
    for e in events:
        # the widest span the analysis gives: refined edges (start/end) and detection edges
        starts = [_f(e.get(k)) for k in ('start', 'detect_start') if k in e]
        ends = [_f(e.get(k)) for k in ('end', 'detect_end') if k in e]
        start = min((v for v in starts if math.isfinite(v)), default=_NAN)
        end = math.inf if any(not math.isfinite(v) for v in ends) or not ends else max(ends)
        if not math.isfinite(start):
            continue
        inside = np.flatnonzero((time >= start - guard) & (time <= end + guard))
        if inside.size == 0:
            lo = int(np.searchsorted(time, start - guard))
            hi = lo - 1
        else:
            lo, hi = int(inside[0]), int(inside[-1])
        while hi + 1 < n_all and hi >= 0 and moving[hi]:
            hi += 1
        while lo > 0 and lo <= n_all - 1 and moving[lo - 1]:
            lo -= 1
        keep[max(lo, 0) : hi + 1] = False
    n = int(keep.sum())
    if n == 0:
        return _NAN, _NAN, 0
    sel = mean[keep]
    return float(sel.mean()), float(sel.std(ddof=1)) if n > 1 else 0.0, n


def total_impulse(thrust: Any, t_start: float) -> float:
    """Integral of the thrust channel (N s), minus the median of the samples more than 20 ms
    before ``t_start`` (pre-ignition offset) when there are at least 10 ms of them."""
    x = np.asarray(thrust.samples, dtype=np.float64)
    fs = float(thrust.sample_rate)
    good = np.isfinite(x)
    if not good.any():
        return _NAN
    offset = 0.0
    if math.isfinite(t_start):
        pre = x[: max(0, int((t_start - 0.02) * fs))]
        pre = pre[np.isfinite(pre)]
        if pre.size >= 0.01 * fs:
            offset = float(np.median(pre))
    return float(np.sum(x[good] - offset) / fs)


def _event_row(e: dict[str, Any]) -> dict[str, Any]:
    row = {k: e.get(k) for k in _EVENT_KEYS if k in e}
    row['level'] = e.get('level_name', LEVEL_NAMES[int(e.get('level', 0))])
    row.pop('level_name', None)
    # fields added by later analysis versions (mode kind, growth rate, ...) drop in as they are
    skip = set(_EVENT_KEYS) | {'level', 'flags', 'flag_names', 'sensor_id', 'frames', 'stamp_ns',
                               'start_stamp_ns', 'end_stamp_ns', 'peak_stamp_ns'}
    for k, v in e.items():
        if k not in skip and k not in row and _scalar(v):
            row[k] = v
    return {k: (float(v) if isinstance(v, np.floating) else v) for k, v in row.items()}


def _worst(events: list[dict[str, Any]]) -> dict[str, Any] | None:
    if not events:
        return None
    order = {n: i for i, n in enumerate(LEVEL_NAMES)}
    return max(events, key=lambda e: (order.get(e['level'], 0), _f(e.get('peak_amplitude_ratio'))))


def summarise_firing(
    path: str | Path,
    *,
    config: dict[str, Any] | None = None,
    elevations: Sequence[float] = STANDARD_ELEVATIONS,
    guard: float = 0.15,
    ignition_fraction: float = 0.1,
) -> dict[str, Any]:
    """The campaign row of one bag (never raises; see the module docstring).

    Parameters
    ----------
    path : path
        Bag directory (or file) as every worker sees it.
    config : dict, optional
        :class:`~srm_analysis.pipeline.AnalysisConfig` overrides (names = node parameters).
    elevations : sequence of float
        Launch elevations of the flight ranges, deg (empty: no flight).
    guard : float
        Time kept clear around each event for the plateau, s.
    ignition_fraction : float
        Fraction of the peak pressure that bounds the action time.
    """
    path = Path(path)
    row: dict[str, Any] = {
        'bag': str(path),
        'name': path.name,
        'status': STATUS_OK,
        'reason': '',
        'motor': '',
        'propellant': '',
        'scenario': '',
        'grain_temperature': _NAN,
        'kn': _NAN,
        'verify': '',
        'verify_detail': '',
        'verify_method': '',
        'notes': [],
        'events': [],
    }
    try:
        _summarise(
            path,
            row,
            overrides=config or {},
            elevations=tuple(elevations),
            guard=guard,
            ignition_fraction=ignition_fraction,
        )
    except Exception as exc:  # one bad bag must never stop the campaign
        row['status'] = 'error'
        row['reason'] = f'{path}: {type(exc).__name__}: {exc}'.splitlines()[0]
    return row


def _summarise(
    path: Path,
    row: dict[str, Any],
    *,
    overrides: dict[str, Any],
    elevations: tuple[float, ...],
    guard: float,
    ignition_fraction: float,
) -> None:
    from srm_stand.bag_io import split_blocks

    v = verify_bag(path)
    row.update({k: v[k] for k in ('verify', 'verify_detail', 'verify_method') if k in v})
    if v['verify'] in ('damaged', 'empty'):
        row['status'] = v['verify']
        row['reason'] = v['verify_detail']
        return
    channels, firing = v['channels'], v['firing']
    if firing is not None:
        row.update(
            motor=firing.motor,
            propellant=firing.propellant,
            scenario=firing.scenario,
            grain_temperature=float(firing.grain_temperature),
            kn=firing_kn(firing),
        )
    else:
        row['notes'].append('no /stand/firing message: motor, propellant and grain temperature unknown')
    pressure = [c for c in channels.values() if c.quantity == 'pressure']
    if not pressure:
        row['status'] = 'not_a_firing'
        row['reason'] = f'{path}: no pressure channel on /stand/pressure/block'
        return
    ch = next((c for c in pressure if c.sensor_id == 'p_head'), pressure[0])
    fs = float(ch.sample_rate)
    row.update(
        sensor=ch.sensor_id,
        sample_rate=fs,
        duration=ch.duration,
        samples=int(ch.samples.size),
        fingerprint=hashlib.blake2b(np.ascontiguousarray(ch.samples).tobytes(), digest_size=8).hexdigest(),
    )
    cfg = AnalysisConfig.from_mapping(dict(overrides))
    valid = np.isfinite(ch.samples)
    peak = float(np.nanmax(ch.samples)) if valid.any() else _NAN
    row['peak_pressure'] = peak
    if not (math.isfinite(peak) and peak >= cfg.min_mean_pressure):
        row['status'] = 'not_a_firing'
        row['reason'] = (
            f'{path}: not a firing: pressure never reaches {cfg.min_mean_pressure:g} Pa '
            f'(min_mean_pressure; peak {peak:.4g} Pa)'
        )
        return
    motor, prop = row['motor'], row['propellant']
    modes, notes = build_modes(motor, prop, n_modes=cfg.n_modes)
    ref, notes2 = build_reference(
        'model', motor=motor, propellant=prop, grain_temperature=row['grain_temperature'], config=cfg
    )
    row['notes'] += notes + notes2
    analyzer = Analyzer(cfg, reference=ref, modes=modes, keep_statuses=True)
    times, means, armed = [], [], []
    # 2 s pieces: the streaming analysis does not depend on block boundaries (as srm report)
    for block in split_blocks(ch, max(1, round(2.0 * fs))):
        res = analyzer.feed(block)
        for s in res.statuses:
            if s.frame_index >= 0:
                times.append(s.time)
                means.append(s.mean_pressure)
                armed.append(s.armed)
    analyzer.finish('end_of_data')
    summary = analyzer.summary()['sensors'].get(ch.sensor_id, {})
    events = [_event_row(e) for e in summary.get('events', [])]
    row['events'] = events
    t_f, m_f, a_f = np.asarray(times), np.asarray(means, dtype=float), np.asarray(armed, dtype=bool)
    p_plat, p_std, n_plat = plateau_pressure(t_f, m_f, a_f, events, guard=guard, floor=cfg.min_mean_pressure)
    row.update(plateau_pressure=p_plat, plateau_std=p_std, plateau_frames=n_plat)
    if n_plat == 0:
        row['notes'].append(
            f'no steady part: no armed frame {guard:g} s away from the instability events (plateau unknown)'
        )
    _, m_s = _smoothed(ch.samples, fs, cfg.smoothing_sigma)
    # the ramps are steep: a narrower kernel for their crossings (a 20 ms one would move each by
    # ~5 ms at a kink), still wide enough to take out the acoustics (260 Hz passes e^-33)
    t_a, m_a = _smoothed(ch.samples, fs, min(cfg.smoothing_sigma, ACTION_SIGMA), step=2.5e-4)
    a0, a1 = action_time(t_a, m_a, fraction=ignition_fraction)
    row.update(
        action_start=a0,
        action_end=a1,
        action_time=a1 - a0,
        peak_mean_pressure=float(np.nanmax(m_s)) if m_s.size else _NAN,
    )
    thrust = [c for c in channels.values() if c.quantity == 'force']
    if thrust:
        row['total_impulse'] = total_impulse(thrust[0], a0)
    else:
        row['total_impulse'] = _NAN
        row['notes'].append('no thrust channel: no total impulse')
    worst = _worst(events)
    row['verdict'] = worst['level'] if worst else LEVEL_NAMES[0]
    row['n_events'] = len(events)
    row['max_amplitude_ratio'] = _f(summary.get('max_amplitude_ratio'))
    row['max_amplitude_ratio_frequency'] = _f(summary.get('max_amplitude_ratio_frequency'))
    row['max_dc_shift_relative'] = _f(summary.get('max_dc_shift_relative'))
    row['worst_event_frequency'] = _f(worst.get('median_frequency')) if worst else _NAN
    row['worst_event_amplitude_ratio'] = _f(worst.get('peak_amplitude_ratio')) if worst else _NAN
    row['worst_event_mode'] = int(worst.get('nearest_mode') or 0) if worst else 0
    for key in ('kind', 'mode_kind', 'growth_rate'):  # issue 10's fields when the analysis has them
        if worst and key in worst:
            row[f'worst_event_{key}'] = worst[key]
    _flight(path, row, elevations)


def _flight(path: Path, row: dict[str, Any], elevations: tuple[float, ...]) -> None:
    if elevations:
        apply_ranges(row, flight_ranges([str(path)], elevations=elevations)[0])


def flight_ranges(bags: Sequence[str], *, elevations: Sequence[float]) -> list[dict[str, Any]]:
    """Flight ranges of several firings in one batched integration (the campaign's flight task).

    :func:`srm_flight.ranges.fly_ranges` (rocket r127, the thrust ``srm fly --thrust BAG``
    flies, the batch core of ``srm fly dispersion``): for each bag ``{'range_<el>deg': m, ...,
    'notes': [...]}`` (NaN and a note for a flight that cannot be flown). Never raises.
    """
    els = tuple(float(e) for e in elevations)
    keys = [f'range_{el:g}deg' for el in els]
    try:
        from srm_flight.ranges import fly_ranges
    except ImportError:
        return [{**dict.fromkeys(keys, _NAN), 'notes': ['srm_flight is not installed: no flight range']}
                for _ in bags]
    try:
        results = fly_ranges(list(bags), els)
    except Exception as exc:  # flight errors are one-line ValueErrors naming the input
        text = f'{type(exc).__name__}: {exc}'.splitlines()[0]
        return [{**dict.fromkeys(keys, _NAN), 'notes': [f'no flight range: {text}']} for _ in bags]
    out = []
    for res in results:
        part: dict[str, Any] = {'notes': []}
        for key, el, rng, err in zip(keys, els, res.range_m, res.errors, strict=True):
            part[key] = rng
            if err:
                part['notes'].append(f'no flight range at {el:g} deg: {err}'.splitlines()[0])
        out.append(part)
    return out


def apply_ranges(row: dict[str, Any], part: dict[str, Any]) -> None:
    """Put a :func:`flight_ranges` result into the firing's row (ranges and notes)."""
    row.update({k: v for k, v in part.items() if k != 'notes'})
    row['notes'] = list(row.get('notes', [])) + list(part.get('notes', []))
