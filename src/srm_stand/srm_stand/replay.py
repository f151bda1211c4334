"""Replay of rosbag2 bags in record time, without ROS: reading, scheduling, decimation.

The replay node (:mod:`srm_stand.replay_node`) is a thin wrapper around the classes here:

* :class:`ReplayBag` reads any rosbag2 directory (MCAP or SQLite3) with ``rosbags`` and yields
  every message as the raw CDR bytes it was recorded with, in log-time order.
* :class:`Player` walks a window of the bag (start offset, playback duration, loop) and tells
  when each message is due on a wall clock (rate factor, pause/resume, seek, set-rate);
  ``rate = 0`` means as fast as possible (no deadline).
* :class:`Decimator` turns the SampleBlocks of one sensor into block means at a lower rate, the
  ``/stand/pressure`` (``sensor_msgs/FluidPressure``) and ``/stand/thrust``
  (``geometry_msgs/WrenchStamped``) streams.
* :class:`LatenessHistogram` keeps the publish lateness against the schedule in fixed memory.

*Record time* is ns since the bag's first message (``ReplayBag.start_ns``); positions given in
seconds (seek, status) use the same origin.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Collection, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from srm_stand.bag_io import (
    FIRING_TOPIC,
    PRESSURE_BLOCK_TOPIC,
    SAMPLE_BLOCK_TYPE,
    THRUST_BLOCK_TOPIC,
    Block,
    iter_raw,
    msg_to_block,
    normalize_type,
    open_reader,
    typestore,
)
from srm_stand.errors import ReplayError

__all__ = [
    'BLOCK_TOPICS',
    'STATE_FINISHED',
    'STATE_PAUSED',
    'STATE_PLAYING',
    'STATE_STOPPED',
    'BagMessage',
    'Decimator',
    'LatenessHistogram',
    'Player',
    'ReplayBag',
    'TopicInfo',
    'decode_block',
    'normalize_type',
    'parse_remaps',
]

#: Canonical high-rate topics whose messages are SampleBlocks.
BLOCK_TOPICS = (PRESSURE_BLOCK_TOPIC, THRUST_BLOCK_TOPIC)

# Mirror of srm_interfaces/msg/ReplayStatus state constants (no ROS import here).
STATE_STOPPED = 0
STATE_PLAYING = 1
STATE_PAUSED = 2
STATE_FINISHED = 3

_NS = 1_000_000_000


def parse_remaps(rules: Sequence[str]) -> dict[str, str]:
    """``{'from': 'to'}`` from ``'from:=to'`` strings (the ``remap`` parameter).

    Raises
    ------
    ReplayError
        A rule without ``:=`` or with an empty side.
    """
    out: dict[str, str] = {}
    for rule in rules:
        src, sep, dst = rule.partition(':=')
        if not sep or not src.strip() or not dst.strip():
            raise ReplayError(f"parameter 'remap': rule {rule!r} is not 'from:=to'")
        out[src.strip()] = dst.strip()
    return out


@dataclass(frozen=True, slots=True)
class TopicInfo:
    """One topic of a bag.

    Attributes
    ----------
    name : str
        Topic name as recorded.
    msgtype : str
        Normalised ``pkg/msg/Name``.
    count : int
        Messages recorded on it.
    reliable : bool or None
        Recorded publisher reliability (None if the bag does not say).
    transient_local : bool or None
        Recorded publisher durability (None if the bag does not say).
    """

    name: str
    msgtype: str
    count: int
    reliable: bool | None = None
    transient_local: bool | None = None

    @property
    def is_block(self) -> bool:
        """True for the SampleBlock topics the replay decodes."""
        return self.msgtype == SAMPLE_BLOCK_TYPE


@dataclass(frozen=True, slots=True)
class BagMessage:
    """One recorded message: topic, log time (ns, as in the bag) and raw CDR bytes."""

    topic: str
    log_ns: int
    raw: bytes


def _qos_flags(conn: Any) -> tuple[bool | None, bool | None]:
    profiles = getattr(getattr(conn, 'ext', None), 'offered_qos_profiles', None) or []
    if not profiles:
        return None, None
    qos = profiles[0]
    rel = getattr(qos.reliability, 'name', str(qos.reliability)).upper()
    dur = getattr(qos.durability, 'name', str(qos.durability)).upper()
    reliable = None if rel in ('UNKNOWN', 'SYSTEM_DEFAULT') else rel == 'RELIABLE'
    tl = None if dur in ('UNKNOWN', 'SYSTEM_DEFAULT') else dur == 'TRANSIENT_LOCAL'
    return reliable, tl


class ReplayBag:
    """A rosbag2 directory opened for replay (MCAP or SQLite3 storage, split files merged).

    Parameters
    ----------
    path : path
        The bag directory (the one holding ``metadata.yaml``).
    skip_damaged : bool
        False (default): every chunk is checked (CRC32) before anything plays and a damaged
        bag is refused with a one-line error naming the span. True: damaged chunks are
        skipped as they come (a gap in the replay), each passed to ``on_damage`` and kept
        in :attr:`damaged`.
    on_damage : callable, optional
        Called with each skipped :class:`srm_stand.integrity.DamagedSpan`.

    Raises
    ------
    ReplayError
        The bag cannot be opened, is damaged (without ``skip_damaged``), or holds no message.
    """

    def __init__(self, path: str | Path, *, skip_damaged: bool = False,
                 on_damage: Callable[[Any], None] | None = None, pressure_unit: str = 'Pa',
                 pressure_plausibility: bool = True) -> None:
        from srm_stand.integrity import damage_message, damaged_chunks

        self.path = Path(path)
        self.skip_damaged = skip_damaged
        self.damaged: list[Any] = []
        self._on_damage_cb = on_damage
        try:
            self._reader = open_reader(self.path)
        except Exception as exc:
            raise ReplayError(str(exc)) from None
        if not skip_damaged:
            spans = damaged_chunks(self._reader)
            if spans:
                origin = self._reader.start_time if self._reader.message_count else None
                self._reader.close()
                raise ReplayError(damage_message(self.path, spans, origin))
        conns = list(self._reader.connections)
        self.topics: dict[str, TopicInfo] = {}
        for conn in conns:
            rel, tl = _qos_flags(conn)
            prev = self.topics.get(conn.topic)
            count = int(conn.msgcount) + (prev.count if prev else 0)
            self.topics[conn.topic] = TopicInfo(conn.topic, normalize_type(conn.msgtype), count, rel, tl)
        if not self._reader.message_count:
            self._reader.close()
            raise ReplayError(f'{self.path}: bag holds no message (a recording stopped before its '
                              f"first chunk was written has nothing to replay; 'srm info {self.path}' "
                              'lists its topics)')
        self.start_ns = int(self._reader.start_time)
        # pressure recorded only as standard messages (FluidPressure, Float64[Multi]Array):
        # SampleBlocks made on the fly (srm_stand.pressure_sources), played on /stand/pressure/block
        from srm_stand.pressure_sources import PressureSourceError, sample_block_stream

        try:
            self._std = sample_block_stream(self.path, {t: i.msgtype for t, i in self.topics.items()},
                                            unit=pressure_unit, plausibility=pressure_plausibility)
        except PressureSourceError as exc:
            self._reader.close()
            raise ReplayError(str(exc)) from None
        if self._std is not None:
            self.topics[PRESSURE_BLOCK_TOPIC] = TopicInfo(PRESSURE_BLOCK_TOPIC, SAMPLE_BLOCK_TYPE,
                                                          self._std.block_count)
        # rosbags reports end_time as last log time + 1 ns.
        self.end_ns = int(self._reader.end_time) - 1

    @property
    def duration(self) -> float:
        """Record time from the first to the last message, s."""
        return (self.end_ns - self.start_ns) / _NS

    def close(self) -> None:
        """Close the bag files."""
        self._reader.close()

    def __enter__(self) -> ReplayBag:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def first_message(self, topic: str) -> BagMessage | None:
        """The first message recorded on ``topic`` (e.g. ``/stand/firing``), or None."""
        gen = self.messages(topics=[topic])
        try:
            return next(gen, None)
        finally:
            gen.close()  # type: ignore[attr-defined]

    def messages(self, *, start_ns: int | None = None, stop_ns: int | None = None,
                 topics: Collection[str] | None = None) -> Iterator[BagMessage]:
        """Messages with ``start_ns <= log_ns < stop_ns`` (bag time, ns), in log-time order.

        Storage files are read lazily, chunk by chunk, so memory stays flat however long
        the bag is.
        """
        wanted = self.topics if topics is None else topics
        on_damage = self._skipped if self.skip_damaged else None
        if self._std is not None and PRESSURE_BLOCK_TOPIC in wanted:
            keep = set(wanted) - {PRESSURE_BLOCK_TOPIC}
            raw_stream = ((conn.topic, ts, raw) for conn, ts, raw in iter_raw(
                self._reader, keep | {self._std.topic}, start_ns=start_ns, stop_ns=stop_ns,
                on_damage=on_damage))
            return (BagMessage(t, ts, raw) for t, ts, raw in self._std.convert(raw_stream, keep))
        return (BagMessage(conn.topic, ts, raw)
                for conn, ts, raw in iter_raw(self._reader, wanted, start_ns=start_ns, stop_ns=stop_ns,
                                              on_damage=on_damage))

    def _skipped(self, span: Any) -> None:
        if span not in self.damaged:
            self.damaged.append(span)
        if self._on_damage_cb is not None:
            self._on_damage_cb(span)


def decode_block(raw: bytes) -> Block:
    """A :class:`~srm_stand.bag_io.Block` from the CDR bytes of a SampleBlock."""
    return msg_to_block(typestore().deserialize_cdr(raw, SAMPLE_BLOCK_TYPE))


class Decimator:
    """Block means of one sensor's SampleBlocks at a lower rate.

    ``n = round(sample_rate / rate)`` consecutive samples are averaged (NaN ignored; a
    window of NaN only gives no value). Samples left over at the end of a block are carried
    into the next one when it is contiguous (``first_index`` continues); a gap, a seek or a
    loop restarts the windows.

    Parameters
    ----------
    rate : float
        Output rate, Hz (> 0).
    """

    def __init__(self, rate: float) -> None:
        if not rate > 0:
            raise ReplayError(f'decimation rate must be > 0 Hz, got {rate!r}')
        self.rate = float(rate)
        self._carry = np.empty(0)
        self._carry_stamp_ns = 0
        self._next_index: int | None = None

    def reset(self) -> None:
        """Forget leftover samples."""
        self._carry = np.empty(0)
        self._next_index = None

    def feed(self, block: Block) -> tuple[np.ndarray, np.ndarray]:
        """Feed one block; returns ``(stamps_ns, means)`` of the windows it completed.

        A mean's stamp is the mean acquisition time of its window (window centre), ns.
        """
        fs = block.sample_rate
        n = max(1, round(fs / self.rate))
        period_ns = _NS / fs
        if self._next_index is not None and block.first_index == self._next_index and self._carry.size:
            samples = np.concatenate((self._carry, block.samples))
            stamp0 = self._carry_stamp_ns
        else:
            samples = block.samples
            stamp0 = block.stamp_ns
        self._next_index = block.end_index
        full = samples.size // n
        used = full * n
        self._carry = samples[used:].copy()
        self._carry_stamp_ns = stamp0 + round(used * period_ns)
        if not full:
            return np.empty(0, dtype=np.int64), np.empty(0)
        win = samples[:used].reshape(full, n)
        valid = np.isfinite(win)
        counts = valid.sum(axis=1)
        sums = np.where(valid, win, 0.0).sum(axis=1)
        keep = counts > 0
        means = sums[keep] / counts[keep]
        k = np.nonzero(keep)[0]
        stamps = stamp0 + np.round((k * n + (n - 1) / 2) * period_ns).astype(np.int64)
        return stamps, means


class LatenessHistogram:
    """Publish lateness against the schedule, in fixed memory (10 µs bins up to 1 s).

    Lateness ``publish time - deadline``; early publishes (negative) count in bin 0.
    """

    BIN_NS = 10_000
    NBINS = 100_000

    def __init__(self) -> None:
        self.counts = np.zeros(self.NBINS + 1, dtype=np.int64)
        self.n = 0
        self.max_ns = 0
        self.sum_ns = 0

    def add(self, lateness_ns: int) -> None:
        """Count one publish that was ``lateness_ns`` late."""
        lateness_ns = max(0, int(lateness_ns))
        self.counts[min(lateness_ns // self.BIN_NS, self.NBINS)] += 1
        self.n += 1
        self.sum_ns += lateness_ns
        self.max_ns = max(self.max_ns, lateness_ns)

    def percentile(self, q: float) -> float:
        """Upper edge of the bin holding the ``q``-th percentile, s (0 if empty)."""
        if not self.n:
            return 0.0
        idx = int(np.searchsorted(np.cumsum(self.counts), q / 100 * self.n))
        return min((idx + 1) * self.BIN_NS, self.max_ns) / _NS

    def summary(self) -> dict[str, float]:
        """``{'n', 'mean_s', 'p50_s', 'p99_s', 'p999_s', 'max_s'}``."""
        return {'n': self.n, 'mean_s': self.sum_ns / self.n / _NS if self.n else 0.0,
                'p50_s': self.percentile(50), 'p99_s': self.percentile(99),
                'p999_s': self.percentile(99.9), 'max_s': self.max_ns / _NS}


class Player:
    """Which bag message is next and when it is due: the replay schedule.

    The played *window* is ``[start_offset, start_offset + duration)`` in record time
    (``duration = 0``: to the end of the bag, last message included). Wall deadlines follow
    ``wall = anchor_wall + (record - anchor_record) / rate``; pause, resume, seek, set-rate
    and loop wrap-around re-anchor that line, so pacing never drifts. ``rate = 0`` plays as
    fast as possible: :meth:`deadline_ns` returns None.

    Not thread-safe: the node guards it with a lock. Every control call increments
    :attr:`generation`, so a waiter can tell that its deadline is stale.

    Parameters
    ----------
    bag : ReplayBag
    rate : float
        Rate factor (1.0 live pace, 0.0 as fast as possible).
    start_offset, duration : float
        Window, s of record time.
    loop : bool
        Start over at the window start after its end.
    start_paused : bool
        Begin in the paused state.
    topics : collection of str, optional
        Topics to play (default all).
    clock_ns : callable
        Monotonic wall clock, ns (injectable for tests).
    """

    def __init__(self, bag: ReplayBag, *, rate: float = 1.0, start_offset: float = 0.0,
                 duration: float = 0.0, loop: bool = False, start_paused: bool = False,
                 topics: Collection[str] | None = None,
                 clock_ns: Callable[[], int] = time.monotonic_ns) -> None:
        _check_rate(rate)
        if not 0 <= start_offset <= bag.duration:
            raise ReplayError(f"parameter 'start_offset': {start_offset:g} s is outside the bag "
                              f'(0 to {bag.duration:g} s)')
        if duration < 0:
            raise ReplayError(f"parameter 'duration': {duration:g} s is negative")
        self.bag = bag
        self.rate = float(rate)
        self.loop = loop
        self.topics = None if topics is None else set(topics)
        self._clock = clock_ns
        self.window_start_ns = bag.start_ns + round(start_offset * _NS)
        self.window_end_ns = (bag.end_ns + 1 if duration == 0
                              else min(bag.end_ns + 1, self.window_start_ns + round(duration * _NS)))
        self.state = STATE_PAUSED if start_paused else STATE_STOPPED
        self._started = False
        self.generation = 0
        self.loop_count = 0
        self.messages_published = 0
        self._iter: Iterator[BagMessage] | None = None
        self._next: BagMessage | None = None
        self._position_ns = self.window_start_ns  # bag time of the playhead
        self._anchor_wall = 0
        self._anchor_rec = self.window_start_ns

    # -- positions ---------------------------------------------------------------------
    @property
    def start(self) -> float:
        """Window start, s of record time."""
        return (self.window_start_ns - self.bag.start_ns) / _NS

    @property
    def end(self) -> float:
        """Window end, s of record time."""
        return (min(self.window_end_ns, self.bag.end_ns) - self.bag.start_ns) / _NS

    @property
    def position(self) -> float:
        """Record time of the playhead (last published message, or seek target), s."""
        return (self._position_ns - self.bag.start_ns) / _NS

    def clock_ns(self) -> int:
        """Bag time (ns, as in the bag) that ``/clock`` should show now.

        Playing at a rate: the schedule's record time now, kept inside the window and never
        past the next message. Paused, as fast as possible, or finished: the playhead.
        """
        if self.state != STATE_PLAYING or self.rate == 0:
            return self._position_ns
        now = self._anchor_rec + round((self._clock() - self._anchor_wall) * self.rate)
        upper = self._next.log_ns if self._next is not None else self.window_end_ns
        return max(self._position_ns, min(now, upper))

    # -- iteration ---------------------------------------------------------------------
    def _open(self, start_ns: int) -> None:
        if self._iter is not None:
            self._iter.close()  # type: ignore[attr-defined]
        self._iter = self.bag.messages(start_ns=start_ns, stop_ns=self.window_end_ns, topics=self.topics)
        self._next = None

    def start_playback(self) -> None:
        """Anchor the schedule at now; the first call starts (or arms, if paused) playback."""
        if self._started:
            return
        self._started = True
        self._open(self.window_start_ns)
        self.peek()  # read ahead before anchoring: opening the first chunk must not make it late
        self._anchor(self.window_start_ns)
        if self.state == STATE_STOPPED:
            self.state = STATE_PLAYING
        self.generation += 1

    def _anchor(self, record_ns: int) -> None:
        self._anchor_wall = self._clock()
        self._anchor_rec = record_ns

    def peek(self) -> BagMessage | None:
        """The next message to publish (wrapping around when looping), None at the end."""
        if not self._started:
            self.start_playback()
        if self._next is not None:
            return self._next
        if self.state == STATE_FINISHED:
            return None
        assert self._iter is not None
        nxt = next(self._iter, None)
        if nxt is None and self.loop:
            # The next loop's window start is due when this loop's window end is.
            wall_end = self._wall_for(self.window_end_ns)
            self.loop_count += 1
            self._open(self.window_start_ns)
            nxt = next(self._iter, None)
            if wall_end is not None:
                self._anchor_wall, self._anchor_rec = wall_end, self.window_start_ns
            self._position_ns = self.window_start_ns
        if nxt is None:
            self.state = STATE_FINISHED
            self.generation += 1
            return None
        self._next = nxt
        return nxt

    def _wall_for(self, record_ns: int) -> int | None:
        if self.rate == 0:
            return None
        return self._anchor_wall + round((record_ns - self._anchor_rec) / self.rate)

    def deadline_ns(self, msg: BagMessage) -> int | None:
        """Monotonic wall time (ns) at which ``msg`` is due; None = now (as fast as possible)."""
        return self._wall_for(msg.log_ns)

    def pop(self) -> BagMessage:
        """Consume the message returned by :meth:`peek`."""
        msg = self._next if self._next is not None else self.peek()
        if msg is None:
            raise ReplayError('replay: no message left to publish')
        self._next = None
        self._position_ns = msg.log_ns
        self.messages_published += 1
        return msg

    # -- control -----------------------------------------------------------------------
    def pause(self) -> bool:
        """Pause; False if not playing."""
        if self.state != STATE_PLAYING:
            return False
        self._position_ns = self.clock_ns()
        self.state = STATE_PAUSED
        self.generation += 1
        return True

    def resume(self) -> bool:
        """Resume from the paused position; False if not paused."""
        if self.state != STATE_PAUSED:
            return False
        self.state = STATE_PLAYING
        if not self._started:
            self.start_playback()
        self._anchor(self._position_ns)
        self.generation += 1
        return True

    def seek(self, t: float) -> None:
        """Move the playhead to record time ``t`` s (inside the window); a finished replay plays on.

        Raises
        ------
        ReplayError
            ``t`` is outside the played window.
        """
        if not np.isfinite(t):  # NaN/inf from a service request: round() would raise ValueError
            raise ReplayError(f'seek: {t!r} s is not a time ({self.start:g} to {self.end:g} s)')
        target = self.bag.start_ns + round(t * _NS)
        if not self.window_start_ns <= target <= self.window_end_ns:
            raise ReplayError(f'seek: {t:g} s is outside the played window '
                              f'({self.start:g} to {self.end:g} s)')
        if not self._started:
            self.start_playback()
        self._open(target)
        self._position_ns = target
        self._anchor(target)
        if self.state == STATE_FINISHED:
            self.state = STATE_PLAYING
        self.generation += 1

    def set_rate(self, rate: float) -> None:
        """Change the rate factor from now on (0 = as fast as possible).

        Raises
        ------
        ReplayError
            Negative, non-finite or absurd (> 1000) rate.
        """
        _check_rate(rate)
        here = self.clock_ns() if self.rate > 0 else self._position_ns
        self.rate = float(rate)
        self._anchor(here)
        self.generation += 1

    def close(self) -> None:
        """Release the bag iterator."""
        if self._iter is not None:
            self._iter.close()  # type: ignore[attr-defined]
            self._iter = None


MAX_RATE = 1000.0


def _check_rate(rate: float) -> None:
    if not (np.isfinite(rate) and 0 <= rate <= MAX_RATE):
        raise ReplayError(f"parameter 'rate': {rate!r} is not in [0, {MAX_RATE:g}] (0 = as fast as possible)")


#: Topics the replay publishes itself instead of scheduling (latched at start).
LATCHED_TOPICS = (FIRING_TOPIC,)
