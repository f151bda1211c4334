"""Chamber pressure from any bag: canonical SampleBlocks or standard ROS messages, as blocks.

Drivers publish pressure as ``sensor_msgs/msg/FluidPressure`` (one message per sample, or
decimated), ``std_msgs/msg/Float64MultiArray`` / ``Float32MultiArray`` blocks or
``std_msgs/msg/Float64`` values. :func:`iter_pressure_blocks` turns any of them into
:class:`srm_stand.bag_io.Block` objects (what ``srm analyze``, ``srm report`` and the replay
consume), streaming (memory bounded by one block and the rate estimate), so such bags are
analysed and played without ``srm import``.

* **Topic**: the canonical ``/stand/pressure/block`` if present; else the only
  FluidPressure topic; else the only numeric std_msgs topic whose name contains
  ``press``; else the only numeric topic; otherwise :class:`PressureSourceError` asks for
  ``--topic`` and lists the candidates.
* **Rate**: ``sample_rate`` if given, else the median step of the header stamps
  (FluidPressure) or of the log times (Float64; for arrays, samples per message over the
  log-time step), over the first :data:`RATE_MESSAGES` messages.
* **Index**: sample ``k`` of a per-sample topic has ``first_index = round((t_k - t_0) fs)``
  (a missing message is a gap, a repeated stamp a dropped duplicate); array blocks follow
  each other (a log-time jump of more than 1.5 blocks is a gap).
* **Sensor id**: the topic name and the ``frame_id`` (``/chamber/pressure:head_end``; the
  topic alone without a frame id). Units: FluidPressure is Pa by definition; the others
  carry no unit: ``unit`` (``--pressure-unit``, default Pa) converts them.
* **Plausibility** (numeric topics, whose unit is the user's word): the largest ``|p|`` in
  Pa must lie in ``srm_stand.importers.common.PLAUSIBLE_PA`` (1 kPa .. 60 MPa, the range
  ``srm import`` applies), else :class:`PressureSourceError` names the topic, the peak in the
  declared unit and in Pa, the range, the unit that would fit and ``--pressure-unit`` (or
  ``--no-plausibility``). Streaming: a block above the range stops the stream before it is
  yielded; a record whose peak stays below it fails after its last block (before any result).

This module never imports rclpy.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from srm_stand import bag_io
from srm_stand.errors import BagError
from srm_stand.importers.common import PLAUSIBLE_PA, PRESSURE_UNITS, canonical_unit

__all__ = [
    'FLOAT32_ARRAY',
    'FLOAT64',
    'FLOAT64_ARRAY',
    'FLUID_PRESSURE',
    'STD_PRESSURE_TYPES',
    'PressureSource',
    'PressureSourceError',
    'SampleBlockStream',
    'check_pressure_unit',
    'choose_pressure_topic',
    'iter_pressure_blocks',
    'read_pressure_channels',
    'replayable_pressure_topic',
    'sample_block_stream',
    'sensor_id_for',
]

FLUID_PRESSURE = 'sensor_msgs/msg/FluidPressure'
FLOAT64 = 'std_msgs/msg/Float64'
FLOAT64_ARRAY = 'std_msgs/msg/Float64MultiArray'
FLOAT32_ARRAY = 'std_msgs/msg/Float32MultiArray'
STD_PRESSURE_TYPES = (FLUID_PRESSURE, FLOAT64_ARRAY, FLOAT32_ARRAY, FLOAT64)
_NUMERIC = (FLOAT64_ARRAY, FLOAT32_ARRAY, FLOAT64)
#: messages read to estimate the sample rate before the first block is yielded
RATE_MESSAGES = 2000
#: Pa per unit, lower-case names (srm import's table: NIST SP 811 psi)
_UNITS = {k.lower(): v for k, v in PRESSURE_UNITS.items()}


class PressureSourceError(BagError):
    """No usable pressure topic, an ambiguous one, a rate that cannot be known, or values
    implausible for the declared unit."""


def check_pressure_unit(
    peak_pa: float,
    *,
    unit: str,
    where: str,
    flag: str = '--pressure-unit',
    override: str = '--no-plausibility',
) -> None:
    """Raise :class:`PressureSourceError` if ``peak_pa`` (largest ``|p|``, Pa) is implausible for
    a motor record read in ``unit`` (see the module docstring). ``where`` names the topic;
    ``flag`` and ``override`` are the option names of the command (``srm play``: parameters)."""
    lo, hi = PLAUSIBLE_PA
    if lo <= peak_pa <= hi:
        return
    name = canonical_unit(unit)
    raw = peak_pa / PRESSURE_UNITS[name]
    fits = [u for u, f in PRESSURE_UNITS.items() if 1e5 <= raw * f <= hi and u != name]
    hint = f'; did you mean {flag} {fits[0]}?' if fits else ''
    raise PressureSourceError(
        f'{where}: implausible pressure for {flag} {name}: peak {raw:.6g} {name} = {peak_pa:.6g} Pa, '
        f'outside {lo:.0e}..{hi:.0e} Pa for a motor record{hint} (or {override})'
    )


@dataclass(frozen=True, slots=True)
class PressureSource:
    """The pressure topic of a bag: name, normalised type, and how it was chosen."""

    topic: str
    msgtype: str
    reason: str

    @property
    def canonical(self) -> bool:
        """True for SampleBlocks (no conversion)."""
        return self.msgtype == bag_io.SAMPLE_BLOCK_TYPE


def sensor_id_for(topic: str, frame_id: str) -> str:
    """Sensor id of a standard-message channel: ``topic:frame_id`` (the topic alone without one)."""
    return f'{topic}:{frame_id}' if frame_id else topic


def choose_pressure_topic(
    path: str | Path, topics: dict[str, str], topic: str | None = None
) -> PressureSource:
    """The pressure topic among ``topics`` (name -> type); see the module docstring.

    Raises
    ------
    PressureSourceError
        ``topic`` absent or not a pressure type; no candidate; several candidates.
    """
    norm = {t: bag_io.normalize_type(m) for t, m in topics.items()}
    usable = (bag_io.SAMPLE_BLOCK_TYPE, *STD_PRESSURE_TYPES)
    if topic:
        if topic not in norm:
            raise PressureSourceError(
                f'{path}: no topic {topic!r} (topics: {", ".join(sorted(norm)) or "none"})'
            )
        if norm[topic] not in usable:
            raise PressureSourceError(
                f'{path}: topic {topic} is {norm[topic]}, not a pressure type ({", ".join(usable)})'
            )
        return PressureSource(topic, norm[topic], 'given')
    if norm.get(bag_io.PRESSURE_BLOCK_TOPIC) == bag_io.SAMPLE_BLOCK_TYPE:
        return PressureSource(bag_io.PRESSURE_BLOCK_TOPIC, bag_io.SAMPLE_BLOCK_TYPE, 'canonical')
    fluid = sorted(t for t, m in norm.items() if m == FLUID_PRESSURE)
    numeric = sorted(t for t, m in norm.items() if m in _NUMERIC)
    named = [t for t in numeric if 'press' in t.lower()]
    for group, why in (
        (fluid, 'the only FluidPressure topic'),
        (named, "the only numeric topic named 'press'"),
        (numeric, 'the only numeric topic'),
    ):
        if len(group) == 1:
            return PressureSource(group[0], norm[group[0]], why)
        if len(group) > 1:
            listing = ', '.join(f'{t} [{norm[t]}]' for t in group)
            raise PressureSourceError(
                f'{path}: several pressure-like topics ({listing}); choose one with --topic'
            )
    listing = ', '.join(f'{t} [{m}]' for t, m in sorted(norm.items())) or 'none'
    raise PressureSourceError(
        f'{path}: no pressure topic (no {bag_io.SAMPLE_BLOCK_TYPE} on {bag_io.PRESSURE_BLOCK_TOPIC}, no '
        f'FluidPressure, Float64MultiArray, Float32MultiArray or Float64 topic); topics: {listing}'
    )


def _stamp_ns(msg: Any) -> int:
    st = msg.header.stamp
    return int(st.sec) * 1_000_000_000 + int(st.nanosec)


def _values(msgtype: str, msg: Any) -> np.ndarray:
    if msgtype == FLUID_PRESSURE:
        return np.array([float(msg.fluid_pressure)])
    if msgtype == FLOAT64:
        return np.array([float(msg.data)])
    return np.asarray(msg.data, dtype=np.float64).ravel()


def iter_pressure_blocks(
    path: str | Path,
    *,
    topic: str | None = None,
    sample_rate: float | None = None,
    unit: str = 'Pa',
    block_duration: float = 0.01,
    on_count: Callable[[int], None] | None = None,
    on_source: Callable[[PressureSource, str], None] | None = None,
    damaged: list[Any] | None = None,
    plausibility: bool = True,
    flags: tuple[str, str] = ('--pressure-unit', '--no-plausibility'),
) -> Iterator[bag_io.Block]:
    """Pressure blocks of any bag, in log-time order (see the module docstring).

    ``on_source(source, how_the_rate_was_found)`` is called once before the first block.
    ``damaged``: as :func:`srm_stand.bag_io.iter_blocks` (canonical SampleBlocks only).
    ``unit``: of numeric (std_msgs) topics, one of Pa, kPa, MPa, bar, psi; ``plausibility``:
    check their values against it (:func:`check_pressure_unit`; ``flags``: the names of the
    unit option and of its override in the messages).

    Raises
    ------
    PressureSourceError, srm_stand.errors.BagError
        No or an ambiguous pressure topic, unknown unit, a rate that cannot be estimated,
        an unreadable bag.
    """
    reader = bag_io.open_reader(path)
    try:
        topics = {c.topic: c.msgtype for c in reader.connections}
        src = choose_pressure_topic(path, topics, topic)
        count = sum(int(c.msgcount or 0) for c in reader.connections if c.topic == src.topic)
    finally:
        reader.close()
    if on_count is not None:
        on_count(count)
    if src.canonical:  # bag_io's reader (damaged chunks)
        if on_source is not None:
            on_source(src, 'block sample_rate')
        yield from bag_io.iter_blocks(path, topic=src.topic, damaged=damaged)
        return
    factor = 1.0
    if src.msgtype != FLUID_PRESSURE:
        if unit.lower() not in _UNITS:
            raise PressureSourceError(
                f'{path}: unknown --pressure-unit {unit!r} (use Pa, kPa, MPa, bar or psi)'
            )
        factor = _UNITS[unit.lower()]
    elif unit.lower() != 'pa':
        raise PressureSourceError(
            f'{path}: topic {src.topic}: FluidPressure is in Pa by definition, --pressure-unit says {unit}'
        )
    reader = bag_io.open_reader(path)
    check = plausibility and src.msgtype != FLUID_PRESSURE
    where = f'{path}: topic {src.topic}'
    peak = 0.0
    try:
        for b in _std_blocks(
            path,
            reader,
            src,
            sample_rate=sample_rate,
            factor=factor,
            block_duration=block_duration,
            on_source=on_source,
        ):
            if check and b.samples.size:
                finite = b.samples[np.isfinite(b.samples)]
                if finite.size:
                    peak = max(peak, float(np.abs(finite).max()))
                    if peak > PLAUSIBLE_PA[1]:  # too high: stop before the block is used
                        check_pressure_unit(peak, unit=unit, where=where, flag=flags[0], override=flags[1])
            yield b
        if check:  # too low: only known at the end
            check_pressure_unit(peak, unit=unit, where=where, flag=flags[0], override=flags[1])
    finally:
        reader.close()


def _pending_block(topic: str, *, frame_id: str, fs: float, t0_ns: int, first: int,
                   samples: list[float]) -> bag_io.Block:
    """A pressure SampleBlock (Pa) of per-sample values gathered from ``topic``: sample
    ``first`` of the record is stamped ``t0_ns + first / fs``."""
    return bag_io.Block(
        stamp_ns=int(t0_ns + round(first * (1e9 / fs))),
        sensor_id=sensor_id_for(topic, frame_id),
        frame_id=frame_id,
        quantity='pressure',
        unit='Pa',
        sample_rate=fs,
        first_index=first,
        samples=np.asarray(samples, dtype=np.float64),
    )


def _std_blocks(
    path: str | Path,
    reader: Any,
    src: PressureSource,
    *,
    sample_rate: float | None,
    factor: float,
    block_duration: float,
    on_source: Callable[[PressureSource, str], None] | None,
) -> Iterator[bag_io.Block]:
    ts = bag_io.typestore()
    where = f'{path}: topic {src.topic}'
    per_sample = src.msgtype in (FLUID_PRESSURE, FLOAT64)

    def messages() -> Iterator[tuple[int, int, str, np.ndarray]]:
        for _conn, log_ns, raw in bag_io.iter_raw(reader, [src.topic]):
            msg = ts.deserialize_cdr(raw, src.msgtype)
            stamp = _stamp_ns(msg) if src.msgtype == FLUID_PRESSURE else 0
            frame = msg.header.frame_id if src.msgtype == FLUID_PRESSURE else ''
            yield log_ns, stamp or log_ns, frame, _values(src.msgtype, msg) * factor

    it = messages()
    head: list[tuple[int, int, str, np.ndarray]] = []
    for m in it:
        head.append(m)
        if len(head) >= RATE_MESSAGES:
            break
    if not head:
        raise PressureSourceError(f'{where}: no message')
    if sample_rate is not None:
        if not (np.isfinite(sample_rate) and sample_rate > 0):
            raise PressureSourceError(f'--sample-rate must be > 0 Hz, got {sample_rate}')
        fs, how = float(sample_rate), 'given (--sample-rate)'
    else:
        times = np.array([m[1] for m in head], dtype=np.int64)
        steps = np.diff(times)
        steps = steps[steps > 0]
        if steps.size == 0:
            raise PressureSourceError(
                f'{where}: one message or equal stamps: the sample rate is unknown; give --sample-rate'
            )
        step = float(np.median(steps)) * 1e-9
        if per_sample:
            fs = 1.0 / step
            how = 'header stamps' if src.msgtype == FLUID_PRESSURE else 'log times'
        else:
            sizes = np.array([m[3].size for m in head[1:]], dtype=float)
            fs = float(np.median(sizes)) / step
            how = 'log times (samples per message / step)'
        fs = float(np.round(fs, 6))
    if on_source is not None:
        on_source(src, how)

    def all_messages() -> Iterator[tuple[int, int, str, np.ndarray]]:
        yield from head
        yield from it

    size = max(1, round(block_duration * fs))
    t0: int | None = None
    next_index = 0
    pend: list[float] = []
    pend_first = 0
    pend_frame = ''
    last_log = None
    period_ns = 1e9 / fs

    def flush() -> Iterator[bag_io.Block]:
        nonlocal pend
        if pend:
            assert t0 is not None
            yield _pending_block(src.topic, frame_id=pend_frame, fs=fs, t0_ns=t0, first=pend_first,
                                 samples=pend)
            pend = []

    for log_ns, stamp, frame, vals in all_messages():
        if t0 is None:
            t0 = stamp
        if per_sample:
            idx = round((stamp - t0) / period_ns)
            if idx < next_index:
                continue  # repeated or older stamp: dropped
        else:
            idx = next_index
            if last_log is not None and log_ns - last_log > 1.5 * vals.size * period_ns and vals.size:
                idx = next_index + round((log_ns - last_log) / period_ns) - vals.size
            last_log = log_ns
        if pend and (idx != next_index or frame != pend_frame or len(pend) >= size):
            yield from flush()
        if not pend:
            pend_first, pend_frame = idx, frame
        pend.extend(vals.tolist())
        next_index = idx + vals.size
    yield from flush()


def read_pressure_channels(path: str | Path, **kwargs: Any) -> dict[str, bag_io.Channel]:
    """Whole pressure channels of any bag (:func:`iter_pressure_blocks` concatenated), by sensor id."""
    per: dict[str, list[bag_io.Block]] = {}
    for b in iter_pressure_blocks(path, **kwargs):
        per.setdefault(b.sensor_id, []).append(b)
    if not per:
        raise PressureSourceError(f'{path}: no pressure sample')
    return {sid: bag_io._concatenate(Path(path), blocks) for sid, blocks in per.items()}


class SampleBlockStream:
    """Standard-message pressure turned into SampleBlock messages inside a message stream (replay).

    Built by :func:`sample_block_stream` for a bag whose pressure comes only as standard
    messages; :meth:`convert` passes a log-time ordered stream of ``(topic, log_ns, raw)``
    through and inserts, on :data:`srm_stand.bag_io.PRESSURE_BLOCK_TOPIC`, the CDR of a
    SampleBlock each time ``block_duration`` of samples is complete (its log time: the
    message carrying its last sample). Indices come from the stamps against the bag's first
    one, so a seek (a stream that starts later) keeps them.
    """

    def __init__(
        self,
        path: Path,
        source: PressureSource,
        *,
        fs: float,
        t0_ns: int,
        factor: float,
        count: int,
        block_duration: float = 0.01,
    ) -> None:
        self.path, self.source, self.fs, self.t0_ns, self.factor = path, source, fs, t0_ns, factor
        self.size = max(1, round(block_duration * fs))
        self.block_count = (
            max(1, -(-count // self.size)) if source.msgtype in (FLUID_PRESSURE, FLOAT64) else count
        )

    @property
    def topic(self) -> str:
        """The standard-message topic read."""
        return self.source.topic

    def convert(
        self, stream: Iterator[tuple[str, int, bytes]], keep: set[str]
    ) -> Iterator[tuple[str, int, bytes]]:
        """``stream`` with SampleBlocks inserted; only topics in ``keep`` (and the blocks) come out."""
        ts = bag_io.typestore()
        src, fs = self.source, self.fs
        period_ns = 1e9 / fs
        per_sample = src.msgtype in (FLUID_PRESSURE, FLOAT64)
        pend: list[float] = []
        first = 0
        frame = ''
        nxt: int | None = None

        def block(log_ns: int) -> tuple[str, int, bytes]:
            b = _pending_block(src.topic, frame_id=frame, fs=fs, t0_ns=self.t0_ns, first=first,
                               samples=pend)
            raw = ts.serialize_cdr(bag_io.block_to_msg(b), bag_io.SAMPLE_BLOCK_TYPE)
            return bag_io.PRESSURE_BLOCK_TOPIC, log_ns, bytes(raw)

        last_log = 0
        for topic, log_ns, raw in stream:
            if topic != src.topic:
                yield topic, log_ns, raw
                continue
            if topic in keep:
                yield topic, log_ns, raw
            msg = ts.deserialize_cdr(raw, src.msgtype)
            vals = _values(src.msgtype, msg) * self.factor
            stamp = (_stamp_ns(msg) if src.msgtype == FLUID_PRESSURE else 0) or log_ns
            if per_sample:
                idx = round((stamp - self.t0_ns) / period_ns)
            else:
                idx = nxt if nxt is not None else round((log_ns - self.t0_ns) / period_ns)
            if nxt is not None and idx < nxt:
                continue  # repeated stamp
            fr = msg.header.frame_id if src.msgtype == FLUID_PRESSURE else ''
            if pend and (idx != nxt or fr != frame):
                yield block(last_log)
                pend = []
            if not pend:
                first, frame = idx, fr
            pend.extend(vals.tolist())
            nxt = idx + vals.size
            last_log = log_ns
            if len(pend) >= self.size:
                yield block(log_ns)
                pend = []
        if pend:
            yield block(last_log)


def replayable_pressure_topic(path: str | Path, topics: dict[str, str]) -> PressureSource | None:
    """The standard-message pressure topic a replay turns into SampleBlocks, from the topic
    names and types alone (``srm run`` decides with it whether the analysis node has data).

    None when the bag has ``/stand/pressure/block``, or no (or an ambiguous) pressure topic:
    FluidPressure, or a numeric topic whose name contains ``press`` (a lone numeric topic of
    another name is not taken for pressure in a replay).
    """
    norm = {t: bag_io.normalize_type(m) for t, m in topics.items()}
    if bag_io.PRESSURE_BLOCK_TOPIC in norm:
        return None
    try:
        src = choose_pressure_topic(path, norm)
    except PressureSourceError:
        return None
    if src.msgtype != FLUID_PRESSURE and 'press' not in src.topic.lower():
        return None
    return src


def sample_block_stream(
    path: str | Path, topics: dict[str, str], *, unit: str = 'Pa', plausibility: bool = True
) -> SampleBlockStream | None:
    """A :class:`SampleBlockStream` for a bag with standard-message pressure and no SampleBlocks.

    None when the bag has ``/stand/pressure/block``, or no (or an ambiguous) pressure topic
    (FluidPressure, or a numeric topic whose name contains ``press``), or its rate cannot be
    estimated: the replay then plays the bag as recorded. Numeric topics carry no unit:
    ``unit`` (``pressure_unit``, default Pa) converts them, and with ``plausibility`` their
    values are checked against it over the whole topic before anything is played.

    Raises
    ------
    PressureSourceError
        ``unit`` unknown (or not Pa for FluidPressure), or the numeric topic's values are
        implausible for it (:func:`check_pressure_unit`).
    """
    path = Path(path)
    src = replayable_pressure_topic(path, topics)
    if src is None:
        return None
    if unit.lower() not in _UNITS:
        raise PressureSourceError(f'{path}: unknown pressure_unit {unit!r} (use Pa, kPa, MPa, bar or psi)')
    if src.msgtype == FLUID_PRESSURE and unit.lower() != 'pa':
        raise PressureSourceError(
            f'{path}: topic {src.topic}: FluidPressure is in Pa by definition, pressure_unit says {unit}'
        )
    factor = 1.0 if src.msgtype == FLUID_PRESSURE else _UNITS[unit.lower()]
    try:
        gen = iter_pressure_blocks(
            path,
            topic=src.topic,
            unit=unit,
            plausibility=plausibility,
            flags=(
                'pressure_unit',
                'pressure_plausibility:=false; srm run: --pressure-unit, --no-plausibility',
            ),
        )
        first = next(gen, None)
        if src.msgtype != FLUID_PRESSURE and plausibility and first is not None:
            for _ in gen:  # the whole topic: implausible values raise before playing
                pass
        gen.close()
    except PressureSourceError as exc:
        if 'implausible' in str(exc):
            raise
        return None
    except BagError:
        return None
    if first is None:
        return None
    reader = bag_io.open_reader(path)
    try:
        count = sum(int(c.msgcount or 0) for c in reader.connections if c.topic == src.topic)
    finally:
        reader.close()
    t0 = int(first.stamp_ns - round(first.first_index * 1e9 / first.sample_rate))
    return SampleBlockStream(path, src, fs=first.sample_rate, t0_ns=t0, factor=factor, count=count)
