"""From decoded frames to record blocks: sessions, records, gap accounting, re-blocking.

A *session* is what one sender streams under one ``session_id`` (a TCP connection, or a
UDP sender; a reconnect with the same id continues it). A *record* is what the graph
sees: channels with ``first_index`` counted from the record's first sample. One
:class:`Assembler` turns the frames of successive sessions into record blocks:

* sequence numbers and per-channel sample indices are checked on every frame. Missing
  frames or samples (UDP loss, a TCP reconnect after the kernel dropped a buffer, a ring
  buffer overflow) become a :class:`Gap` with the exact count of missing samples: the
  next block's ``first_index`` jumps by that count, nothing is interpolated.
* a new ``session_id`` with the same channels and firing (DAQ restart) continues the
  record after a gap whose length is the elapsed time (DAQ clock when both sides carry
  DAQ timestamps, else the receiver's) times the rate, at least one sample
  (``estimated=True``).
* a different channel set or rate, or another firing, starts a new record (index 0) with a
  :class:`Notice`.
* BYE gives each channel's final index: a lost tail is a gap too.

Blocks are re-cut to ``block_duration`` (``0``: one block per DATA section, as sent) and
stamped with the DAQ time of their first sample when the sender gives one, else with the
receiver's clock anchored at the record's first sample. This module never imports rclpy.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from srm_stand.bag_io import FIRING_TOPIC, PRESSURE_BLOCK_TOPIC, THRUST_BLOCK_TOPIC, Block, FiringInfo
from srm_stand.daq.protocol import NO_TIME, Bye, ChannelSpec, Data, Hello
from srm_stand.errors import DaqProtocolError

__all__ = [
    'FIRING_TOPIC',
    'Assembler',
    'ChannelStats',
    'Gap',
    'Notice',
    'RecordStart',
    'block_topic',
]

_NS = 1_000_000_000
#: A forward jump of a channel's sample index by more than this much time is not a gap but
#: a broken sender (the record would be padded by days of nothing).
MAX_GAP_S = 3600.0


def block_topic(quantity: str) -> str:
    """SampleBlock topic of a quantity: pressure and force on the canonical topics, others on
    ``/stand/<quantity>/block`` (e.g. ``/stand/acceleration/block``)."""
    if quantity == 'pressure':
        return PRESSURE_BLOCK_TOPIC
    if quantity == 'force':
        return THRUST_BLOCK_TOPIC
    safe = ''.join(c if c.isalnum() or c == '_' else '_' for c in quantity.lower()) or 'other'
    return f'/stand/{safe}/block'


@dataclass(frozen=True, slots=True)
class Gap:
    """Samples of one channel that never arrived (counted, never bridged).

    Attributes
    ----------
    sensor_id : str
    record : int
        Record number.
    index : int
        Record index of the first missing sample.
    missing : int
        Number of missing samples.
    reason : str
        ``'lost frames'`` (sequence gap), ``'reconnect'``, ``'daq restart'``, ``'tail lost'``.
    frames : int
        Frames missing from the sequence at this point (0 when unknown).
    estimated : bool
        True when ``missing`` comes from elapsed time (DAQ restart), not from indices.
    """

    sensor_id: str
    record: int
    index: int
    missing: int
    reason: str
    frames: int = 0
    estimated: bool = False

    def text(self) -> str:
        est = ' (estimated from elapsed time)' if self.estimated else ''
        fr = f', {self.frames} frame(s)' if self.frames else ''
        return (
            f'gap: {self.sensor_id} record {self.record}: {self.missing} samples missing at index '
            f'{self.index} ({self.reason}{fr}){est}'
        )


@dataclass(frozen=True, slots=True)
class Notice:
    """Something the operator must read (new record, refused sender, ...)."""

    level: str  # 'info', 'warn', 'error'
    text: str


@dataclass(frozen=True, slots=True)
class RecordStart:
    """A new record begins: its channels and what is fired (publish ``/stand/firing``)."""

    record: int
    channels: tuple[ChannelSpec, ...]
    firing: FiringInfo
    stamp_ns: int
    reason: str


@dataclass(slots=True)
class ChannelStats:
    """Counters of one record channel."""

    sensor_id: str
    samples: int = 0
    missing: int = 0
    gaps: int = 0
    duplicates: int = 0
    blocks: int = 0


@dataclass(slots=True)
class _Chan:
    spec: ChannelSpec
    topic: str
    block_size: int
    next_record: int = 0  # record index of the next expected sample
    offset: int | None = None  # record index = session index + offset (None: first data)
    t_ref_ns: int | None = None  # stamp of record index t_ref_index
    t_ref_index: int = 0
    pieces: list[np.ndarray] = field(default_factory=list)
    buffered: int = 0
    buf_start: int = 0  # record index of the first buffered sample
    last_session_index: int | None = None
    stats: ChannelStats | None = None


def _same_channels(a: tuple[ChannelSpec, ...], b: tuple[ChannelSpec, ...]) -> bool:
    key = [(c.name, c.quantity, c.unit, c.sample_rate, c.frame_id) for c in a]
    return key == [(c.name, c.quantity, c.unit, c.sample_rate, c.frame_id) for c in b]


def _firing(h: Hello) -> FiringInfo:
    return FiringInfo(
        motor=h.motor,
        propellant=h.propellant,
        grain_temperature=h.grain_temperature,
        scenario=h.scenario,
        description=h.description or (f'live: {h.stream}' if h.stream else 'live acquisition'),
        definition_yaml=h.definition_yaml,
    )


def _firing_key(h: Hello) -> tuple:
    f = _firing(h)
    return (f.motor, f.propellant, repr(f.grain_temperature), f.scenario, f.description, f.definition_yaml)


Event = Block | Gap | Notice | RecordStart


class Assembler:
    """Frames of successive sessions in, record blocks, gaps and notices out.

    Parameters
    ----------
    block_duration : float
        Length of the published blocks, s (0 = one block per DATA section as received).
    clock_ns : callable
        Wall clock, ns since the epoch (stamps when the sender gives no DAQ time).
    """

    def __init__(self, *, block_duration: float = 0.01, clock_ns: Callable[[], int] = time.time_ns) -> None:
        if not (block_duration >= 0 and np.isfinite(block_duration)):
            raise DaqProtocolError(f"parameter 'block_duration': {block_duration!r} s must be >= 0")
        self.block_duration = float(block_duration)
        self._clock = clock_ns
        self.record = -1
        self._chans: list[_Chan] = []
        self._hello: Hello | None = None
        self.session_id: int | None = None
        self._next_seq = 0
        self._restart: tuple[int, int | None] | None = None  # (wall ns of last data, daq ns of expected)
        self._last_data_wall = 0
        self._peer = ''
        self._reconnected = False
        self._pending_lost = 0
        self.frames = 0
        self.frames_lost = 0
        self.frames_duplicate = 0
        self.sessions = 0
        self.stats: dict[str, ChannelStats] = {}
        self.records_stats: list[dict[str, ChannelStats]] = []

    # ------------------------------------------------------------------ sessions
    @property
    def channels(self) -> tuple[ChannelSpec, ...]:
        """Channels of the current record."""
        return tuple(c.spec for c in self._chans)

    def on_hello(self, hello: Hello, *, peer: str = '') -> list[Event]:
        """A session starts (or a sender repeats its HELLO / reconnects)."""
        out: list[Event] = []
        same_session = hello.session_id == self.session_id
        same_chans = self._hello is not None and _same_channels(hello.channels, self._hello.channels)
        same_firing = self._hello is not None and _firing_key(hello) == _firing_key(self._hello)
        if same_session and same_chans:
            # UDP repeats HELLO; a TCP reconnect resumes: the sequence continues from the sender's count.
            if hello.sequence > self._next_seq:
                self._pending_lost += hello.sequence - self._next_seq
                self.frames_lost += hello.sequence - self._next_seq
            self._next_seq = max(self._next_seq, hello.sequence + 1)
            if peer and peer != self._peer:
                self._reconnected = True
                self._peer = peer
            return out
        out.extend(self.flush())
        if self._hello is not None and same_chans and same_firing:
            self._restart = (self._last_data_wall, None)
            for c in self._chans:
                c.offset = None
                c.last_session_index = None
            out.append(
                Notice(
                    'warn',
                    f'new session {hello.session_id:#x}{" from " + peer if peer else ""} '
                    f'with the same channels: DAQ restart, record {self.record} continues '
                    'after a gap',
                )
            )
        else:
            if self._hello is not None:
                what = 'channel set or rate changed' if not same_chans else 'another firing'
                out.append(
                    Notice(
                        'warn',
                        f'{what} (session {hello.session_id:#x}): record {self.record} '
                        f'ends, record {self.record + 1} starts',
                    )
                )
            out.append(self._new_record(hello))
        self._hello = hello
        self._peer = peer
        self._reconnected = False
        self._pending_lost = 0
        self.session_id = hello.session_id
        self._next_seq = hello.sequence + 1
        self.sessions += 1
        return out

    def _new_record(self, hello: Hello) -> RecordStart:
        self.record += 1
        self._restart = None
        self.stats = {}
        self.records_stats.append(self.stats)
        self._chans = []
        for spec in hello.channels:
            size = max(1, round(self.block_duration * spec.sample_rate)) if self.block_duration > 0 else 0
            st = ChannelStats(spec.name)
            self.stats[spec.name] = st
            self._chans.append(_Chan(spec=spec, topic=block_topic(spec.quantity), block_size=size, stats=st))
        stamp = hello.t0_ns if hello.t0_ns != NO_TIME else self._clock()
        return RecordStart(
            record=self.record,
            channels=hello.channels,
            firing=_firing(hello),
            stamp_ns=stamp,
            reason='first session' if self.record == 0 else 'changed',
        )

    def on_data(self, data: Data) -> list[Event]:
        """A DATA frame of the current session."""
        if data.session_id != self.session_id or self._hello is None:
            raise DaqProtocolError(f'DATA for session {data.session_id:#x} without its HELLO')
        out: list[Event] = []
        seq = data.sequence
        lost_frames, self._pending_lost = self._pending_lost, 0
        reconnected, self._reconnected = self._reconnected, False
        if seq < self._next_seq:
            self.frames_duplicate += 1
        elif seq > self._next_seq:
            lost_frames += seq - self._next_seq
            self.frames_lost += seq - self._next_seq
        self._next_seq = max(self._next_seq, seq + 1)
        self.frames += 1
        now = self._clock()
        if self._restart is not None:
            self._apply_restart(data, now, out)
        for sec in data.sections:
            c = self._chans[sec.channel]
            n = sec.raw.size
            if c.offset is None:
                c.offset = c.next_record - sec.first_index
            first = sec.first_index + c.offset
            raw = sec.raw
            if first < c.next_record:  # overlap or duplicate (resent after a reconnect, reordered)
                skip = c.next_record - first
                c.stats.duplicates += min(skip, n)
                if skip >= n:
                    continue
                raw, first, n = raw[skip:], first + skip, n - skip
            elif first > c.next_record:
                missing = first - c.next_record
                if missing > MAX_GAP_S * c.spec.sample_rate:
                    raise DaqProtocolError(
                        f'DATA: channel {c.spec.name!r}: sample index jumps by {missing} '
                        f'({missing / c.spec.sample_rate:.0f} s, more than {MAX_GAP_S:g} s)'
                    )
                out.extend(self._flush_chan(c))
                reason = 'reconnect' if reconnected else 'lost frames' if lost_frames else 'index jump'
                out.append(self._gap(c, missing, reason, lost_frames))
            if sec.daq_time_ns != NO_TIME:
                c.t_ref_ns, c.t_ref_index = int(sec.daq_time_ns), first
            elif c.t_ref_ns is None:
                c.t_ref_ns = now - round(n * _NS / c.spec.sample_rate)
                c.t_ref_index = first
            values = c.spec.to_si(raw)
            c.stats.samples += n
            c.last_session_index = sec.first_index + sec.raw.size
            out.extend(self._append(c, first, values))
        self._last_data_wall = now
        return out

    def _apply_restart(self, data: Data, now: int, out: list[Event]) -> None:
        """First DATA after a DAQ restart: skip the record forward by the elapsed time."""
        last_wall, _ = self._restart
        self._restart = None
        for sec in data.sections:
            c = self._chans[sec.channel]
            expected_ns = None
            if c.t_ref_ns is not None:
                expected_ns = c.t_ref_ns + round((c.next_record - c.t_ref_index) * _NS / c.spec.sample_rate)
            if sec.daq_time_ns != NO_TIME and expected_ns is not None:
                elapsed = (sec.daq_time_ns - expected_ns) / _NS
            else:
                elapsed = (now - last_wall) / _NS - sec.raw.size / c.spec.sample_rate
            break
        for c in self._chans:
            missing = max(1, round(max(0.0, elapsed) * c.spec.sample_rate))
            missing = min(missing, int(MAX_GAP_S * c.spec.sample_rate))
            out.extend(self._flush_chan(c))
            out.append(self._gap(c, missing, 'daq restart', 0, estimated=True))
            c.offset = None

    def _gap(self, c: _Chan, missing: int, reason: str, frames: int, *, estimated: bool = False) -> Gap:
        g = Gap(
            sensor_id=c.spec.name,
            record=self.record,
            index=c.next_record,
            missing=missing,
            reason=reason,
            frames=frames,
            estimated=estimated,
        )
        c.next_record += missing
        c.stats.missing += missing
        c.stats.gaps += 1
        return g

    def on_bye(self, bye: Bye) -> list[Event]:
        """The sender ends its session: check each channel's final index, flush partial blocks."""
        out: list[Event] = []
        if bye.session_id != self.session_id:
            return out
        if bye.sequence > self._next_seq:
            lost = bye.sequence - self._next_seq
            self.frames_lost += lost
        for c, end in zip(self._chans, bye.end_indices, strict=False):
            have = c.last_session_index if c.last_session_index is not None else 0
            if c.offset is None and c.last_session_index is None:
                have = 0
            if end > have:
                out.extend(self._flush_chan(c))
                out.append(self._gap(c, end - have, 'tail lost', 0))
        out.extend(self.flush())
        self.session_id = None
        return out

    def on_disconnect(self) -> list[Event]:
        """The connection dropped without BYE: flush what was received (a reconnect may resume)."""
        return self.flush()

    # ------------------------------------------------------------------ blocks
    def _append(self, c: _Chan, first: int, values: np.ndarray) -> list[Event]:
        if c.block_size == 0:
            c.next_record = first + values.size
            return [self._block(c, first, values)]
        if not c.buffered:
            c.buf_start = first
        c.pieces.append(values)
        c.buffered += values.size
        c.next_record = first + values.size
        out: list[Event] = []
        if c.buffered >= c.block_size:
            allv = c.pieces[0] if len(c.pieces) == 1 else np.concatenate(c.pieces)
            full = (allv.size // c.block_size) * c.block_size
            for k in range(0, full, c.block_size):
                out.append(self._block(c, c.buf_start + k, allv[k : k + c.block_size]))
            rest = allv[full:]
            c.pieces = [rest] if rest.size else []
            c.buffered = rest.size
            c.buf_start += full
        return out

    def _flush_chan(self, c: _Chan) -> list[Event]:
        if not c.buffered:
            return []
        allv = c.pieces[0] if len(c.pieces) == 1 else np.concatenate(c.pieces)
        c.pieces, c.buffered = [], 0
        return [self._block(c, c.buf_start, allv)]

    def flush(self) -> list[Event]:
        """Emit every partially filled block (end of session, gap)."""
        out: list[Event] = []
        for c in self._chans:
            out.extend(self._flush_chan(c))
        return out

    def _block(self, c: _Chan, first: int, values: np.ndarray) -> Block:
        stamp = c.t_ref_ns + round((first - c.t_ref_index) * _NS / c.spec.sample_rate)
        c.stats.blocks += 1
        return Block(
            stamp_ns=int(stamp),
            sensor_id=c.spec.name,
            frame_id=c.spec.frame_id,
            quantity=c.spec.quantity,
            unit=c.spec.unit,
            sample_rate=float(c.spec.sample_rate),
            first_index=int(first),
            samples=values,
        )

    def summary(self) -> dict[str, object]:
        """Counters: frames, lost/duplicate frames, sessions, records, per channel of every record."""
        return {
            'frames': self.frames,
            'frames_lost': self.frames_lost,
            'frames_duplicate': self.frames_duplicate,
            'sessions': self.sessions,
            'records': self.record + 1,
            'channels': [
                {
                    name: {
                        'samples': s.samples,
                        'missing': s.missing,
                        'gaps': s.gaps,
                        'duplicates': s.duplicates,
                        'blocks': s.blocks,
                    }
                    for name, s in rec.items()
                }
                for rec in self.records_stats
            ],
        }
