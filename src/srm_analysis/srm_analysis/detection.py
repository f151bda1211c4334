"""STABLE / PERTURBED / UNSTABLE verdict with hysteresis and minimum duration, and events.

Defaults and their rationale:

* ``perturbed_threshold = 0.02``: peak-to-peak of the band-passed fluctuation at 2 % of
  the mean pressure is well above the broadband combustion noise of a stable DB motor
  (a few tenths of a percent) and marks the "perturbed operating process" of the paper.
* ``unstable_threshold = 0.05``: common practice calls peak-to-peak above about 5 % of
  the mean pressure unstable combustion.
* ``hysteresis = 0.2``: a level is left only once the ratio falls below 80 % of its
  entry threshold, so a ratio hovering at a threshold does not chatter.
* ``min_duration = 0.05 s``: a change of level must be seen in consecutive frames that
  together cover at least 50 ms (``n_frames * hop / fs >= min_duration``; each frame stands
  for one hop of time). At the default hop of 51.2 ms one frame suffices, and the 100 ms
  amplitude window already spans several periods of the oscillations (one of the lowest
  analysed, 20 Hz); a longer ``min_duration`` needs more frames. 50 ms keeps the two
  low-frequency zones of the paper's 233 K firing (separated by about 0.15 s) apart.
* ``overpressure = 20 MPa``: the paper saw burning-rate oscillations start to grow above
  about 20 MPa.
* ``dc_shift_threshold = 0.10``: a 10 % mean-pressure deviation from the reference; the
  paper's perturbed 313 K zone shifted the mean by about 1 MPa (8 %), its violent 233 K
  zone by more than 30 %.

Detection is armed only in quasi-steady burning (ignition and tail-off are flagged
TRANSIENT and are never events): smoothed mean above ``min_mean_pressure``, and no short
average of the pressure anywhere in the frame (``window_length`` samples, +-102 ms)
below ``(1 - max_drop)`` times the mean, for at least ``settle_time``. The averages are
over segments of at most 20 ms that tile the hop (the largest divisor of
gcd(hop, window_length) up to 20 ms: 256 samples, 12.8 ms, at the defaults). Without this the
pressure rise at ignition and the fall at tail-off pass the band-pass as large
"fluctuations". Drops, not rises, are tested, so a DC shift upwards (the violent 233 K
zone, +38 %) stays armed; ``max_drop = 0.3`` is above the fall of such a shift's decay
(about 20 % over a frame) and far below a tail-off (80-100 %).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from srm_analysis.errors import AnalysisConfigError

__all__ = [
    'FLAG_DC_SHIFT',
    'FLAG_GAP',
    'FLAG_OVERPRESSURE',
    'FLAG_SENSOR_FAULT',
    'FLAG_TRANSIENT',
    'LEVEL_NAMES',
    'PERTURBED',
    'STABLE',
    'UNSTABLE',
    'DetectionConfig',
    'Detector',
    'Event',
    'flag_names',
]

STABLE, PERTURBED, UNSTABLE = 0, 1, 2
LEVEL_NAMES = ('STABLE', 'PERTURBED', 'UNSTABLE')
FLAG_OVERPRESSURE = 1
FLAG_DC_SHIFT = 2
FLAG_SENSOR_FAULT = 4
FLAG_TRANSIENT = 8
FLAG_GAP = 16
_FLAG_NAMES = (
    (FLAG_OVERPRESSURE, 'OVERPRESSURE'),
    (FLAG_DC_SHIFT, 'DC_SHIFT'),
    (FLAG_SENSOR_FAULT, 'SENSOR_FAULT'),
    (FLAG_TRANSIENT, 'TRANSIENT'),
    (FLAG_GAP, 'GAP'),
)


def flag_names(flags: int) -> list[str]:
    """Names of the bits set in ``flags``."""
    return [name for bit, name in _FLAG_NAMES if flags & bit]


@dataclass(frozen=True, slots=True)
class DetectionConfig:
    """Thresholds (dimensionless ratios, Pa, s) of the verdict; see the module docstring."""

    perturbed_threshold: float = 0.02
    unstable_threshold: float = 0.05
    hysteresis: float = 0.2
    min_duration: float = 0.05
    overpressure: float = 20e6
    dc_shift_threshold: float = 0.10
    min_mean_pressure: float = 1e6
    max_drop: float = 0.3
    settle_time: float = 0.1

    def validate(self) -> DetectionConfig:
        """Return self, or raise :class:`AnalysisConfigError` naming the bad parameter."""
        checks = (
            ('perturbed_threshold', 0 < self.perturbed_threshold < 1),
            ('unstable_threshold', self.perturbed_threshold < self.unstable_threshold < 10),
            ('hysteresis', 0 <= self.hysteresis < 1),
            ('min_duration', 0 <= self.min_duration <= 60),
            ('overpressure', 0 < self.overpressure <= 1e9),
            ('dc_shift_threshold', 0 < self.dc_shift_threshold <= 10),
            ('min_mean_pressure', 0 <= self.min_mean_pressure < self.overpressure),
            ('max_drop', 0 < self.max_drop <= 1),
            ('settle_time', 0 <= self.settle_time <= 60),
        )
        for name, ok in checks:
            if not ok:
                value = getattr(self, name)
                extra = (
                    f' (must exceed perturbed_threshold {self.perturbed_threshold:g})'
                    if name == 'unstable_threshold'
                    else ''
                )
                raise AnalysisConfigError(f'{name} = {value!r} is out of range{extra}')
        return self


@dataclass(slots=True)
class Event:
    """One instability zone.

    While open, ``start`` is the first frame of the confirmed level change; when it closes
    the analyzer refines ``start``/``end`` to the threshold crossings of the oscillation's
    own envelope (``edge_method = 'envelope'``; the frame-based times stay in
    ``detect_start``/``detect_end``) and adds the growth and decay rates (1/s), limit-cycle
    amplitude ratio, frequency drift (Hz/s) and what the oscillation is (``mode_kind``:
    ``'axial'`` mode ``nearest_mode``, ``'bulk'``, ``'unidentified'`` or ``'unknown'``).

    Times are record times, s (t = 0 at the record's first sample); frequencies Hz;
    amplitude ratio dimensionless (peak-to-peak / mean); DC shift Pa and relative.
    """

    sensor_id: str
    event_id: int
    start: float
    end: float = float('nan')
    level: int = PERTURBED
    peak_amplitude_ratio: float = 0.0
    peak_frequency: float = float('nan')
    peak_time: float = float('nan')
    peak_to_peak: float = float('nan')
    mean_pressure_at_peak: float = float('nan')
    max_dc_shift: float = float('nan')
    max_dc_shift_relative: float = float('nan')
    nearest_mode: int = 0
    nearest_mode_frequency: float = float('nan')
    flags: int = 0
    frames: int = 0
    close_reason: str = ''
    start_stamp_ns: int = 0
    end_stamp_ns: int = 0
    # refined at close from the oscillation's own envelope (srm_analysis.envelope)
    detect_start: float = float('nan')
    detect_end: float = float('nan')
    edge_method: str = 'frames'
    edge_threshold: float = float('nan')
    growth_rate: float = float('nan')
    growth_model: str = ''
    decay_rate: float = float('nan')
    limit_amplitude_ratio: float = float('nan')
    envelope_frequency: float = float('nan')
    frequency_drift: float = float('nan')
    mode_kind: str = 'unknown'
    notes: list[str] = field(default_factory=list)
    _freqs: list[float] = field(default_factory=list, repr=False)

    @property
    def duration(self) -> float:
        """s."""
        return self.end - self.start

    @property
    def median_frequency(self) -> float:
        """Median dominant frequency over the event's frames, Hz."""
        f = [x for x in self._freqs if np.isfinite(x)]
        return float(np.median(f)) if f else float('nan')

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready dict (level and flags by name as well)."""
        d = asdict(self)
        d.pop('_freqs')
        d['level_name'] = LEVEL_NAMES[self.level]
        d['flag_names'] = flag_names(self.flags)
        d['duration'] = self.duration
        d['median_frequency'] = self.median_frequency
        return d


class Detector:
    """Sequential level decision of one sensor, fed frame by frame (a few float operations)."""

    def __init__(self, config: DetectionConfig, sensor_id: str = '', *, frame_period: float = 0.0) -> None:
        self.config = config.validate()
        #: time one frame stands for (hop / fs), s: n frames in a row cover n * frame_period
        self.frame_period = float(frame_period)
        self.sensor_id = sensor_id
        c = config
        self._enter = (0.0, c.perturbed_threshold, c.unstable_threshold)
        self._exit = (
            0.0,
            c.perturbed_threshold * (1 - c.hysteresis),
            c.unstable_threshold * (1 - c.hysteresis),
        )
        self.level = STABLE
        self._pending = -1
        self._pending_since = 0.0
        self._pending_stamp = 0
        self._armed_since: float | None = None
        self.event: Event | None = None
        self._next_id = 1
        self.events: list[Event] = []  # closed events, kept for the summary

    def _target(self, ratio: float) -> int:
        lvl = self.level
        if ratio >= self._enter[UNSTABLE]:
            up = UNSTABLE
        elif ratio >= self._enter[PERTURBED]:
            up = PERTURBED
        else:
            up = STABLE
        if up > lvl:
            return up
        # stay or go down: the highest level whose exit threshold the ratio still meets
        for cand in range(lvl, STABLE, -1):
            if ratio >= self._exit[cand]:
                return cand
        return STABLE

    def update(
        self,
        *,
        t: float,
        stamp_ns: int,
        ratio: float,
        quasi_steady: bool,
        frequency: float,
        p2p: float,
        mean: float,
        dc: float,
        dc_rel: float,
        flags: int,
        mode: tuple[int, float],
    ) -> tuple[int, bool, Event | None]:
        """One frame; returns ``(level, armed, closed_event_or_None)``."""
        c = self.config
        closed = None
        if quasi_steady and math.isfinite(ratio):  # math: 20x cheaper than numpy on a float
            if self._armed_since is None:
                self._armed_since = t
        else:
            self._armed_since = None
        armed = (
            self._armed_since is not None
            and t - self._armed_since + self.frame_period >= c.settle_time - 1e-9
        )
        if not armed:
            if self.event is not None:
                closed = self._close(t, stamp_ns, 'transient')
            self.level, self._pending = STABLE, -1
            return STABLE, False, closed
        target = self._target(ratio)
        if target != self.level:
            if target != self._pending:
                self._pending, self._pending_since, self._pending_stamp = target, t, stamp_ns
            if t - self._pending_since + self.frame_period >= c.min_duration - 1e-9:
                if self.level == STABLE:
                    self.event = Event(
                        sensor_id=self.sensor_id,
                        event_id=self._next_id,
                        start=self._pending_since,
                        start_stamp_ns=self._pending_stamp,
                    )
                    self._next_id += 1
                self.level = target
                self._pending = -1
                if target == STABLE:
                    closed = self._close(self._pending_since, self._pending_stamp, 'level')
        else:
            self._pending = -1
        ev = self.event
        if ev is not None:
            ev.frames += 1
            ev.level = max(ev.level, self.level)
            ev.flags |= flags
            ev._freqs.append(frequency)
            if ratio > ev.peak_amplitude_ratio:
                ev.peak_amplitude_ratio, ev.peak_frequency, ev.peak_time = ratio, frequency, t
                ev.peak_to_peak, ev.mean_pressure_at_peak = p2p, mean
                ev.nearest_mode, ev.nearest_mode_frequency = mode
            if math.isfinite(dc_rel) and not abs(dc_rel) <= abs(ev.max_dc_shift_relative):
                ev.max_dc_shift, ev.max_dc_shift_relative = dc, dc_rel
        return self.level, True, closed

    def update_batch(
        self,
        *,
        t: np.ndarray,
        stamp_ns: np.ndarray,
        ratio: np.ndarray,
        quasi_steady: np.ndarray,
        frequency: np.ndarray,
        p2p: np.ndarray,
        mean: np.ndarray,
        dc: np.ndarray,
        dc_rel: np.ndarray,
        flags: np.ndarray,
        mode_number: np.ndarray,
        mode_frequency: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, list[Event]]:
        """Frames of one batch, in order (arrays): the same as :meth:`update` on each.

        Returns ``(levels, armed, closed_events)``. Frames that cannot change anything
        (STABLE, nothing pending, no open event, ratio below the PERTURBED entry) are done
        vectorised; :meth:`update` runs only from the first frame that can.
        """
        c = self.config
        k = len(t)
        t = np.asarray(t, dtype=np.float64)
        ratio = np.asarray(ratio, dtype=np.float64)
        ok = np.asarray(quasi_steady, dtype=bool) & np.isfinite(ratio)
        # armed_since of each frame: time of the first frame of its run of quasi-steady frames
        carried = self._armed_since
        starts = ok.copy()
        starts[1:] &= ~ok[:-1]
        if carried is not None:
            starts[0] = False  # frame 0 continues the run (if ok)
        idx = np.arange(k)
        last = np.maximum.accumulate(np.where(starts, idx, -1))
        since = np.where(last >= 0, t[np.maximum(last, 0)], np.nan if carried is None else carried)
        since[~ok] = np.nan
        armed = ok & (t - since + self.frame_period >= c.settle_time - 1e-9)  # NaN since: False
        levels = np.zeros(k, dtype=np.int64)
        closed: list[Event] = []
        may_act = armed & (ratio >= self._enter[PERTURBED])
        rows = None
        j = 0
        while j < k:
            if self.level == STABLE and self._pending == -1 and self.event is None:
                nxt = np.flatnonzero(may_act[j:])
                if nxt.size == 0:
                    v = float(since[-1])  # the rest is skipped: state after the last frame
                    self._armed_since = None if math.isnan(v) else v
                    break
                if nxt[0]:
                    j += int(nxt[0])
                    v = float(since[j - 1])  # state after the skipped frames
                    self._armed_since = None if math.isnan(v) else v
            if rows is None:  # Python scalars, as update() is called with them
                cols = [
                    np.asarray(x).tolist()
                    for x in (t, stamp_ns, ratio, quasi_steady, frequency, p2p, mean, dc, dc_rel, flags)
                ]
                mk, mf = np.asarray(mode_number).tolist(), np.asarray(mode_frequency).tolist()
                cols.append(list(zip(mk, mf, strict=True)))
                rows = list(zip(*cols, strict=True))
            tj, sj, rj, qj, fj, pj, mj, dj, drj, flj, mo = rows[j]
            levels[j], armed[j], ev = self.update(
                t=tj,
                stamp_ns=sj,
                ratio=rj,
                quasi_steady=qj,
                frequency=fj,
                p2p=pj,
                mean=mj,
                dc=dj,
                dc_rel=drj,
                flags=flj,
                mode=mo,
            )
            if ev is not None:
                closed.append(ev)
            j += 1
        return levels, armed, closed

    def _close(self, t_end: float, stamp_ns: int, reason: str) -> Event:
        ev = self.event
        assert ev is not None
        ev.end, ev.end_stamp_ns, ev.close_reason = t_end, stamp_ns, reason
        self.events.append(ev)
        self.event = None
        self.level = STABLE
        return ev

    def finish(self, t_end: float, stamp_ns: int, reason: str = 'end_of_data') -> Event | None:
        """Close the open event (end of data, shutdown, new record); returns it or None."""
        self._pending = -1
        self._armed_since = None
        if self.event is None:
            return None
        return self._close(t_end, stamp_ns, reason)
