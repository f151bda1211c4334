"""rosbag2 (MCAP, SQLite3) and ROS 1 bags whose pressure topic is a supported type.

Supported pressure types: ``srm_interfaces/msg/SampleBlock`` (blocks, unit field),
``sensor_msgs/msg/FluidPressure`` (``fluid_pressure`` in Pa; times from the header stamp,
else the log time) and ``std_msgs/msg/Float64`` (log times; ``--unit`` required). The
rate of per-sample topics comes from their (uniform) times. A ``/stand/firing``
FiringInfo in the source is carried over.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from srm_stand import bag_io
from srm_stand.bag_io import SAMPLE_BLOCK_TYPE, Channel, FiringInfo
from srm_stand.errors import BagError, DaqImportError
from srm_stand.importers.common import (
    ImportOptions,
    check_nan_runs,
    check_plausible_pressure,
    check_plausible_rate,
    force_factor,
    pressure_factor,
    uniform_rate,
)
from srm_stand.pressure_sources import sensor_id_for

__all__ = ['PRESSURE_TYPES', 'read_bag']

FLUID_PRESSURE = 'sensor_msgs/msg/FluidPressure'
FLOAT64 = 'std_msgs/msg/Float64'
WRENCH = 'geometry_msgs/msg/WrenchStamped'
PRESSURE_TYPES = (SAMPLE_BLOCK_TYPE, FLUID_PRESSURE, FLOAT64)
_THRUST_TYPES = (SAMPLE_BLOCK_TYPE, WRENCH, FLOAT64)


class _Source:
    """Uniform view of a ROS 1 or ROS 2 bag: connections, typestore, messages."""

    def __init__(self, path: Path, damaged: list[Any] | None = None) -> None:
        self.path = path
        self.ros1 = path.is_file() and path.suffix == '.bag'
        self.damaged = damaged          # None: damaged data raises; a list: skipped spans (--skip-damaged)
        self.topic_damage: list[Any] = []   # the spans met while reading the current topic
        try:
            if self.ros1:
                from rosbags.rosbag1 import Reader as Reader1
                from rosbags.typesys import Stores, get_types_from_msg, get_typestore

                self.reader = Reader1(path)
                self.reader.open()
                self.store = get_typestore(Stores.ROS1_NOETIC)
                extra: dict[str, Any] = {}
                for conn in self.reader.connections:
                    if conn.msgtype not in self.store.types and conn.msgdef.data:
                        extra.update(get_types_from_msg(conn.msgdef.data, conn.msgtype))
                self.store.register(extra)
            else:   # bag_io's opener: a cut file or a damaged summary (CRC) is named, with the fix
                self.reader = bag_io.open_reader(path)
                self.store = bag_io.typestore()
        except BagError as exc:
            raise DaqImportError(str(exc)) from None
        except Exception as exc:  # rosbags raises several unrelated types for bad bags
            from srm_stand.integrity import diagnose_unopenable

            with contextlib.suppress(OSError):
                specific = diagnose_unopenable(path)
                if specific is not None:
                    raise DaqImportError(str(specific)) from None
            hint = ' (a killed recording? run: srm record --recover DIR)' if 'end magic' in str(exc) else ''
            raise DaqImportError(f'{path}: cannot open bag ({bag_io._exc_text(exc)}){hint}') from None

    def topics(self) -> dict[str, str]:
        return {c.topic: bag_io.normalize_type(c.msgtype) for c in self.reader.connections}

    def _skipped(self, span: Any) -> None:
        self.topic_damage.append(span)
        known = {(s.file, s.offset) for s in self.damaged or ()}
        if self.damaged is not None and (span.file, span.offset) not in known:
            self.damaged.append(span)

    def messages(self, topic: str) -> Iterator[tuple[int, Any]]:
        self.topic_damage = []
        on_damage = None if self.damaged is None else self._skipped
        for conn, log_ns, raw in bag_io.iter_raw(self.reader, [topic], on_damage=on_damage):
            if self.ros1:
                yield log_ns, self.store.deserialize_ros1(raw, conn.msgtype)
            else:  # old rosbag2 bags name types pkg/Type; decoded with the schema the bag recorded
                store = bag_io.conn_typestore(conn)
                yield log_ns, store.deserialize_cdr(raw, bag_io.normalize_type(conn.msgtype))

    def close(self) -> None:
        self.reader.close()


def _pick_topic(src: _Source, options: ImportOptions) -> tuple[str, str]:
    topics = src.topics()
    if options.topic:
        if options.topic not in topics:
            raise DaqImportError(
                f'{src.path}: no topic {options.topic!r} (topics: {", ".join(sorted(topics))})')
        msgtype = topics[options.topic]
        if msgtype not in PRESSURE_TYPES:
            raise DaqImportError(f'{src.path}: topic {options.topic} is {msgtype}, not a pressure type '
                               f'({", ".join(PRESSURE_TYPES)})')
        return options.topic, msgtype
    for preferred in PRESSURE_TYPES[:2]:
        found = sorted(t for t, m in topics.items() if m == preferred and t != bag_io.THRUST_BLOCK_TOPIC)
        if len(found) == 1:
            return found[0], preferred
        if len(found) > 1:
            raise DaqImportError(
                f'{src.path}: several {preferred} topics ({", ".join(found)}); choose with --topic')
    floats = sorted(t for t, m in topics.items() if m == FLOAT64)
    if len(floats) == 1 and options.unit:
        return floats[0], FLOAT64
    listing = ', '.join(f'{t} [{m}]' for t, m in sorted(topics.items())) or 'none'
    raise DaqImportError(f'{src.path}: no pressure topic (SampleBlock, FluidPressure, or Float64 with '
                       f'--topic and --unit); topics: {listing}')


def _stamp_ns(msg: Any) -> int:
    stamp = msg.header.stamp
    sec = getattr(stamp, 'sec', None)
    if sec is None:       # ROS 1 time
        return int(stamp.secs) * 1_000_000_000 + int(stamp.nsecs)
    return int(sec) * 1_000_000_000 + int(stamp.nanosec)


def _per_sample(src: _Source, topic: str, msgtype: str, options: ImportOptions, *,
                pressure: bool) -> Channel:
    where = f'{src.path}: topic {topic}'
    times: list[int] = []
    values: list[float] = []
    frames: set[str] = set()
    for log_ns, msg in src.messages(topic):
        if msgtype == FLUID_PRESSURE:
            stamp = _stamp_ns(msg)
            times.append(stamp or log_ns)
            values.append(float(msg.fluid_pressure))
            frames.add(str(msg.header.frame_id))
        elif msgtype == WRENCH:
            stamp = _stamp_ns(msg)
            times.append(stamp or log_ns)
            values.append(float(msg.wrench.force.x))
        else:
            times.append(log_ns)
            values.append(float(msg.data))
    if not values:
        raise DaqImportError(f'{where}: no message')
    t_ns = np.array(times, dtype=np.int64)
    x = np.array(values, dtype=np.float64)
    holes = np.zeros(len(x), dtype=bool)
    if src.topic_damage:   # --skip-damaged: the messages of the damaged chunks are a NaN gap
        t_ns, x, holes, rate = _fill_damage(t_ns, x, src.topic_damage, where=where, options=options)
    else:
        rate = uniform_rate((t_ns - t_ns[0]) / 1e9, where=where, tolerance=options.time_tolerance,
                            line_of=lambda i: i, what='message')
    if pressure:
        if msgtype == FLOAT64:
            if not options.unit:
                raise DaqImportError(f'{where}: std_msgs/Float64 carries no unit; give --unit')
            unit = options.unit
        else:
            unit = 'Pa'
            if options.unit and options.unit != 'Pa':
                raise DaqImportError(
                    f'{where}: FluidPressure is in Pa by definition, --unit says {options.unit}')
        x = x * pressure_factor(unit, where)
        check_nan_runs(np.where(holes, 0.0, x), where=where, max_run=options.max_nan_run, what='message')
        if options.plausibility:
            check_plausible_pressure(x, unit=unit, where=where)
        check_plausible_rate(rate, where=where, how='message times', options=options)
        # the message's frame_id is kept; with the topic it names the sensor (as srm analyze does)
        frame = sorted(frames)[0] if len(frames) == 1 else ''
        sid, quantity, si = options.sensor_id or sensor_id_for(topic, frame), 'pressure', 'Pa'
        return Channel(sensor_id=sid, frame_id=options.frame_id or frame, quantity=quantity, unit=si,
                       sample_rate=rate, t0_ns=round(options.t0 * 1e9) if options.t0 is not None
                       else int(t_ns[0]), samples=x, gaps=_gaps(holes))
    else:
        unit = 'N'
        if msgtype == FLOAT64:
            if not options.thrust_unit:
                raise DaqImportError(f'{where}: std_msgs/Float64 carries no unit; give --thrust-unit')
            unit = options.thrust_unit
        x = x * force_factor(unit, where)
        check_nan_runs(np.where(holes, 0.0, x), where=where, max_run=options.max_nan_run, what='message')
        sid, quantity, si = 'thrust', 'force', 'N'
    t0 = round(options.t0 * 1e9) if options.t0 is not None else int(t_ns[0])
    return Channel(sensor_id=sid, frame_id=options.frame_id, quantity=quantity, unit=si,
                   sample_rate=rate, t0_ns=t0, samples=x, gaps=_gaps(holes))


def _gaps(holes: np.ndarray) -> list[tuple[int, int]]:
    """``Channel.gaps`` ((index, missing) runs) of a hole mask."""
    edges = np.flatnonzero(np.diff(np.concatenate(([0], holes.view(np.int8), [0]))))
    return [(int(a), int(b - a)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _fill_damage(t_ns: np.ndarray, x: np.ndarray, spans: list[Any], *, where: str,
                 options: ImportOptions) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Per-sample messages with damaged chunks skipped: the rate from the intact runs between
    the holes (each must be uniform), the holes filled with NaN on that time base.

    Returns ``(t_ns, x, holes, rate)`` on the complete, uniform time base.
    """
    dt = np.diff(t_ns)
    cut = np.zeros(len(dt), dtype=bool)
    for sp in spans:   # a step across a damaged span's record times is a hole, not a time-base fault
        lo = -np.inf if sp.start_ns is None else sp.start_ns
        hi = np.inf if sp.end_ns is None else sp.end_ns
        cut |= (t_ns[1:] >= lo) & (t_ns[:-1] <= hi) & (dt > 1.5 * np.median(dt))
    runs = np.split(np.arange(len(t_ns)), np.flatnonzero(cut) + 1)
    periods = []
    for run in runs:
        if len(run) >= 2:
            rate = uniform_rate((t_ns[run] - t_ns[run[0]]) / 1e9, where=where,
                                tolerance=options.time_tolerance, line_of=lambda i, r=run: int(r[0]) + i,
                                what='message')
            periods.append((len(run), 1e9 / rate))
    if not periods:
        raise DaqImportError(f'{where}: too few intact messages around the damaged data to know the rate')
    period = sum(n * p for n, p in periods) / sum(n for n, _ in periods)
    pos = np.rint((t_ns - t_ns[0]) / period).astype(np.int64)
    if np.any(np.diff(pos) <= 0):
        raise DaqImportError(f'{where}: message times do not fit one time base around the damaged data')
    full = np.full(int(pos[-1]) + 1, np.nan)
    full[pos] = x
    holes = np.ones(len(full), dtype=bool)
    holes[pos] = False
    t_full = t_ns[0] + np.rint(np.arange(len(full)) * period).astype(np.int64)
    return t_full, full, holes, 1e9 / period


def _blocks(src: _Source, topic: str, options: ImportOptions, *, pressure: bool) -> list[Channel]:
    where = f'{src.path}: topic {topic}'
    per_sensor: dict[str, list[bag_io.Block]] = {}
    for _, msg in src.messages(topic):
        block = bag_io.msg_to_block(msg)
        per_sensor.setdefault(block.sensor_id, []).append(block)
    if not per_sensor:
        raise DaqImportError(f'{where}: no message')
    out = []
    for sid, blocks in per_sensor.items():
        try:
            ch = bag_io._concatenate(src.path, blocks)  # same gap/overlap rules as read_channels
        except BagError as exc:
            raise DaqImportError(str(exc)) from None
        cw = f'{where}: sensor {sid!r}'
        factor = pressure_factor(ch.unit, cw) if pressure else force_factor(ch.unit, cw)
        ch.samples = ch.samples * factor
        gap_nan = np.zeros(len(ch.samples), dtype=bool)
        for start, missing in ch.gaps:
            gap_nan[start - ch.first_index:start - ch.first_index + missing] = True
        # recorded gaps are known holes (listed in Channel.gaps), not DAQ NaN runs
        check_nan_runs(np.where(gap_nan, 0.0, ch.samples), where=cw, max_run=options.max_nan_run,
                       what='sample')
        if pressure and options.plausibility:
            check_plausible_pressure(ch.samples, unit='Pa', where=cw)
        ch.unit = 'Pa' if pressure else 'N'
        ch.quantity = 'pressure' if pressure else 'force'
        if options.t0 is not None:
            ch.t0_ns = round(options.t0 * 1e9)
        out.append(ch)
    return out


def _firing(src: _Source) -> FiringInfo | None:
    if src.topics().get(bag_io.FIRING_TOPIC) != 'srm_interfaces/msg/FiringInfo':
        return None
    for _, m in src.messages(bag_io.FIRING_TOPIC):
        return FiringInfo(motor=m.motor, propellant=m.propellant,
                          grain_temperature=float(m.grain_temperature), scenario=m.scenario,
                          description=m.description, definition_yaml=m.definition_yaml)
    return None


def read_bag(path: Path, options: ImportOptions, *,
             damaged: list[Any] | None = None) -> tuple[list[Channel], FiringInfo | None]:
    """Channels (Pa, N) and the FiringInfo (if any) of a ROS 1 or ROS 2 bag.

    ``damaged``: None, damaged data raises DaqImportError (the damaged span and the fix in
    one line); a list (``--skip-damaged``), damaged chunks are skipped, their
    ``srm_stand.integrity.DamagedSpan`` appended, and the missing samples become a gap
    (:attr:`~srm_stand.bag_io.Channel.gaps`).

    Raises
    ------
    DaqImportError
        The bag cannot be opened, has no (or an ambiguous) pressure topic, a Float64 topic
        without unit, non-uniform times, NaN runs or implausible values (topic named).
    """
    src = _Source(path, damaged)
    try:
        topic, msgtype = _pick_topic(src, options)
        channels = (_blocks(src, topic, options, pressure=True) if msgtype == SAMPLE_BLOCK_TYPE
                    else [_per_sample(src, topic, msgtype, options, pressure=True)])
        topics = src.topics()
        thrust_topic = options.thrust_topic
        if thrust_topic is None and topics.get(bag_io.THRUST_BLOCK_TOPIC) == SAMPLE_BLOCK_TYPE \
                and topic != bag_io.THRUST_BLOCK_TOPIC:
            thrust_topic = bag_io.THRUST_BLOCK_TOPIC
        if thrust_topic is not None:
            ttype = topics.get(thrust_topic)
            if ttype is None:
                raise DaqImportError(f'{path}: no thrust topic {thrust_topic!r}')
            if ttype not in _THRUST_TYPES:
                raise DaqImportError(f'{path}: thrust topic {thrust_topic} is {ttype}, not one of '
                                   f'{", ".join(_THRUST_TYPES)}')
            channels += (_blocks(src, thrust_topic, options, pressure=False) if ttype == SAMPLE_BLOCK_TYPE
                         else [_per_sample(src, thrust_topic, ttype, options, pressure=False)])
        firing = _firing(src)
    except DaqImportError:
        raise
    except BagError as exc:  # damaged data (DamagedBagError): its own line names span and fix
        raise DaqImportError(str(exc)) from None
    except Exception as exc:  # a message that does not deserialize
        raise DaqImportError(f'{path}: cannot read messages ({bag_io._exc_text(exc)})') from None
    finally:
        src.close()
    return channels, firing
