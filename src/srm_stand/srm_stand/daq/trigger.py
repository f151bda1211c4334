"""Arm and trigger: a pre-trigger ring buffer and one bag per firing (``srm acquire --trigger``).

:class:`TriggeredRecorder` sees every record block (all channels). While *armed* it keeps
the last ``pre`` seconds of each channel in a ring buffer (bounded by time, so it never
grows). When the trigger channel's samples satisfy the condition (``'p_head>0.5MPa'``) the
firing starts at the first such sample: a new bag gets the buffered ``pre`` seconds (cut
exactly at trigger time - ``pre``) and then every block. The firing stops ``post`` seconds
after the condition stopped holding (the pressure is back below the threshold; it rising
again within ``post`` continues the same firing); every channel is cut at that time, the
bag is closed, its JSON summary written, ``on_closed`` called (the node starts the HTML
report), and the recorder re-arms. :meth:`start`/:meth:`stop` do the same by hand.

Bags (rosbag2 MCAP, :class:`srm_stand.recorder.BagRecorder`) are named
``<UTC time of the trigger sample>[_<test id>]``; they hold the SampleBlocks of each channel
on its topic, ``/stand/firing`` and, for each gap inside the firing, a ``/diagnostics``
message (level ERROR, the counts). Times here are record times, ``index / sample_rate``.
This module never imports rclpy.
"""

from __future__ import annotations

import json
import math
import operator
import re
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from srm_stand.bag_io import FIRING_INFO_TYPE, SAMPLE_BLOCK_TYPE, Block, FiringInfo, block_to_msg, typestore
from srm_stand.daq.session import Gap, RecordStart, block_topic
from srm_stand.errors import DaqError

__all__ = ['FiringBag', 'FiringResult', 'TriggerCondition', 'TriggeredRecorder', 'parse_trigger']

_NS = 1_000_000_000
DIAGNOSTICS_TOPIC = '/diagnostics'
DIAGNOSTIC_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'
#: SI value of one unit accepted in a trigger expression.
UNITS: dict[str, float] = {
    'Pa': 1.0,
    'kPa': 1e3,
    'MPa': 1e6,
    'bar': 1e5,
    'psi': 6894.757293168,
    'N': 1.0,
    'kN': 1e3,
    'lbf': 4.4482216152605,
    'g': 9.80665,
    'm/s^2': 1.0,
    'V': 1.0,
    '': 1.0,
}
_OPS: dict[str, Callable[[Any, Any], Any]] = {
    '>=': operator.ge,
    '<=': operator.le,
    '>': operator.gt,
    '<': operator.lt,
}
_EXPR = re.compile(
    r'^\s*(?P<ch>[A-Za-z_][\w.-]*)\s*(?P<op>>=|<=|>|<)\s*'
    r'(?P<val>[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?)\s*(?P<unit>[A-Za-z/^0-9]*)\s*$'
)


@dataclass(frozen=True, slots=True)
class TriggerCondition:
    """``channel op threshold`` with the threshold in SI units."""

    channel: str
    op: str
    threshold: float
    text: str

    def holds(self, samples: np.ndarray) -> np.ndarray:
        """Boolean mask of the samples satisfying the condition (NaN never does)."""
        with np.errstate(invalid='ignore'):
            return _OPS[self.op](samples, self.threshold)


def parse_trigger(expr: str) -> TriggerCondition:
    """``'p_head>0.5MPa'`` -> TriggerCondition('p_head', '>', 5e5).

    Units: Pa, kPa, MPa, bar, psi, N, kN, lbf, g, m/s^2 (case-sensitive) or none (SI).

    Raises
    ------
    DaqError
        The expression is not ``CHANNEL OP NUMBER[UNIT]`` or the unit is unknown.
    """
    m = _EXPR.match(expr or '')
    if not m:
        raise DaqError(
            f"--trigger: {expr!r} is not CHANNEL>VALUE[UNIT] (e.g. 'p_head>0.5MPa'; ops > >= < <=)"
        )
    unit = m.group('unit')
    if unit not in UNITS:
        raise DaqError(
            f'--trigger: unknown unit {unit!r} in {expr!r} (use {", ".join(u for u in UNITS if u)})'
        )
    value = float(m.group('val')) * UNITS[unit]
    if not math.isfinite(value):
        raise DaqError(f'--trigger: threshold of {expr!r} is not finite')
    return TriggerCondition(m.group('ch'), m.group('op'), value, expr.strip())


class FiringBag:
    """One firing's bag: SampleBlocks per channel topic, ``/stand/firing``, gaps on ``/diagnostics``."""

    def __init__(self, path: Path, firing: FiringInfo, stamp_ns: int) -> None:
        from srm_stand.recorder import BagRecorder, qos_profile

        self.path = path
        self.rec = BagRecorder(path)
        self._ts = typestore()
        self._qos = [
            qos_profile(reliability='reliable', durability='volatile', history='keep_last', depth=100)
        ]
        self._ids: dict[str, int] = {}
        latched = [
            qos_profile(reliability='reliable', durability='transient_local', history='keep_last', depth=1)
        ]
        fid = self.rec.add_topic('/stand/firing', FIRING_INFO_TYPE, offered_qos_profiles=latched)
        from srm_stand.bag_io import _firing_msg

        self.rec.write(
            fid, int(stamp_ns), self._ts.serialize_cdr(_firing_msg(firing, int(stamp_ns)), FIRING_INFO_TYPE)
        )
        self.blocks = 0

    def _topic(self, name: str, msgtype: str) -> int:
        tid = self._ids.get(name)
        if tid is None:
            tid = self._ids[name] = self.rec.add_topic(name, msgtype, offered_qos_profiles=self._qos)
        return tid

    def write_block(self, block: Block) -> None:
        tid = self._topic(block_topic(block.quantity), SAMPLE_BLOCK_TYPE)
        self.rec.write(
            tid, block.available_ns, self._ts.serialize_cdr(block_to_msg(block), SAMPLE_BLOCK_TYPE)
        )
        self.blocks += 1

    def write_gap(self, gap: Gap, stamp_ns: int) -> None:
        ts = self._ts
        T = ts.types
        kv = T['diagnostic_msgs/msg/KeyValue']
        status = T['diagnostic_msgs/msg/DiagnosticStatus'](
            level=2,  # ERROR
            name=f'srm_acquire: {gap.sensor_id}',
            message=gap.text(),
            hardware_id=gap.sensor_id,
            values=[
                kv(key='missing_samples', value=str(gap.missing)),
                kv(key='index', value=str(gap.index)),
                kv(key='reason', value=gap.reason),
                kv(key='frames', value=str(gap.frames)),
                kv(key='estimated', value=str(gap.estimated).lower()),
            ],
        )
        sec, nsec = divmod(int(stamp_ns), _NS)
        msg = T[DIAGNOSTIC_TYPE](
            header=T['std_msgs/msg/Header'](
                stamp=T['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec), frame_id=''
            ),
            status=[status],
        )
        self.rec.write(
            self._topic(DIAGNOSTICS_TOPIC, DIAGNOSTIC_TYPE),
            int(stamp_ns),
            ts.serialize_cdr(msg, DIAGNOSTIC_TYPE),
        )

    def close(self) -> None:
        self.rec.close()


@dataclass
class FiringResult:
    """What one triggered (or manual) firing recorded; also written as ``<bag>.json``."""

    bag: Path
    reason: str
    trigger: str
    record: int
    trigger_time_s: float
    start_time_s: float
    stop_time_s: float
    trigger_stamp_ns: int
    pre: float
    post: float
    complete: bool = True
    channels: dict[str, dict[str, float]] = field(default_factory=dict)
    gaps: list[dict[str, Any]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def summary_path(self) -> Path:
        return self.bag.with_name(self.bag.name + '.json')

    def to_json(self) -> dict[str, Any]:
        return {
            'bag': str(self.bag),
            'reason': self.reason,
            'trigger': self.trigger,
            'record': self.record,
            'trigger_time_s': self.trigger_time_s,
            'start_time_s': self.start_time_s,
            'stop_time_s': self.stop_time_s,
            'trigger_stamp_ns': self.trigger_stamp_ns,
            'pre_s': self.pre,
            'post_s': self.post,
            'complete': self.complete,
            'samples_missing': sum(int(g['missing']) for g in self.gaps),
            'channels': self.channels,
            'gaps': self.gaps,
            'notes': self.notes,
        }


@dataclass
class _Firing:
    bag: FiringBag
    result: FiringResult
    stop_t: float | None = None
    last_true_t: float = -math.inf
    done: set[str] = field(default_factory=set)
    written_t: dict[str, float] = field(default_factory=dict)
    stopping_since: float = 0.0


def _t(index: int, rate: float) -> float:
    return index / rate


def _trim(block: Block, t_from: float | None = None, t_to: float | None = None) -> Block | None:
    """The part of ``block`` with record time in ``[t_from, t_to)``; None if empty."""
    n = len(block.samples)
    lo, hi = 0, n
    if t_from is not None:
        lo = min(n, max(0, math.ceil(t_from * block.sample_rate - 1e-6) - block.first_index))
    if t_to is not None:
        hi = max(0, min(n, math.ceil(t_to * block.sample_rate - 1e-6) - block.first_index))
    if hi <= lo:
        return None
    if lo == 0 and hi == n:
        return block
    return Block(
        stamp_ns=block.stamp_ns + round(lo * _NS / block.sample_rate),
        sensor_id=block.sensor_id,
        frame_id=block.frame_id,
        quantity=block.quantity,
        unit=block.unit,
        sample_rate=block.sample_rate,
        first_index=block.first_index + lo,
        samples=block.samples[lo:hi],
    )


class TriggeredRecorder:
    """Pre-trigger ring buffer, trigger state machine, one bag per firing (see module docstring).

    Parameters
    ----------
    out_dir : path
        Directory of the firing bags (created).
    condition : TriggerCondition or None
        None: only manual :meth:`start`/:meth:`stop`.
    pre, post : float
        Pre-trigger and post-trigger times, s.
    test_id : str
        Appended to the bag names.
    max_duration : float
        A firing longer than this is stopped (with a note), s.
    on_closed : callable, optional
        Called with the :class:`FiringResult` after each bag is closed.
    """

    def __init__(
        self,
        out_dir: str | Path,
        condition: TriggerCondition | None,
        *,
        pre: float = 0.2,
        post: float = 1.0,
        test_id: str = '',
        max_duration: float = 600.0,
        on_closed: Callable[[FiringResult], None] | None = None,
        log: Callable[[str, str], None] | None = None,
    ) -> None:
        for name, v, lo in (('--pre', pre, 0.0), ('--post', post, 0.0), ('max_duration', max_duration, 1e-3)):
            if not (math.isfinite(v) and v >= lo) or v > 3600:
                raise DaqError(f'{name}: {v!r} s is not in [{lo:g}, 3600]')
        if test_id and not re.fullmatch(r'[\w.-]+', test_id):
            raise DaqError(f'--test-id: {test_id!r} may hold only letters, digits, _ . -')
        self.out_dir = Path(out_dir)
        try:
            self.out_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise DaqError(f'-o: cannot create {self.out_dir} ({exc.strerror})') from None
        self.condition = condition
        self.pre, self.post, self.max_duration = float(pre), float(post), float(max_duration)
        self.test_id = test_id
        self.on_closed = on_closed
        self._log = log or (lambda level, text: None)
        self._ring: dict[str, deque[Block]] = {}
        self._latest_t: dict[str, float] = {}
        self._record: RecordStart | None = None
        self._firing: _Firing | None = None
        self.results: list[FiringResult] = []
        self._manual_stop = False

    # ------------------------------------------------------------------ state
    @property
    def state(self) -> str:
        """``'armed'``, ``'recording'`` or ``'stopping'`` (other channels not yet at the stop time)."""
        if self._firing is None:
            return 'armed'
        return 'recording' if self._firing.stop_t is None else 'stopping'

    def record_start(self, rs: RecordStart) -> None:
        """A new record: a firing in progress is closed (incomplete), the ring buffer restarts."""
        if self._firing is not None:
            self._firing.result.notes.append(f'record {rs.record} started during the firing ({rs.reason})')
            self._close(complete=False)
        self._record = rs
        self._ring.clear()
        self._latest_t.clear()

    def gap(self, gap: Gap) -> None:
        """Count a gap (written into the bag if it falls inside the firing)."""
        f = self._firing
        if f is None:
            return
        f.result.gaps.append(
            {
                'sensor_id': gap.sensor_id,
                'index': gap.index,
                'missing': gap.missing,
                'reason': gap.reason,
                'frames': gap.frames,
                'estimated': gap.estimated,
            }
        )
        f.result.complete = False
        ch = self._channel_info(gap.sensor_id)
        stamp = f.result.trigger_stamp_ns
        if ch is not None:
            stamp = f.result.trigger_stamp_ns + round((gap.index / ch - f.result.trigger_time_s) * _NS)
        f.bag.write_gap(gap, stamp)

    def _channel_info(self, name: str) -> float | None:
        if self._record is None:
            return None
        for c in self._record.channels:
            if c.name == name:
                return c.sample_rate
        return None

    def feed(self, block: Block) -> None:
        """One record block (any channel)."""
        rate = block.sample_rate
        end_t = _t(block.end_index, rate)
        self._latest_t[block.sensor_id] = end_t
        ring = self._ring.setdefault(block.sensor_id, deque())
        ring.append(block)
        while ring and _t(ring[0].end_index, rate) < end_t - self.pre - 1.0 / rate:
            ring.popleft()
        f = self._firing
        cond = self.condition
        is_trigger = cond is not None and block.sensor_id == cond.channel
        if f is None:
            if is_trigger:
                mask = cond.holds(block.samples)
                if mask.any():
                    k = int(np.argmax(mask))
                    self._begin(block, k, 'trigger')
                    self._after_trigger_block(block, mask)
            return
        if is_trigger and f.stop_t is None:
            self._after_trigger_block(block, cond.holds(block.samples))
        if self._firing is f:
            self._write_into(f, block)
            self._check_done()

    def _after_trigger_block(self, block: Block, mask: np.ndarray) -> None:
        f = self._firing
        if f is None or f.stop_t is not None:
            return
        rate = block.sample_rate
        if mask.any():
            last = len(mask) - 1 - int(np.argmax(mask[::-1]))
            f.last_true_t = _t(block.first_index + last + 1, rate)  # first sample back below
        end_t = _t(block.end_index, rate)
        if not self._manual_stop and end_t >= f.last_true_t + self.post:
            self._set_stop(f.last_true_t + self.post)
        elif end_t - f.result.start_time_s > self.max_duration:
            f.result.notes.append(
                f'stopped after max_duration {self.max_duration:g} s (condition still held)'
            )
            self._set_stop(end_t)

    def _set_stop(self, t: float) -> None:
        f = self._firing
        assert f is not None
        f.stop_t = t
        f.stopping_since = time.monotonic()
        for name in self._ring:
            if f.written_t.get(name, -math.inf) >= t:
                f.done.add(name)  # already written up to (or past) the stop time
        self._check_done()

    def _write_into(self, f: _Firing, block: Block) -> None:
        if block.sensor_id in f.done:
            return
        part = _trim(block, f.result.start_time_s, f.stop_t)
        if part is not None:
            f.bag.write_block(part)
            st = f.result.channels.setdefault(
                block.sensor_id,
                {'samples': 0, 'first_index': part.first_index, 'sample_rate': part.sample_rate},
            )
            st['samples'] += len(part.samples)
            st['end_index'] = part.end_index
            f.written_t[block.sensor_id] = _t(part.end_index, part.sample_rate)
        if f.stop_t is not None and _t(block.end_index, block.sample_rate) >= f.stop_t:
            f.done.add(block.sensor_id)

    def _check_done(self) -> None:
        f = self._firing
        if f is None or f.stop_t is None:
            return
        if set(self._ring) <= f.done:
            self._close(complete=f.result.complete)

    def poll(self, *, wait: float = 2.0) -> None:
        """Close a stopping firing whose other channels did not reach the stop time within ``wait`` s."""
        f = self._firing
        if f is not None and f.stop_t is not None and time.monotonic() - f.stopping_since > wait:
            missing = sorted(set(self._ring) - f.done)
            f.result.notes.append(f'channels {", ".join(missing)} did not reach the stop time')
            self._close(complete=False)

    # ------------------------------------------------------------------ begin / end
    def _name(self, stamp_ns: int) -> Path:
        t = datetime.fromtimestamp(stamp_ns / _NS, UTC)
        base = (
            t.strftime('%Y%m%dT%H%M%S')
            + f'.{t.microsecond // 1000:03d}Z'
            + (f'_{self.test_id}' if self.test_id else '')
        )
        path = self.out_dir / base
        k = 2
        while path.exists() or path.with_name(path.name + '.json').exists():
            path = self.out_dir / f'{base}_{k}'
            k += 1
        return path

    def _begin(self, block: Block, k: int, reason: str) -> None:
        rate = block.sample_rate
        trig_t = _t(block.first_index + k, rate)
        trig_stamp = block.stamp_ns + round(k * _NS / rate)
        start_t = max(0.0, trig_t - self.pre)
        rs = self._record
        firing = rs.firing if rs is not None else FiringInfo()
        what = self.condition.text if reason == 'trigger' and self.condition else reason
        desc = (firing.description + '; ' if firing.description else '') + f'{reason}: {what}'
        firing = FiringInfo(
            motor=firing.motor,
            propellant=firing.propellant,
            grain_temperature=firing.grain_temperature,
            scenario=firing.scenario or self.test_id,
            description=desc,
            definition_yaml=firing.definition_yaml,
        )
        path = self._name(trig_stamp)
        start_stamp = trig_stamp - round((trig_t - start_t) * _NS)
        bag = FiringBag(path, firing, start_stamp)
        result = FiringResult(
            bag=path,
            reason=reason,
            trigger=what,
            record=rs.record if rs else 0,
            trigger_time_s=trig_t,
            start_time_s=start_t,
            stop_time_s=math.nan,
            trigger_stamp_ns=trig_stamp,
            pre=self.pre,
            post=self.post,
        )
        self._firing = _Firing(bag=bag, result=result)
        self._log(
            'info',
            f'{reason} ({what}) at record time {trig_t:.6f} s: recording {path.name} from {start_t:.6f} s',
        )
        pending = sorted((b for ring in self._ring.values() for b in ring), key=lambda b: b.available_ns)
        for b in pending:
            self._write_into(self._firing, b)

    def start(self) -> str:
        """Manual start (service): record from now minus ``pre``; returns a message."""
        if self._firing is not None:
            return f'already recording {self._firing.result.bag.name}'
        ref = self._reference_block()
        if ref is None:
            return 'no data yet: nothing to record'
        self._manual_stop = True
        self._begin(ref, len(ref.samples) - 1, 'manual')
        return f'recording {self._firing.result.bag.name}'

    def stop(self) -> str:
        """Manual stop (service): end the firing at the latest sample received; returns a message."""
        f = self._firing
        if f is None:
            return 'not recording'
        self._manual_stop = False
        name = f.result.bag.name
        t = min(self._latest_t.values()) if self._latest_t else f.result.start_time_s
        self._set_stop(max(t, f.result.start_time_s))
        if self._firing is f:
            self.poll(wait=-1)
        return f'stopped {name}'

    def _reference_block(self) -> Block | None:
        name = self.condition.channel if self.condition and self.condition.channel in self._ring else None
        if name is None and self._ring:
            name = next(iter(self._ring))
        if name is None or not self._ring[name]:
            return None
        return self._ring[name][-1]

    def end_of_data(self) -> None:
        """The sender ended its session (BYE): a firing in progress ends with the data.

        Nothing is missing, so it stays complete if it had no gap; the note says that the
        stream stopped before the post-trigger time had elapsed.
        """
        f = self._firing
        if f is None:
            return
        if f.stop_t is None:
            end = max(self._latest_t.values()) if self._latest_t else f.result.start_time_s
            below = f.last_true_t if f.last_true_t > -math.inf else end
            f.result.notes.append(
                f'stream ended {max(0.0, end - below):.3f} s after the condition stopped '
                f'holding (post {self.post:g} s)'
                if self._manual_stop is False
                else 'stream ended during a manual recording'
            )
            f.stop_t = end
        self._close(complete=f.result.complete)

    def close(self) -> None:
        """Shutdown: close a firing in progress (marked incomplete if it had not stopped)."""
        if self._firing is not None:
            if self._firing.stop_t is None:
                self._firing.result.notes.append('acquisition stopped during the firing')
            self._close(complete=False)

    def _close(self, *, complete: bool) -> None:
        f = self._firing
        assert f is not None
        self._firing = None
        self._manual_stop = False
        r = f.result
        r.complete = complete and r.complete
        ends = [st.get('end_index', 0) / st['sample_rate'] for st in r.channels.values()]
        r.stop_time_s = f.stop_t if f.stop_t is not None else (max(ends) if ends else r.start_time_s)
        try:
            f.bag.close()
        finally:
            r.summary_path.write_text(json.dumps(r.to_json(), indent=1))
            self.results.append(r)
            self._log(
                'info' if r.complete else 'warn',
                f'firing {r.bag.name}: {r.start_time_s:.3f} to {r.stop_time_s:.3f} s, '
                + ', '.join(f'{k} {int(v["samples"])} samples' for k, v in r.channels.items())
                + (
                    ''
                    if r.complete
                    else ' (INCOMPLETE: '
                    + '; '.join(
                        [*(f'{g["missing"]} {g["sensor_id"]} samples missing' for g in r.gaps), *r.notes]
                    )
                    + ')'
                ),
            )
            if self.on_closed is not None:
                self.on_closed(r)
