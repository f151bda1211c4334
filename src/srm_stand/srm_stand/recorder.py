"""rosbag2-layout MCAP recording without ROS: the writer behind ``recorder_node``.

A recording is a rosbag2 directory as ``ros2 bag record -s mcap`` writes it:

* ``metadata.yaml`` — rosbag2 format version 9 (storage ``mcap``, topics with type,
  ``cdr`` serialization, offered QoS profiles, type-description hash, message counts,
  duration, starting time, the per-file list). It is written when the recording starts and
  rewritten (atomically, at most every ``metadata_interval`` seconds) while it runs, so a
  killed recording always has one that names its files.
* ``<name>_<k>.mcap`` — profile ``ros2``, schemas in ``ros2msg`` encoding (the full
  ``.msg`` text with every nested definition appended in rosbag2's concatenated format),
  message encoding ``cdr``, chunked (optionally zstd), a ``rosbag2`` metadata record
  (``serialized_metadata``) as rosbag2 writes it, and a full summary section.

Crash safety: chunks go to the file through an unbuffered sink as soon as they are
complete (by size, ``chunk_size``, or by age, ``flush_interval``), so after ``kill -9``
the file holds every message up to its last complete chunk. Such a file has no summary
and footer; :func:`recover_bag` (``srm record --recover DIR``) rewrites it from its
complete chunks and rebuilds ``metadata.yaml``, after which rosbags and mcap open it.

This module never imports rclpy; the recorder node hands it serialized CDR bytes.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import os
import re
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from srm_stand.errors import RecorderError

__all__ = [
    'DEFAULT_CHUNK_SIZE',
    'BagRecorder',
    'RecoveryReport',
    'TopicStats',
    'message_definition',
    'qos_profile',
    'recover_bag',
    'type_hash',
]

DEFAULT_CHUNK_SIZE = 1 << 20  # 1 MiB, rosbag2's MCAP default ("fastwrite" preset uses 4 MiB)
_SEPARATOR = '=' * 80
_PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring',
})
_ROSBAG2_VERSION = 9


# --------------------------------------------------------------------------- definitions

def _share_dirs() -> list[Path]:
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    return [Path(p) / 'share' for p in prefixes]


@functools.cache
def _msg_text(msgtype: str) -> str | None:
    """The ``.msg`` text of ``pkg/msg/Type``: srm_interfaces, then ``$AMENT_PREFIX_PATH``."""
    from srm_stand.bag_io import interface_definitions

    if msgtype.startswith('srm_interfaces/'):
        with contextlib.suppress(Exception):
            text = interface_definitions().get(msgtype)
            if text is not None:
                return text
    pkg, _, name = msgtype.split('/')
    for share in _share_dirs():
        path = share / pkg / 'msg' / f'{name}.msg'
        if path.is_file():
            return path.read_text()
    return None


def _normalize(typename: str, package: str) -> str:
    """``Header``/``std_msgs/Header``/``std_msgs/msg/Header`` -> ``std_msgs/msg/Header``."""
    from srm_stand.bag_io import normalize_type

    return f'{package}/msg/{typename}' if '/' not in typename else normalize_type(typename)


def _field_types(text: str, package: str) -> list[str]:
    """Non-primitive field types of a ``.msg`` text, normalized, in order of appearance."""
    found: list[str] = []
    for raw in text.splitlines():
        line = raw.split('#', 1)[0].strip()
        if not line:
            continue
        token = line.split()[0]
        base = re.sub(r'\[.*\]$', '', token)        # arrays: T[], T[3], T[<=3]
        base = re.sub(r'<=\d+$', '', base)          # bounded strings
        if base in _PRIMITIVES:
            continue
        found.append(_normalize(base, package))
    return found


def message_definition(msgtype: str) -> str:
    """Complete ``ros2msg`` definition of ``msgtype`` in rosbag2's concatenated format.

    The top-level ``.msg`` text comes first; each nested type (depth first, each once)
    follows after a line of 80 ``=`` and a ``MSG: pkg/msg/Type`` line. Texts come from
    :func:`srm_stand.bag_io.interface_definitions` for srm_interfaces and from
    ``$AMENT_PREFIX_PATH/share/<pkg>/msg/`` for every other package; a type found in
    neither falls back to the definition rosbags' Jazzy typestore generates.

    Raises
    ------
    RecorderError
        No definition can be found for ``msgtype`` or one of its nested types.
    """
    msgtype = _normalize(msgtype, msgtype.split('/', maxsplit=1)[0])
    top = _msg_text(msgtype)
    if top is None:
        return _typestore_definition(msgtype)
    parts = [top if top.endswith('\n') else top + '\n']
    seen = {msgtype}

    def visit(name: str, text: str) -> None:
        for dep in _field_types(text, name.split('/', maxsplit=1)[0]):
            if dep in seen:
                continue
            seen.add(dep)
            dep_text = _msg_text(dep)
            if dep_text is None:
                raise RecorderError(f'{msgtype}: no message definition found for nested type {dep}')
            body = dep_text if dep_text.endswith('\n') else dep_text + '\n'
            parts.append(f'{_SEPARATOR}\nMSG: {dep}\n{body}')
            visit(dep, dep_text)

    visit(msgtype, top)
    return ''.join(parts)


def _typestore_definition(msgtype: str) -> str:
    from srm_stand.bag_io import typestore

    store = typestore()
    if msgtype not in store.types:
        raise RecorderError(f'{msgtype}: no message definition found (not under $AMENT_PREFIX_PATH/share)')
    text, _ = store.generate_msgdef(msgtype, ros_version=2)
    # rosbags writes "MSG: pkg/Type"; rosbag2 writes the full resource name.
    return re.sub(r'^MSG: (\w+)/(\w+)$', r'MSG: \1/msg/\2', text, flags=re.MULTILINE)


@functools.cache
def type_hash(msgtype: str, definition: str = '') -> str:
    """RIHS01 type-description hash of ``msgtype`` (as rosbag2 stores it), '' if unknown."""
    from srm_stand.bag_io import typestore

    store = typestore()
    with contextlib.suppress(Exception):
        if msgtype in store.types:
            return store.hash_rihs01(msgtype)
        if definition:
            from rosbags.typesys import Stores, get_types_from_msg, get_typestore

            fresh = get_typestore(Stores.EMPTY)
            types: dict[str, Any] = {}
            for name, text in _split_definition(msgtype, definition):
                types.update(get_types_from_msg(text, name))
            fresh.register(types)
            return fresh.hash_rihs01(msgtype)
    return ''


def _split_definition(msgtype: str, definition: str) -> Iterator[tuple[str, str]]:
    name = msgtype
    for block in re.split(rf'^{_SEPARATOR}$\n?', definition, flags=re.MULTILINE):
        match = re.match(r'^MSG: (\S+)\n', block)
        text = block
        if match:
            name = _normalize(match.group(1), match.group(1).split('/', maxsplit=1)[0])
            text = block[match.end():]
        yield name, text


# --------------------------------------------------------------------------- QoS

def qos_profile(*, reliability: str = 'reliable', durability: str = 'volatile',
                history: str = 'unknown', depth: int = 0,
                deadline: tuple[int, int] = (0, 0), lifespan: tuple[int, int] = (0, 0),
                liveliness: str = 'automatic',
                liveliness_lease_duration: tuple[int, int] = (0, 0)) -> dict[str, Any]:
    """One offered QoS profile as rosbag2 v9 writes it in ``offered_qos_profiles``.

    Durations are ``(sec, nsec)``; enum values are lower-case names (``reliable``,
    ``best_effort``, ``transient_local``, ``volatile``, ``keep_last``, ...).
    """
    return {
        'history': history, 'depth': int(depth), 'reliability': reliability,
        'durability': durability,
        'deadline': {'sec': int(deadline[0]), 'nsec': int(deadline[1])},
        'lifespan': {'sec': int(lifespan[0]), 'nsec': int(lifespan[1])},
        'liveliness': liveliness,
        'liveliness_lease_duration': {'sec': int(liveliness_lease_duration[0]),
                                      'nsec': int(liveliness_lease_duration[1])},
        'avoid_ros_namespace_conventions': False,
    }


def _dump_yaml(data: Any) -> str:
    return yaml.safe_dump(data, default_flow_style=False, sort_keys=False)


# --------------------------------------------------------------------------- writer

class _Sink:
    """Unbuffered output for ``mcap.writer.Writer``.

    The writer emits a whole chunk (plus its message indexes) in a few ``write`` calls
    when the chunk is complete; writing them straight to the file descriptor puts every
    complete chunk in the OS page cache at once, so ``kill -9`` cannot lose it.
    """

    def __init__(self, path: Path, *, lock: bool = True) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._pos = 0
        if lock:
            # Held while recording (released by the kernel on kill -9): recover_bag refuses
            # to touch a file that is still being written.
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            view = view[n:]
        self._pos += len(data)
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        """Nothing is buffered here."""

    def fsync(self) -> None:
        os.fsync(self._fd)

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


class _SerializedRecord:
    """An MCAP record kept as its bytes, written as they are (``write(builder)``)."""

    __slots__ = ('data',)

    def __init__(self, data: bytes) -> None:
        self.data = data

    def write(self, builder: Any) -> None:
        builder.write(self.data)


class _ChunkIndexes(list):  # type: ignore[type-arg]
    """The writer's chunk indexes (one per chunk, for the summary), each kept as its record's
    bytes: about 200 B instead of a 1.3 kB ``ChunkIndex`` object with its dict of message-index
    offsets, so that a long recording's memory stays flat (10 chunks/s at the 0.1 s flush
    interval: 8 MB per 10 minutes as objects)."""

    def append(self, index: Any) -> None:
        from mcap.data_stream import RecordBuilder

        builder = RecordBuilder()
        index.write(builder)
        super().append(_SerializedRecord(builder.end()))


def _compact_chunk_indexes(writer: Any) -> None:
    """Make ``writer`` (``mcap.writer.Writer``, pinned version) keep its chunk indexes as bytes."""
    name = '_Writer__chunk_indices'  # mcap 1.6: the list finish() writes into the summary
    current = getattr(writer, name, None)
    if not isinstance(current, list) or current:
        raise RecorderError(f'mcap {_mcap_version()}: the writer has no empty chunk-index list to replace')
    setattr(writer, name, _ChunkIndexes())


def _mcap_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version('mcap')
    except PackageNotFoundError:
        return '?'


@dataclass(slots=True)
class TopicStats:
    """One recorded topic: what rosbag2 lists under ``topics_with_message_count``."""

    name: str
    msgtype: str
    definition: str
    type_hash: str
    offered_qos_profiles: list[dict[str, Any]]
    message_count: int = 0
    serialization_format: str = 'cdr'

    def metadata_entry(self) -> dict[str, Any]:
        return {
            'topic_metadata': {
                'name': self.name, 'type': self.msgtype,
                'serialization_format': self.serialization_format,
                'offered_qos_profiles': self.offered_qos_profiles,
                'type_description_hash': self.type_hash,
            },
            'message_count': self.message_count,
        }


@dataclass(slots=True)
class _FileStats:
    path: str
    start_ns: int = 0
    end_ns: int = 0
    message_count: int = 0

    def entry(self) -> dict[str, Any]:
        return {'path': self.path,
                'starting_time': {'nanoseconds_since_epoch': self.start_ns if self.message_count else 0},
                'duration': {'nanoseconds': self.end_ns - self.start_ns if self.message_count else 0},
                'message_count': self.message_count}


def _bag_information(*, files: Sequence[_FileStats], topics: Iterable[TopicStats],
                     compression: str) -> dict[str, Any]:
    counted = [f for f in files if f.message_count]
    start = min((f.start_ns for f in counted), default=0)
    end = max((f.end_ns for f in counted), default=0)
    return {
        'version': _ROSBAG2_VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': end - start},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': sum(f.message_count for f in files),
        'topics_with_message_count': [t.metadata_entry() for t in topics],
        # rosbag2 names MCAP chunk compression in the storage preset, not here ("" = none
        # at the bag level), exactly like `ros2 bag record -s mcap --storage-preset-profile`.
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [f.path for f in files],
        'files': [f.entry() for f in files],
        'custom_data': {'srm_stand.chunk_compression': compression},
        'ros_distro': os.environ.get('ROS_DISTRO', 'jazzy'),
    }


def _write_metadata_file(path: Path, info: Mapping[str, Any]) -> None:
    tmp = path / 'metadata.yaml.tmp'
    tmp.write_text(_dump_yaml({'rosbag2_bagfile_information': dict(info)}))
    tmp.replace(path / 'metadata.yaml')


class BagRecorder:
    """Write serialized CDR messages into a rosbag2-layout MCAP directory.

    Parameters
    ----------
    path : path
        Bag directory to create; it must not exist (like ``ros2 bag record -o``).
    compression : {'none', 'zstd'}
        MCAP chunk compression.
    chunk_size : int
        Uncompressed chunk size, bytes, at which a chunk is closed and written.
    chunk_duration : float
        Record-time bound of a chunk, s: a message whose log time is this much after the
        pending chunk's first message closes that chunk first (0: size only). Together
        with ``chunk_size`` this bounds what one damaged chunk costs (default 0.25 s).
    split_size : int
        Start a new ``<name>_<k>.mcap`` when the current file reaches this many bytes
        (0: never). The file may exceed it by at most one chunk.
    split_duration : float
        Start a new file when a message's log time is this many seconds after the
        file's first message (0: never).
    flush_interval : float
        A pending chunk older than this, s, is written at the next :meth:`write` or
        :meth:`poll` (bounds what a kill can lose on slow topics).
    metadata_interval : float
        ``metadata.yaml`` is rewritten at most this often, s, while recording (and
        always on a split, a new topic and close).
    file_name : str, optional
        Name of the first (or only) MCAP file (default ``<dir name>_0.mcap``); split files
        are ``<dir name>_<k>.mcap``.

    Every chunk carries the CRC32 of its uncompressed records and the file the CRC32 of
    its data section (``DataEnd``), so :mod:`srm_stand.integrity` can tell damaged bytes
    from good ones.

    Raises
    ------
    RecorderError
        The directory exists or cannot be created, or a parameter is out of range.
    """

    def __init__(self, path: str | Path, *, compression: str = 'none',
                 chunk_size: int = DEFAULT_CHUNK_SIZE, split_size: int = 0,
                 split_duration: float = 0.0, flush_interval: float = 0.5,
                 metadata_interval: float = 1.0, chunk_duration: float = 0.25,
                 file_name: str | None = None) -> None:
        self.path = Path(path)
        if compression not in ('none', 'zstd'):
            raise RecorderError(f"compression must be 'none' or 'zstd', got {compression!r}")
        if chunk_size < 1024:
            raise RecorderError(f'chunk_size must be >= 1024 bytes, got {chunk_size}')
        if split_size < 0:
            raise RecorderError(f'split_size must be >= 0 bytes, got {split_size}')
        if split_duration < 0:
            raise RecorderError(f'split_duration must be >= 0 s, got {split_duration}')
        if flush_interval <= 0:
            raise RecorderError(f'flush_interval must be > 0 s, got {flush_interval}')
        if not chunk_duration >= 0:
            raise RecorderError(f'chunk_duration must be >= 0 s, got {chunk_duration}')
        if self.path.exists():
            raise RecorderError(f'{self.path}: output bag already exists')
        try:
            self.path.mkdir(parents=True)
        except OSError as exc:
            raise RecorderError(f'{self.path}: cannot create bag directory ({exc.strerror})') from None
        self.compression = compression
        self.chunk_size = int(chunk_size)
        self.split_size = int(split_size)
        self.split_duration_ns = round(split_duration * 1e9)
        self.flush_interval = float(flush_interval)
        self.metadata_interval = float(metadata_interval)
        self.chunk_duration_ns = round(chunk_duration * 1e9)
        self._file_name = file_name
        self._pending_first_log = 0          # log time of the pending chunk's first message
        self.topics: list[TopicStats] = []
        self.files: list[_FileStats] = []
        self._by_name: dict[str, int] = {}
        self._writer: Any = None
        self._sink: _Sink | None = None
        self._channel_ids: list[int] = []   # topic index -> channel id in the open file
        self._pending = 0                    # messages not yet in a written chunk
        self._pending_since = 0.0
        self._last_metadata = 0.0
        self._dirty = False
        self._closed = False
        self._open_file()
        self._write_metadata()

    # -- public API -------------------------------------------------------------------
    def add_topic(self, name: str, msgtype: str, *,
                  offered_qos_profiles: Sequence[Mapping[str, Any]] = (),
                  definition: str | None = None, type_hash_: str | None = None) -> int:
        """Register a topic; returns the id to pass to :meth:`write`.

        ``definition`` defaults to :func:`message_definition`, ``type_hash_`` to
        :func:`type_hash`. Adding a topic twice with the same type returns the same id.
        """
        self._check_open()
        if name in self._by_name:
            tid = self._by_name[name]
            if self.topics[tid].msgtype != msgtype:
                raise RecorderError(
                    f'{name}: already recorded as {self.topics[tid].msgtype}, cannot add it as {msgtype}')
            return tid
        if definition is None:
            definition = message_definition(msgtype)
        digest = type_hash(msgtype, definition) if type_hash_ is None else type_hash_
        stats = TopicStats(name=name, msgtype=msgtype, definition=definition, type_hash=digest,
                           offered_qos_profiles=[dict(q) for q in offered_qos_profiles])
        self.topics.append(stats)
        tid = len(self.topics) - 1
        self._by_name[name] = tid
        self._channel_ids.append(self._register(stats))
        self._write_metadata()
        return tid

    def write(self, topic_id: int, log_time_ns: int, data: bytes | memoryview,
              publish_time_ns: int | None = None) -> None:
        """Append one serialized message (log time in ns since the epoch, or sim time)."""
        if self._writer is None:
            self._check_open()
        if self.split_duration_ns and self.files[-1].message_count and \
                log_time_ns - self.files[-1].start_ns >= self.split_duration_ns:
            self._split()
        fstats = self.files[-1]
        if not fstats.message_count:
            fstats.start_ns = fstats.end_ns = log_time_ns
        elif log_time_ns > fstats.end_ns:
            fstats.end_ns = log_time_ns
        elif log_time_ns < fstats.start_ns:
            fstats.start_ns = log_time_ns
        fstats.message_count += 1
        self.topics[topic_id].message_count += 1
        self._dirty = True
        if self._pending and self.chunk_duration_ns and \
                log_time_ns - self._pending_first_log >= self.chunk_duration_ns:
            self.flush()                    # bounded chunks: at most chunk_duration of record time
        sink = self._sink
        before = sink.tell()
        try:
            self._writer.add_message(self._channel_ids[topic_id], log_time_ns, data,
                                     log_time_ns if publish_time_ns is None else publish_time_ns)
        except OSError as exc:   # disk full, I/O error: chunks already written stay readable
            raise RecorderError(f'{self.path / fstats.path}: write failed ({exc.strerror})') from None
        if sink.tell() != before:          # the writer just wrote a full chunk
            self._pending = 0
            self._after_chunk()
        else:
            if not self._pending:
                self._pending_since = time.monotonic()
                self._pending_first_log = log_time_ns
            self._pending += 1
            if time.monotonic() - self._pending_since > self.flush_interval:
                self.flush()

    def poll(self) -> None:
        """Write a pending chunk that is older than ``flush_interval``; call it periodically."""
        if self._writer is not None and self._pending and \
                time.monotonic() - self._pending_since > self.flush_interval:
            self.flush()
        elif self._writer is not None and self._dirty and \
                time.monotonic() - self._last_metadata > self.metadata_interval:
            self._write_metadata()

    def flush(self) -> None:
        """Close the pending chunk and write it (and a current ``metadata.yaml``)."""
        if self._writer is None:
            return
        try:
            self._writer.flush()
        except OSError as exc:
            raise RecorderError(f'{self.path / self.files[-1].path}: write failed ({exc.strerror})') from None
        self._pending = 0
        self._after_chunk(force_metadata=False)

    def close(self) -> None:
        """Finish the open file (summary, footer) and write the final ``metadata.yaml``."""
        if self._closed:
            return
        self._closed = True
        try:
            self._finish_file()
        finally:
            self._write_metadata()

    @property
    def message_count(self) -> int:
        """Messages written so far, all topics and files."""
        return sum(f.message_count for f in self.files)

    def __enter__(self) -> BagRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- internals --------------------------------------------------------------------
    def _check_open(self) -> None:
        if self._closed:
            raise RecorderError(f'{self.path}: recording already closed')

    def _open_file(self) -> None:
        from mcap.writer import CompressionType, Writer

        name = (self._file_name if self._file_name and not self.files
                else f'{self.path.name}_{len(self.files)}.mcap')
        try:
            self._sink = _Sink(self.path / name)
        except OSError as exc:
            raise RecorderError(f'{self.path / name}: cannot create file ({exc.strerror})') from None
        self._writer = Writer(
            self._sink, chunk_size=self.chunk_size, enable_crcs=True, enable_data_crcs=True,
            compression=CompressionType.ZSTD if self.compression == 'zstd' else CompressionType.NONE)
        _compact_chunk_indexes(self._writer)
        self._writer.start(profile='ros2', library='srm_stand.recorder (mcap python)')
        self._schema_ids: dict[str, int] = {}
        self.files.append(_FileStats(path=name))
        self._channel_ids = [self._register(t) for t in self.topics]

    def _register(self, stats: TopicStats) -> int:
        schema_id = self._schema_ids.get(stats.msgtype)
        if schema_id is None:
            schema_id = self._writer.register_schema(
                name=stats.msgtype, encoding='ros2msg', data=stats.definition.encode())
            self._schema_ids[stats.msgtype] = schema_id
        metadata = {'offered_qos_profiles': _dump_yaml(stats.offered_qos_profiles).strip()
                    if stats.offered_qos_profiles else '',
                    'topic_type_hash': stats.type_hash}
        return self._writer.register_channel(topic=stats.name, message_encoding='cdr',
                                             schema_id=schema_id, metadata=metadata)

    def _info(self) -> dict[str, Any]:
        return _bag_information(files=self.files, topics=self.topics, compression=self.compression)

    def _write_metadata(self) -> None:
        self._last_metadata = time.monotonic()
        self._dirty = False
        try:
            _write_metadata_file(self.path, self._info())
        except OSError as exc:
            raise RecorderError(f'{self.path / "metadata.yaml"}: cannot write ({exc.strerror})') from None

    def _after_chunk(self, force_metadata: bool = False) -> None:
        if self.split_size and self._sink.tell() >= self.split_size:
            self._split()
        elif force_metadata or time.monotonic() - self._last_metadata > self.metadata_interval:
            self._write_metadata()

    def _finish_file(self) -> None:
        writer, sink = self._writer, self._sink
        self._writer = None
        self._sink = None
        if writer is None:
            return
        try:
            writer.add_metadata('rosbag2', {'serialized_metadata': _dump_yaml(self._info()).strip()})
            writer.finish()
        finally:
            sink.close()

    def _split(self) -> None:
        self._finish_file()
        self._pending = 0
        self._open_file()
        self._write_metadata()


# --------------------------------------------------------------------------- recovery

@dataclass(slots=True)
class RecoveryReport:
    """What :func:`recover_bag` did.

    ``kept``/``lost`` are messages per topic (lost: what ``metadata.yaml`` or the damaged
    chunks announced and could not be salvaged); ``spans`` the damaged ranges
    (:class:`srm_stand.integrity.DamagedSpan`), ``backups`` the ``.orig`` files kept.
    """

    path: Path
    repaired: list[str] = field(default_factory=list)   # files rewritten from their intact records
    intact: list[str] = field(default_factory=list)     # files that were already intact
    message_count: int = 0
    dropped_bytes: int = 0                              # damaged or incomplete bytes discarded
    kept: dict[str, int] = field(default_factory=dict)
    lost: dict[str, int] = field(default_factory=dict)
    spans: list[Any] = field(default_factory=list)
    backups: list[str] = field(default_factory=list)
    origin_ns: int | None = None

    def text(self) -> str:
        """Human summary: per topic kept/lost with the damaged record-time spans."""
        from srm_stand.integrity import span_text

        repaired = ', '.join(self.repaired) or 'none'
        lines = [f'{self.path}: {self.message_count} messages; repaired {repaired}; '
                 f'intact {", ".join(self.intact) or "none"}; dropped {self.dropped_bytes} damaged bytes']
        for topic in sorted(set(self.kept) | set(self.lost)):
            lost = self.lost.get(topic, 0)
            lines.append(f'  {topic:<32} kept {self.kept.get(topic, 0):>8}   lost {lost:>6}')
        for span in self.spans:
            lines.append(f'  lost: {span.describe(self.origin_ns)}')
        if not self.spans and self.repaired:
            lines.append(f'  lost: nothing ({span_text(None, None, None)} intact)')
        for b in self.backups:
            lines.append(f'  original kept as {b}')
        return '\n'.join(lines)


def _check_not_recording(path: Path) -> None:
    with path.open('rb') as f:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            raise RecorderError(f'{path}: still being recorded (stop the recorder first)') from None
        fcntl.flock(f.fileno(), fcntl.LOCK_UN)


def _file_summary(path: Path) -> tuple[_FileStats, list[tuple[str, str, str, dict[str, Any], int]]]:
    """Statistics and per-channel (topic, type, hash, qos, count) of a complete file."""
    from mcap.reader import make_reader

    with path.open('rb') as f:
        summary = make_reader(f).get_summary()
    stats = _FileStats(path=path.name)
    channels: list[tuple[str, str, str, Any, int]] = []
    if summary is None:
        return stats, channels
    st = summary.statistics
    if st is not None and st.message_count:
        stats.start_ns, stats.end_ns, stats.message_count = (
            st.message_start_time, st.message_end_time, st.message_count)
    for cid, ch in sorted(summary.channels.items()):
        schema = summary.schemas.get(ch.schema_id)
        qos_text = ch.metadata.get('offered_qos_profiles', '')
        qos = yaml.safe_load(qos_text) if qos_text else []
        count = st.channel_message_counts.get(cid, 0) if st is not None else 0
        channels.append((ch.topic, schema.name if schema else '', ch.metadata.get('topic_type_hash', ''),
                         qos or [], count))
    return stats, channels


def _mcap_files(path: Path, listed: Sequence[str]) -> list[Path]:
    def key(p: Path) -> tuple[int, str]:
        match = re.search(r'_(\d+)\.mcap$', p.name)
        return (int(match.group(1)) if match else -1, p.name)

    names = {Path(n).name for n in listed if str(n).endswith('.mcap')} | {p.name for p in path.glob('*.mcap')}
    return sorted((path / n for n in names if (path / n).is_file()), key=key)


def recover_bag(path: str | Path, *, backup: bool = True) -> RecoveryReport:
    """Make a killed or damaged recording readable; never loses an intact message.

    Each ``.mcap`` file that :func:`srm_stand.integrity.verify_mcap_file` does not find
    intact is rewritten by :func:`srm_stand.integrity.salvage_file`: every message of a
    CRC-checked chunk and every whole message before a cut inside a truncated chunk is
    kept; a new file is written beside the old one and renamed over it (atomic), the
    original kept as ``NAME.mcap.orig`` unless ``backup`` is False. ``metadata.yaml`` is
    then rebuilt from the files' summaries, keeping topics the old one listed. Running it
    on an intact bag rewrites no file, only ``metadata.yaml``'s counts.

    Raises
    ------
    RecorderError
        ``path`` is not a directory, holds no ``.mcap`` file, is still being recorded, or
        a backup from an earlier recovery is in the way.
    """
    from srm_stand.integrity import salvage_file, verify_mcap_file

    path = Path(path)
    if path.is_file() and path.suffix == '.mcap':
        path = path.parent
    if not path.is_dir():
        raise RecorderError(f'{path}: not a bag directory')
    old: dict[str, Any] = {}
    meta_path = path / 'metadata.yaml'
    if meta_path.is_file():
        with contextlib.suppress(yaml.YAMLError, OSError, AttributeError):
            old = (yaml.safe_load(meta_path.read_text()) or {}).get('rosbag2_bagfile_information', {}) or {}
    if not isinstance(old, dict):
        old = {}
    files = _mcap_files(path, old.get('relative_file_paths', []) or [])
    if not files:
        hint = (' (SQLite3 bags cannot be recovered here: srm verify checks them)'
                if any(path.glob('*.db3')) else '')
        raise RecorderError(f'{path}: no .mcap file to recover{hint}')
    for file in files:
        _check_not_recording(file)
    report = RecoveryReport(path=path)
    old_info = dict(old) if old else {'version': _ROSBAG2_VERSION, 'storage_identifier': 'mcap'}
    for file in files:
        check = verify_mcap_file(file, decode=False)
        if not check.spans:
            report.intact.append(file.name)
            continue
        salvage = salvage_file(file, old_info, backup=backup, check=check)
        report.repaired.append(file.name)
        report.dropped_bytes += salvage.dropped_bytes
        report.spans.extend(salvage.spans)
        if salvage.backup:
            report.backups.append(salvage.backup)
    topics: dict[str, TopicStats] = {}
    announced: dict[str, int] = {}
    for entry in old.get('topics_with_message_count', []) or []:
        tm = (entry or {}).get('topic_metadata', {}) or {}
        if 'name' in tm:
            qos = tm.get('offered_qos_profiles') or []
            if isinstance(qos, str):
                qos = yaml.safe_load(qos) or []
            topics[tm['name']] = TopicStats(
                name=tm['name'], msgtype=tm.get('type', ''), definition='',
                type_hash=tm.get('type_description_hash', ''), offered_qos_profiles=qos)
            if isinstance(entry.get('message_count'), int):
                announced[tm['name']] = entry['message_count']
    file_stats: list[_FileStats] = []
    for file in files:
        stats, channels = _file_summary(file)
        file_stats.append(stats)
        for topic, msgtype, digest, qos, count in channels:
            t = topics.setdefault(topic, TopicStats(name=topic, msgtype=msgtype, definition='',
                                                    type_hash=digest, offered_qos_profiles=qos))
            t.offered_qos_profiles = qos    # must match the channel exactly (rosbags compares)
            t.message_count += count
    report.message_count = sum(f.message_count for f in file_stats)
    report.kept = {t.name: t.message_count for t in topics.values()}
    report.lost = {name: n - report.kept.get(name, 0) for name, n in announced.items()
                   if n > report.kept.get(name, 0)}
    starts = [f.start_ns for f in file_stats if f.message_count]
    report.origin_ns = min(starts) if starts else None
    compression = (old.get('custom_data') or {}).get('srm_stand.chunk_compression', 'none')
    _write_metadata_file(path, _bag_information(files=file_stats, topics=topics.values(),
                                                compression=compression))
    return report
