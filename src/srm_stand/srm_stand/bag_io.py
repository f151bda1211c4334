"""Canonical bags: SampleBlock channels in rosbag2 directories, read and written without ROS.

A *canonical bag* is a rosbag2 directory (MCAP or SQLite3 storage) holding

* ``/stand/pressure/block`` — ``srm_interfaces/msg/SampleBlock``, pressure in Pa,
* ``/stand/thrust/block`` — ``srm_interfaces/msg/SampleBlock``, force in N (optional),
* ``/stand/firing`` — ``srm_interfaces/msg/FiringInfo``, once (optional).

Conventions: a block's header stamp is the acquisition time of its first sample; the
bag's log time of a block is the time its last sample was acquired plus one sample
period, i.e. the moment the block became available (this is what replay schedules on).
Time ``t = 0`` of a :class:`Channel` is its first sample.

This module never imports rclpy: it uses ``rosbags`` with a typestore that knows the
standard Jazzy types plus ``srm_interfaces``.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import heapq
import importlib
import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from srm_stand.errors import BagError, DamagedBagError

__all__ = [
    'FIRING_TOPIC',
    'PRESSURE_BLOCK_TOPIC',
    'SAMPLE_BLOCK_TYPE',
    'THRUST_BLOCK_TOPIC',
    'Block',
    'Channel',
    'FiringInfo',
    'bag_origin_ns',
    'block_to_msg',
    'conn_typestore',
    'decode_checked',
    'info_main',
    'interface_definitions',
    'iter_blocks',
    'iter_raw',
    'message_class',
    'msg_to_block',
    'normalize_type',
    'open_reader',
    'read_channels',
    'read_firing_info',
    'recorded_typestore',
    'schema_typestore',
    'split_blocks',
    'typestore',
    'write_canonical_bag',
]

PRESSURE_BLOCK_TOPIC = '/stand/pressure/block'
THRUST_BLOCK_TOPIC = '/stand/thrust/block'
FIRING_TOPIC = '/stand/firing'
SAMPLE_BLOCK_TYPE = 'srm_interfaces/msg/SampleBlock'
FIRING_INFO_TYPE = 'srm_interfaces/msg/FiringInfo'


@dataclass(frozen=True, slots=True)
class Block:
    """One SampleBlock, as plain data.

    Attributes
    ----------
    stamp_ns : int
        Acquisition time of ``samples[0]``, ns since the epoch (or since record start).
    sensor_id, frame_id : str
        Channel name and sensor location.
    quantity, unit : str
        ``'pressure'``/``'Pa'`` or ``'force'``/``'N'``.
    sample_rate : float
        Hz.
    first_index : int
        Index of ``samples[0]`` since the first sample of the record.
    samples : numpy.ndarray
        float64 values in ``unit``.
    """

    stamp_ns: int
    sensor_id: str
    frame_id: str
    quantity: str
    unit: str
    sample_rate: float
    first_index: int
    samples: np.ndarray

    @property
    def end_index(self) -> int:
        """Index one past the last sample (first_index of the next contiguous block)."""
        return self.first_index + len(self.samples)

    @property
    def available_ns(self) -> int:
        """Time the block became available: last sample time plus one sample period."""
        return self.stamp_ns + round(len(self.samples) * 1e9 / self.sample_rate)


@dataclass(slots=True)
class Channel:
    """A whole channel: contiguous samples from one sensor.

    Attributes
    ----------
    samples : numpy.ndarray
        float64 values in ``unit``; a gap in the record is filled with NaN so that sample
        ``k`` is always at ``t0_ns + k / sample_rate``.
    t0_ns : int
        Acquisition time of ``samples[0]``, ns.
    first_index : int
        Record index of ``samples[0]``.
    gaps : list of (int, int)
        ``(index, missing)`` for each gap in the first-sample index sequence.
    """

    sensor_id: str
    frame_id: str
    quantity: str
    unit: str
    sample_rate: float
    t0_ns: int
    samples: np.ndarray
    first_index: int = 0
    gaps: list[tuple[int, int]] = field(default_factory=list)

    @property
    def duration(self) -> float:
        """Record length, s."""
        return len(self.samples) / self.sample_rate

    def time(self) -> np.ndarray:
        """Sample times, s, with t = 0 at the first sample."""
        return np.arange(len(self.samples)) / self.sample_rate


@dataclass(frozen=True, slots=True)
class FiringInfo:
    """What was fired (mirror of ``srm_interfaces/msg/FiringInfo``)."""

    motor: str = ''
    propellant: str = ''
    grain_temperature: float = float('nan')
    scenario: str = ''
    description: str = ''
    definition_yaml: str = ''


def _msg_dir() -> Path:
    """Directory of srm_interfaces' .msg files: the install space, else the source tree."""
    try:
        from ament_index_python.packages import get_package_share_directory

        share = Path(get_package_share_directory('srm_interfaces')) / 'msg'
        if share.is_dir():
            return share
    except (ImportError, LookupError, KeyError, ValueError):
        pass
    source = Path(__file__).resolve().parents[2] / 'srm_interfaces' / 'msg'
    if not source.is_dir():
        raise BagError('srm_interfaces message definitions not found (build the workspace first)')
    return source


@functools.cache
def interface_definitions() -> dict[str, str]:
    """``{'srm_interfaces/msg/Name': msg text}`` for every message of srm_interfaces."""
    return {f'srm_interfaces/msg/{p.stem}': p.read_text() for p in sorted(_msg_dir().glob('*.msg'))}


@functools.cache
def typestore() -> Typestore:
    """A rosbags typestore with the ROS 2 Jazzy types and every srm_interfaces message."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    for name, text in interface_definitions().items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


def block_to_msg(block: Block) -> Any:
    """A rosbags ``SampleBlock`` message object for ``block``."""
    ts = typestore()
    sample_block = ts.types[SAMPLE_BLOCK_TYPE]
    header = ts.types['std_msgs/msg/Header']
    stamp = ts.types['builtin_interfaces/msg/Time']
    sec, nsec = divmod(int(block.stamp_ns), 1_000_000_000)
    return sample_block(
        header=header(stamp=stamp(sec=sec, nanosec=nsec), frame_id=block.frame_id),
        sensor_id=block.sensor_id, quantity=block.quantity, unit=block.unit,
        sample_rate=float(block.sample_rate), first_index=int(block.first_index),
        samples=np.ascontiguousarray(block.samples, dtype=np.float64))


def msg_to_block(msg: Any) -> Block:
    """Plain :class:`Block` from a decoded SampleBlock (rosbags or rclpy message)."""
    stamp = msg.header.stamp
    return Block(
        stamp_ns=int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec),
        sensor_id=msg.sensor_id, frame_id=msg.header.frame_id, quantity=msg.quantity,
        unit=msg.unit, sample_rate=float(msg.sample_rate), first_index=int(msg.first_index),
        samples=np.asarray(msg.samples, dtype=np.float64))


def split_blocks(channel: Channel, block_size: int) -> Iterator[Block]:
    """Cut a channel into consecutive blocks of ``block_size`` samples (last may be shorter)."""
    if block_size < 1:
        raise ValueError(f'block_size must be >= 1, got {block_size}')
    n = len(channel.samples)
    period_ns = 1e9 / channel.sample_rate
    for start in range(0, n, block_size):
        yield Block(
            stamp_ns=channel.t0_ns + round(start * period_ns), sensor_id=channel.sensor_id,
            frame_id=channel.frame_id, quantity=channel.quantity, unit=channel.unit,
            sample_rate=channel.sample_rate, first_index=channel.first_index + start,
            samples=channel.samples[start:start + block_size])


def _segments(channel: Channel) -> Iterator[Channel]:
    """The contiguous pieces of a channel between its :attr:`Channel.gaps`: a gap is written as
    a jump in ``first_index`` (as it was recorded), not as blocks of NaN."""
    period_ns = 1e9 / channel.sample_rate
    start = 0
    for index, missing in [*sorted(channel.gaps), (channel.first_index + len(channel.samples), 0)]:
        stop = index - channel.first_index
        if stop > start:
            yield Channel(sensor_id=channel.sensor_id, frame_id=channel.frame_id, quantity=channel.quantity,
                          unit=channel.unit, sample_rate=channel.sample_rate,
                          t0_ns=channel.t0_ns + round(start * period_ns), samples=channel.samples[start:stop],
                          first_index=channel.first_index + start)
        start = max(start, stop + missing)


def _topic_for(channel: Channel) -> str:
    return THRUST_BLOCK_TOPIC if channel.quantity == 'force' else PRESSURE_BLOCK_TOPIC


def write_canonical_bag(path: str | Path, channels: Sequence[Channel], *,
                        block_duration: float = 0.01, firing: FiringInfo | None = None,
                        storage: str = 'mcap', compress: bool = False,
                        chunk_size: int = 1 << 20, chunk_duration: float = 0.25) -> Path:
    """Write channels as a canonical rosbag2 bag; messages in log-time order.

    MCAP bags are written with :class:`srm_stand.recorder.BagRecorder` (the recorder's
    writer): chunk CRCs, a data-section CRC, and chunks bounded by size and by record
    time, so that damage costs at most one chunk (``srm verify`` finds it).

    Parameters
    ----------
    path : path
        Bag directory to create; it must not exist.
    channels : sequence of Channel
        Pressure channels go to ``/stand/pressure/block``, force channels to
        ``/stand/thrust/block``.
    block_duration : float
        Block length, s (default 10 ms, the acquisition block of a typical DAQ).
    firing : FiringInfo, optional
        Written once on ``/stand/firing`` at the time of the first sample.
    storage : {'mcap', 'sqlite3'}
        rosbag2 storage plugin (SQLite3 has no checksums: prefer MCAP).
    compress : bool
        zstd chunk compression (MCAP only).
    chunk_size : int
        MCAP chunk bound, uncompressed bytes (default 1 MiB).
    chunk_duration : float
        MCAP chunk bound, s of record time (default 0.25 s).

    Returns
    -------
    Path
        The bag directory.
    """
    path = Path(path)
    if path.exists():
        raise BagError(f'{path}: output bag already exists')
    if not channels:
        raise BagError(f'{path}: no channel to write')
    ts = typestore()
    events: list[tuple[int, int, str, Block]] = []
    for order, channel in enumerate(channels):
        size = max(1, round(block_duration * channel.sample_rate))
        for piece in _segments(channel):
            events.extend((b.available_ns, order, _topic_for(channel), b)
                          for b in split_blocks(piece, size))
    events.sort(key=lambda e: (e[0], e[1]))
    topics = sorted({_topic_for(c) for c in channels})
    t_first = min(c.t0_ns for c in channels)
    if storage != 'mcap':
        _write_rosbags(path, topics, events, firing, t_first, storage=storage)
        return path
    from srm_stand.errors import RecorderError
    from srm_stand.recorder import BagRecorder

    try:
        with BagRecorder(path, compression='zstd' if compress else 'none', chunk_size=chunk_size,
                         chunk_duration=chunk_duration, file_name=f'{path.name}.mcap',
                         metadata_interval=3600.0) as rec:
            ids = {topic: rec.add_topic(topic, SAMPLE_BLOCK_TYPE) for topic in topics}
            if firing is not None:
                fid = rec.add_topic(FIRING_TOPIC, FIRING_INFO_TYPE)
                rec.write(fid, t_first, ts.serialize_cdr(_firing_msg(firing, t_first), FIRING_INFO_TYPE))
            for log_ns, _, topic, block in events:
                rec.write(ids[topic], log_ns, ts.serialize_cdr(block_to_msg(block), SAMPLE_BLOCK_TYPE))
    except RecorderError as exc:
        raise BagError(str(exc)) from None
    return path


def _write_rosbags(path: Path, topics: Sequence[str], events: Sequence[tuple[int, int, str, Block]],
                   firing: FiringInfo | None, t_first: int, *, storage: str) -> None:
    """SQLite3 canonical bag through rosbags' writer."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = typestore()
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    writer = Writer(path, version=9, storage_plugin=plugin)
    with writer:
        connections = {topic: writer.add_connection(topic, SAMPLE_BLOCK_TYPE, typestore=ts)
                       for topic in topics}
        if firing is not None:
            conn = writer.add_connection(FIRING_TOPIC, FIRING_INFO_TYPE, typestore=ts)
            writer.write(conn, t_first, ts.serialize_cdr(_firing_msg(firing, t_first), FIRING_INFO_TYPE))
        for log_ns, _, topic, block in events:
            writer.write(connections[topic], log_ns,
                         ts.serialize_cdr(block_to_msg(block), SAMPLE_BLOCK_TYPE))


def _firing_msg(firing: FiringInfo, stamp_ns: int) -> Any:
    ts = typestore()
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    return ts.types[FIRING_INFO_TYPE](
        header=ts.types['std_msgs/msg/Header'](
            stamp=ts.types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec), frame_id=''),
        motor=firing.motor, propellant=firing.propellant,
        grain_temperature=float(firing.grain_temperature), scenario=firing.scenario,
        description=firing.description, definition_yaml=firing.definition_yaml)


def normalize_type(msgtype: str) -> str:
    """``pkg/msg/Type`` for a type name; old bags (and ROS 1) write ``pkg/Type`` (no ``/msg/``)."""
    parts = msgtype.strip('/').split('/')
    if len(parts) == 2:
        return f'{parts[0]}/msg/{parts[1]}'
    return '/'.join(parts)


def _exc_text(exc: BaseException) -> str:
    """``Type: first line`` of an exception (rosbags' YAML errors span several lines)."""
    lines = str(exc).strip().splitlines()
    return f'{type(exc).__name__}: {lines[0]}' if lines else type(exc).__name__


def open_reader(path: str | Path) -> Any:
    """Open a rosbag2 directory (MCAP or SQLite3) with rosbags; one-line BagError otherwise.

    A bag that cannot be opened is diagnosed (:func:`srm_stand.integrity.diagnose_unopenable`):
    a cut or damaged file raises :class:`~srm_stand.errors.DamagedBagError` naming the
    damaged span and pointing at ``srm verify`` / ``srm record --recover``; a missing
    ``metadata.yaml`` or an empty file is named with its fix. The summary of every MCAP
    file is checked against its CRC, so the chunk index readers rely on is trustworthy.
    """
    from rosbags.rosbag2 import Reader

    from srm_stand.integrity import check_summary, diagnose_unopenable

    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: bag not found')
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:  # rosbags raises several unrelated types for corrupt bags
        try:
            specific = diagnose_unopenable(path)
        except OSError:
            specific = None
        if specific is not None:
            raise specific from None
        raise BagError(f'{path}: cannot open bag ({_exc_text(exc)})') from None
    for storage in getattr(getattr(reader, 'storage', None), 'storages', None) or []:
        if hasattr(storage, 'chunks') and check_summary(Path(storage.path)) is not None:
            reader.close()
            raise diagnose_unopenable(path) or BagError(f'{path}: summary of {storage.path} damaged')
    return reader


def message_class(msgtype: str) -> Any:
    """The generated Python class of a ROS message type (``pkg/msg/Type`` or old ``pkg/Type``).

    Imports ``pkg.msg`` of the installed interface package (rclpy's generated code; this
    module itself never imports rclpy). Raises ImportError/AttributeError when the type's
    package is not installed, which callers report as "type not available".
    """
    pkg, kind, name = normalize_type(msgtype).split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def iter_raw(reader: Any, topics: Iterable[str], *, start_ns: int | None = None,
             stop_ns: int | None = None,
             on_damage: Callable[[Any], None] | None = None) -> Iterator[tuple[Any, int, bytes]]:
    """``(connection, log_ns, cdr)`` of the messages on ``topics``, in log-time order.

    Every MCAP chunk is checked (record lengths, decompression, CRC32) before a message of
    it is yielded (:func:`srm_stand.integrity.checked_messages`): damaged data raises
    :class:`~srm_stand.errors.DamagedBagError` (one line: file, record-time span, byte
    offsets, what to run), or, with ``on_damage``, is skipped and its
    :class:`~srm_stand.integrity.DamagedSpan` passed to ``on_damage`` (``--skip-damaged``).
    A SQLite3 storage that fails while being read raises DamagedBagError too.

    Use this instead of rosbags' ``Reader.messages()``: rosbags 0.11 matches the
    connections of ``metadata.yaml`` to those of the storage files on their QoS text too,
    and real rosbag2 bags (e.g. ``talker_mcap``) write that text differently in the two
    places, so ``Reader.messages()`` yields nothing for them. Each storage file is read with
    its own connections, matched on the topic name only, lazily (memory stays flat).
    """
    wanted = set(topics)
    storages = getattr(getattr(reader, 'storage', None), 'storages', None)
    if storages is None:  # not a rosbag2 reader (ROS 1) or another rosbags layout
        conns = [c for c in reader.connections if c.topic in wanted]
        if conns:
            yield from reader.messages(conns, start=start_ns, stop=stop_ns)
        return
    from srm_stand.integrity import checked_messages

    bag = getattr(reader, 'path', '?')
    origin = getattr(reader, 'start_time', None)
    streams = []
    for storage in storages:
        conns = [c for c in storage.connections if c.topic in wanted]
        if not conns:
            continue
        if getattr(storage, 'chunks', None) and hasattr(storage, 'path'):   # chunked MCAP: checked
            streams.append(checked_messages(storage, conns, start_ns, stop_ns, bag=bag, origin_ns=origin,
                                            on_damage=on_damage))
        else:
            streams.append(_sqlite_checked(storage.messages(conns, start_ns, stop_ns), bag, storage))
    if not streams:
        return
    merged = streams[0] if len(streams) == 1 else heapq.merge(*streams, key=lambda m: m[1])
    for conn, log_ns, raw in merged:
        yield conn, log_ns, raw if isinstance(raw, bytes) else bytes(raw)


def _sqlite_checked(messages: Iterator[Any], bag: Any, storage: Any) -> Iterator[Any]:
    """A storage read by rosbags itself (SQLite3, unchunked MCAP): its failures are damage."""
    try:
        yield from messages
    except Exception as exc:  # sqlite3.DatabaseError, rosbags' ReaderError, struct.error, ...
        from srm_stand.integrity import DamagedSpan, damage_message

        path = Path(getattr(storage, 'path', bag))
        kind = 'SQLite' if path.suffix == '.db3' else type(exc).__name__
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        span = DamagedSpan(str(path), 0, path.stat().st_size if path.exists() else 0, f'{kind}: {text}')
        raise DamagedBagError(damage_message(bag, [span], None, skip_hint=False), path=bag,
                              spans=(span,)) from None


def _recorded_schema(conn: Any) -> str:
    """The ``ros2msg`` definition a bag recorded for a connection ('' when it has none)."""
    msgdef = getattr(conn, 'msgdef', None)
    data = getattr(msgdef, 'data', '') or ''
    fmt = getattr(getattr(msgdef, 'format', None), 'name', 'MSG')
    return data if isinstance(data, str) and fmt == 'MSG' else ''


def schema_typestore(msgtype: str, schema: str = '') -> Typestore:
    """The typestore that decodes ``msgtype`` as a bag recorded it.

    ``schema`` is the bag's own ``ros2msg`` definition of the type (rosbag2's concatenated
    form, nested types after ``MSG:`` lines). When it is empty or equal to this install's
    definition the result is :func:`typestore`; otherwise a Jazzy typestore with the bag's
    definitions (:func:`recorded_typestore`), so a run recorded before a field was appended
    to one of our messages decodes with the layout it was written in (its newer fields are
    simply absent). A schema that does not parse falls back to :func:`typestore`.
    """
    return recorded_typestore(msgtype, schema) or typestore()


@functools.cache
def recorded_typestore(msgtype: str, schema: str) -> Typestore | None:
    """A typestore built from a bag's own definition of ``msgtype``; None when ``schema`` is
    empty, equal to this install's definition, or does not parse."""
    name = normalize_type(msgtype)
    if not schema:
        return None
    from srm_stand.recorder import _split_definition, message_definition

    with contextlib.suppress(Exception):  # a type this install does not know: the bag's schema rules
        if message_definition(name) == schema:
            return None
    try:
        types: dict[str, Any] = {}
        for n, text in _split_definition(name, schema):
            types.update(get_types_from_msg(text, n))
        store = get_typestore(Stores.ROS2_JAZZY)
        store.register(types)   # the bag's definitions win over built-in ones of the same name
    except Exception:  # rosbags raises its own parse/registration errors
        return None
    return store if name in store.types else None


def conn_typestore(conn: Any) -> Typestore:
    """:func:`schema_typestore` for a rosbags connection (its recorded schema)."""
    return schema_typestore(normalize_type(conn.msgtype), _recorded_schema(conn))


def decode_checked(raw: bytes, msgtype: str, *, bag: Any, topic: str, log_ns: int,
                   origin_ns: int | None = None, conn: Any = None) -> Any:
    """``deserialize_cdr`` that turns undecodable bytes into a DamagedBagError.

    With ``conn`` the message is decoded with the schema the bag recorded for that
    connection (:func:`conn_typestore`), else with this install's definitions.
    Undecodable bytes are only reachable for bags without chunk CRCs (foreign or old
    bags): a CRC-checked chunk holds exactly the bytes that were written.
    """
    store = typestore() if conn is None else conn_typestore(conn)
    try:
        return store.deserialize_cdr(raw, msgtype)
    except Exception as exc:  # rosbags raises SerdeError, struct.error, OverflowError, ...
        from srm_stand.integrity import span_text

        raise DamagedBagError(
            f'{bag}: message on {topic} at {span_text(log_ns, log_ns, origin_ns)} does not decode as '
            f"{msgtype} ({type(exc).__name__}); 'srm verify {bag}' lists every damaged span, "
            f"'srm record --recover {bag}' salvages the intact messages",
            path=bag) from None


def _iter_block_msgs(reader: Any, topics: Iterable[str], on_damage: Callable[[Any], None] | None = None,
                     ) -> Iterator[tuple[str, int, Block]]:
    bag = getattr(reader, 'path', '?')
    origin = getattr(reader, 'start_time', None)
    for conn, log_ns, raw in iter_raw(reader, topics, on_damage=on_damage):
        if normalize_type(conn.msgtype) == SAMPLE_BLOCK_TYPE:
            msg = decode_checked(raw, SAMPLE_BLOCK_TYPE, bag=bag, topic=conn.topic, log_ns=log_ns,
                                 origin_ns=origin, conn=conn)
            yield conn.topic, log_ns, msg_to_block(msg)


def iter_blocks(path: str | Path, *, topic: str = PRESSURE_BLOCK_TOPIC,
                on_count: Callable[[int], None] | None = None,
                damaged: list[Any] | None = None) -> Iterator[Block]:
    """The SampleBlocks of one topic of a bag, in log-time order, one at a time (flat memory).

    ``on_count`` is called once, before the first block, with the number of such messages
    the bag's index announces (for a progress bar).

    Damaged data raises :class:`~srm_stand.errors.DamagedBagError`, unless ``damaged`` is a
    list (``--skip-damaged``): then each damaged chunk is skipped, its
    :class:`~srm_stand.integrity.DamagedSpan` appended to ``damaged``, and the stream
    simply continues after it — the next block's ``first_index`` jumps, which is a gap
    (the analysis restarts its window there).
    """
    reader = open_reader(path)
    try:
        if on_count is not None:
            on_count(sum(int(c.msgcount or 0) for c in reader.connections
                         if c.topic == topic and normalize_type(c.msgtype) == SAMPLE_BLOCK_TYPE))
        on_damage = None if damaged is None else damaged.append
        for _topic, _, block in _iter_block_msgs(reader, [topic], on_damage):
            yield block
    finally:
        reader.close()


def bag_origin_ns(path: str | Path) -> int | None:
    """Log time of a bag's first message, ns (the origin of record time), None if unknown."""
    try:
        reader = open_reader(path)
    except BagError:
        return None
    try:
        return int(reader.start_time) if reader.message_count else None
    finally:
        reader.close()


def read_channels(path: str | Path, *, topics: Sequence[str] = (PRESSURE_BLOCK_TOPIC, THRUST_BLOCK_TOPIC),
                  damaged: list[Any] | None = None) -> dict[str, Channel]:
    """Every SampleBlock channel of a bag, concatenated, keyed by sensor id.

    Blocks are ordered by first_index; duplicated or overlapping blocks are dropped; a gap
    is filled with NaN and listed in :attr:`Channel.gaps`.

    ``damaged``: as in :func:`iter_blocks` (None: damaged data raises DamagedBagError; a
    list: damaged chunks are skipped, their spans appended, and they become NaN gaps).

    Raises
    ------
    BagError
        The bag cannot be read, or holds no SampleBlock on ``topics``, or a channel changes
        sample rate or unit mid-record.
    DamagedBagError
        The bag's bytes are damaged (without ``damaged``).
    """
    path = Path(path)
    reader = open_reader(path)
    per_sensor: dict[str, list[Block]] = {}
    on_damage = None if damaged is None else damaged.append
    try:
        for _topic, _, block in _iter_block_msgs(reader, topics, on_damage):
            per_sensor.setdefault(block.sensor_id, []).append(block)
    except BagError:
        raise
    except Exception as exc:
        raise BagError(f'{path}: cannot read messages ({_exc_text(exc)})') from None
    finally:
        reader.close()
    if not per_sensor:
        raise BagError(f'{path}: no {SAMPLE_BLOCK_TYPE} on {", ".join(topics)}')
    return {sid: _concatenate(path, blocks) for sid, blocks in per_sensor.items()}


def _concatenate(path: Path, blocks: list[Block]) -> Channel:
    blocks.sort(key=lambda b: b.first_index)
    first = blocks[0]
    for b in blocks:
        if b.sample_rate != first.sample_rate or b.unit != first.unit:
            raise BagError(
                f'{path}: sensor {first.sensor_id!r} changes from {first.sample_rate:g} Hz {first.unit} '
                f'to {b.sample_rate:g} Hz {b.unit} at sample {b.first_index}')
    pieces: list[np.ndarray] = []
    gaps: list[tuple[int, int]] = []
    expected = first.first_index
    for b in blocks:
        if b.end_index <= expected:
            continue  # duplicate or fully overlapping block
        if b.first_index > expected:
            gaps.append((expected, b.first_index - expected))
            pieces.append(np.full(b.first_index - expected, np.nan))
            expected = b.first_index
        pieces.append(b.samples[expected - b.first_index:])
        expected = b.end_index
    return Channel(sensor_id=first.sensor_id, frame_id=first.frame_id, quantity=first.quantity,
                   unit=first.unit, sample_rate=first.sample_rate, t0_ns=first.stamp_ns,
                   samples=np.concatenate(pieces), first_index=first.first_index, gaps=gaps)


def read_firing_info(path: str | Path, *, skip_damaged: bool = False) -> FiringInfo | None:
    """The bag's ``/stand/firing`` message, or None if it has none (or, with
    ``skip_damaged``, if the chunk holding it is damaged)."""
    reader = open_reader(path)
    try:
        on_damage = (lambda span: None) if skip_damaged else None
        for conn, log_ns, raw in iter_raw(reader, [FIRING_TOPIC], on_damage=on_damage):
            if normalize_type(conn.msgtype) != FIRING_INFO_TYPE:
                continue
            m = decode_checked(raw, FIRING_INFO_TYPE, bag=path, topic=conn.topic, log_ns=log_ns,
                               origin_ns=getattr(reader, 'start_time', None), conn=conn)
            return FiringInfo(motor=m.motor, propellant=m.propellant,
                              grain_temperature=float(getattr(m, 'grain_temperature', math.nan)),
                              scenario=getattr(m, 'scenario', ''), description=getattr(m, 'description', ''),
                              definition_yaml=getattr(m, 'definition_yaml', ''))
    finally:
        reader.close()
    return None


def info_main(argv: Sequence[str] | None = None) -> int:
    """``srm info BAG``: topics, types, message counts and duration of a bag."""
    parser = argparse.ArgumentParser(prog='srm info', description=info_main.__doc__)
    parser.add_argument('bag', type=Path)
    args = parser.parse_args(argv)
    try:
        reader = open_reader(args.bag)
    except BagError as exc:
        parser.exit(1, f'srm info: {exc}\n')
    try:
        print(f'bag:      {args.bag}')
        print(f'duration: {reader.duration / 1e9:.3f} s   messages: {reader.message_count}')
        for conn in sorted(reader.connections, key=lambda c: c.topic):
            print(f'  {conn.topic:<32} {conn.msgtype:<40} {conn.msgcount:>8}')
        print(f"integrity: not verified (these counts come from the index); 'srm verify {args.bag}' "
              'checks every chunk CRC, record and message')
    finally:
        reader.close()
    return 0
