"""Bag integrity: damaged bytes are found, named and salvaged, never read as if they were good.

Three layers, all without ROS:

* **Checked MCAP reading** (:func:`checked_messages`): every chunk a reader loads is
  checked against its record lengths, its compression frame and its CRC32; a chunk that
  fails raises :class:`~srm_stand.errors.DamagedBagError` naming the file, the damaged
  record-time span and the byte offsets (or, with ``skip_damaged``, is reported as a
  :class:`DamagedSpan` gap and skipped). :mod:`srm_stand.bag_io` routes every read path
  (``srm analyze``, ``report``, ``play``, ``fly``, ``import``) through it.
* **Verification** (:func:`verify_bag`, ``srm verify BAG...``): a linear walk over every
  record of every file (it does not trust the summary): chunk CRCs, record lengths, the
  data-section CRC, the summary CRC, each message's CDR decodability against its schema,
  SampleBlock invariants (length, finite values, index continuity per sensor) and
  ``metadata.yaml`` against the files.
* **Recovery** (:func:`recover_bag`, ``srm record --recover BAG``): every message whose
  bytes are intact is written into a new file (CRC-checked chunks; the messages before a
  cut inside a truncated chunk, uncompressed or zstd), swapped in atomically, the original
  kept as ``NAME.mcap.orig`` unless ``backup=False``; summary, index and ``metadata.yaml``
  are rebuilt, and what was kept and lost is reported per topic with record-time spans.

A message is *intact* when it comes from a chunk whose CRC32 matches, or from the part of
a cut chunk that precedes the cut (a cut does not alter the bytes before it). A chunk whose
CRC fails is dropped whole: its messages cannot be told apart from the damaged ones (at
most one chunk, 1 MiB or 0.25 s of record time for the bags this project writes).
SQLite3 bags carry no checksum: verification runs SQLite's integrity check and decodes
every message, which finds structural damage but not a changed byte inside a message that
still decodes.
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import json
import math
import mmap
import os
import re
import sqlite3
import struct
import sys
import time
import zlib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from srm_stand.errors import BagError, DamagedBagError

__all__ = [
    'MAGIC',
    'SKIP_HINT',
    'BagVerification',
    'DamagedSpan',
    'FileSalvage',
    'FileVerification',
    'check_summary',
    'checked_messages',
    'crc32_combine',
    'damage_message',
    'damaged_chunks',
    'diagnose_unopenable',
    'record_main',
    'recover_main',
    'salvage_file',
    'span_text',
    'verify_bag',
    'verify_main',
    'verify_mcap_file',
    'verify_sqlite_file',
]

MAGIC = b'\x89MCAP0\r\n'
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 2, 3, 4, 5, 6
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX = 7, 8, 9, 10
OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 11, 12, 13, 14, 15
_SUMMARY_OPS = frozenset({OP_SCHEMA, OP_CHANNEL, OP_CHUNK_INDEX, OP_ATTACHMENT_INDEX, OP_STATISTICS,
                          OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_FOOTER})
_COMPRESSIONS = (b'', b'zstd', b'lz4')
_CHUNK_HEAD = struct.Struct('<QQQII')       # start, end, uncompressed size, crc, len(compression)
_MSG_HEAD = struct.Struct('<HIQQ')          # channel id, sequence, log time, publish time
_U16 = struct.Struct('<H')
_U32 = struct.Struct('<I')
_U64 = struct.Struct('<Q')
_REC_HEAD = struct.Struct('<BQ')
_FOOTER = struct.Struct('<QQI')
#: a chunk record header as it appears in a file (opcode 6, length < 4 GiB): resync pattern
_CHUNK_PATTERN = re.compile(rb'\x06....\x00\x00\x00\x00', re.DOTALL)
_DATA_END_BYTES = b'\x0f\x04' + bytes(7)  # a DataEnd record header (opcode 0x0f, length 4)
_DATA_END_PATTERN = re.compile(re.escape(_DATA_END_BYTES))
_MAX_CHUNK = 1 << 32
_BATCH_BYTES = 4 << 20   # chunks checked together in one vectorised pass
#: the end of a reader's damage message; commands without ``--skip-damaged`` remove it
SKIP_HINT = ', or add --skip-damaged to go on without it'
_HINT_VERIFY = "'srm verify {bag}' lists every damaged span"
_HINT_RECOVER = "'srm record --recover {bag}' salvages the intact messages (keeps the original as .orig)"


# --------------------------------------------------------------------------- spans

@dataclass(frozen=True, slots=True)
class DamagedSpan:
    """One damaged range of a bag file.

    Attributes
    ----------
    file : str
        The storage file (``.mcap``/``.db3``) or ``metadata.yaml``.
    offset, end_offset : int
        Byte range ``[offset, end_offset)`` in ``file`` that cannot be trusted.
    reason : str
        What is wrong (``chunk CRC mismatch``, ``file cut at byte N``, ...).
    start_ns, end_ns : int or None
        Log-time span (ns, bag time) of the messages that are missing because of it;
        None where the bytes give no bound (to the start / to the end of the record).
    lost_messages : int
        Messages known to be lost with it (-1: unknown).
    """

    file: str
    offset: int
    end_offset: int
    reason: str
    start_ns: int | None = None
    end_ns: int | None = None
    lost_messages: int = -1

    def describe(self, origin_ns: int | None = None) -> str:
        """``record time 1.250-1.500 s, bytes 4096-8192 of x.mcap (chunk CRC mismatch)``."""
        when = ('no message data (index/summary only)' if self.lost_messages == 0
                else span_text(self.start_ns, self.end_ns, origin_ns))
        return f'{when}, bytes {self.offset}-{self.end_offset} of {Path(self.file).name} ({self.reason})'


    def as_dict(self, origin_ns: int | None = None) -> dict[str, Any]:
        """JSON form: times as s of record time (None where unbounded)."""
        def rel(t: int | None) -> float | None:
            return None if t is None or origin_ns is None else (t - origin_ns) / 1e9

        return {'file': self.file, 'offset': self.offset, 'end_offset': self.end_offset,
                'reason': self.reason, 'start_s': rel(self.start_ns), 'end_s': rel(self.end_ns),
                'start_ns': self.start_ns, 'end_ns': self.end_ns, 'lost_messages': self.lost_messages}


def span_text(start_ns: int | None, end_ns: int | None, origin_ns: int | None) -> str:
    """``record time 1.250-1.500 s`` (``start``/``end`` where a bound is unknown)."""
    def rel(t: int | None, open_: str) -> str:
        if t is None or origin_ns is None:
            return open_
        return f'{(t - origin_ns) / 1e9:.3f}'

    return f'record time {rel(start_ns, "start")}-{rel(end_ns, "end")} s'


def damage_message(bag: str | Path, spans: Sequence[DamagedSpan], origin_ns: int | None, *,
                   skip_hint: bool = True) -> str:
    """The one-line error of a reader that met damaged data."""
    first = spans[0]
    more = f' (+{len(spans) - 1} more)' if len(spans) > 1 else ''
    text = (f'{bag}: damaged data at {first.describe(origin_ns)}{more}; '
            f'{_HINT_VERIFY.format(bag=bag)}, {_HINT_RECOVER.format(bag=bag)}')
    if skip_hint:
        text += SKIP_HINT
    return text


class _BadRecordError(Exception):
    """A record that does not parse; ``truncated`` when it runs past the end of the file."""

    def __init__(self, reason: str, *, truncated: bool = False) -> None:
        super().__init__(reason)
        self.reason = reason
        self.truncated = truncated


# --------------------------------------------------------------------------- records

@dataclass(slots=True)
class _ChunkHead:
    offset: int
    end: int            # offset past the record
    start_ns: int
    end_ns: int
    usize: int
    crc: int
    compression: str
    data_off: int
    data_len: int

    @property
    def key(self) -> tuple[int, int, int, int]:
        """What identifies the chunk's content (a duplicated copy has the same)."""
        return (self.start_ns, self.end_ns, self.crc, self.usize)


def _chunk_head(buf: Any, pos: int, size: int) -> _ChunkHead:
    """Parse the chunk record header at ``pos`` (opcode already known); _BadRecordError if implausible."""
    if pos + 9 + 32 > size:
        raise _BadRecordError('chunk header cut', truncated=True)
    (length,) = _U64.unpack_from(buf, pos + 1)
    start, end, usize, crc, clen = _CHUNK_HEAD.unpack_from(buf, pos + 9)
    if clen > 8:
        raise _BadRecordError('chunk header unreadable (compression name)')
    if pos + 41 + clen + 8 > size:
        raise _BadRecordError('chunk header cut', truncated=True)
    comp = bytes(buf[pos + 41:pos + 41 + clen])
    if comp not in _COMPRESSIONS:
        raise _BadRecordError('chunk header unreadable (compression name)')
    (rlen,) = _U64.unpack_from(buf, pos + 41 + clen)
    if length != 40 + clen + rlen or rlen >= _MAX_CHUNK or usize >= _MAX_CHUNK:
        raise _BadRecordError('chunk record length does not match its content')
    if start > end or (comp == b'' and usize != rlen):
        raise _BadRecordError('chunk header unreadable (times or sizes)')
    head = _ChunkHead(pos, pos + 9 + length, start, end, usize, crc, comp.decode(), pos + 49 + clen, rlen)
    if head.end > size:
        raise _BadRecordError(f'file cut at byte {size} inside a chunk', truncated=True)
    return head


def _decompress(head: _ChunkHead, data: Any) -> bytes | memoryview:
    if head.compression == '':
        return data
    try:
        if head.compression == 'zstd':
            import zstandard

            raw = zstandard.ZstdDecompressor().decompress(bytes(data), max_output_size=head.usize)
        else:
            import lz4.frame

            raw = lz4.frame.decompress(bytes(data))
    except Exception as exc:  # zstd/lz4 raise their own error types for a corrupt frame
        why = f'{head.compression} frame does not decompress ({type(exc).__name__})'
        raise _BadRecordError(why) from None
    if len(raw) != head.usize:
        raise _BadRecordError(f'chunk decompresses to {len(raw)} bytes, header says {head.usize}')
    return raw


def _load_chunk(buf: Any, head: _ChunkHead) -> tuple[bytes | memoryview, bool]:
    """Checked records of a chunk; ``(records, crc_checked)``; _BadRecordError on any mismatch."""
    raw = _decompress(head, buf[head.data_off:head.data_off + head.data_len])
    if head.crc:
        if zlib.crc32(raw) != head.crc:
            raise _BadRecordError('chunk CRC mismatch')
        return raw, True
    return raw, False


def _records(data: Any, base: int = 0) -> Iterator[tuple[int, int, int]]:
    """``(opcode, content start, content end)`` of the records in ``data``; _BadRecordError if malformed."""
    pos, size = 0, len(data)
    while pos < size:
        if pos + 9 > size:
            raise _BadRecordError(f'record header cut at byte {base + pos}', truncated=True)
        op, length = _REC_HEAD.unpack_from(data, pos)
        end = pos + 9 + length
        if end > size:
            raise _BadRecordError(f'record at byte {base + pos} runs past its container', truncated=True)
        if not OP_HEADER <= op <= OP_DATA_END:
            raise _BadRecordError(f'unknown record opcode 0x{op:02x} at byte {base + pos}')
        yield op, pos + 9, end
        pos = end


def _string(data: Any, pos: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(data, pos)
    end = pos + 4 + n
    if end > len(data):
        raise _BadRecordError('string runs past its record')
    return bytes(data[pos + 4:end]).decode('utf-8', 'replace'), end


@dataclass(slots=True)
class _SchemaRec:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(slots=True)
class _ChannelRec:
    id: int
    schema_id: int
    topic: str
    encoding: str
    metadata: dict[str, str]


def _parse_schema(data: Any, a: int, b: int) -> _SchemaRec:
    rec = data[a:b]
    (sid,) = _U16.unpack_from(rec, 0)
    name, p = _string(rec, 2)
    enc, p = _string(rec, p)
    (n,) = _U32.unpack_from(rec, p)
    if p + 4 + n > len(rec):
        raise _BadRecordError('schema record malformed')
    return _SchemaRec(sid, name, enc, bytes(rec[p + 4:p + 4 + n]))


def _parse_channel(data: Any, a: int, b: int) -> _ChannelRec:
    rec = data[a:b]
    cid, sid = struct.unpack_from('<HH', rec, 0)
    topic, p = _string(rec, 4)
    enc, p = _string(rec, p)
    (n,) = _U32.unpack_from(rec, p)
    p += 4
    end = p + n
    if end > len(rec):
        raise _BadRecordError('channel record malformed')
    meta: dict[str, str] = {}
    while p < end:
        k, p = _string(rec, p)
        v, p = _string(rec, p)
        meta[k] = v
    return _ChannelRec(cid, sid, topic, enc, meta)


def _chunk_messages(records: Any, wanted: Any, start: int, stop: int,
                    ) -> list[tuple[int, int, int, bytes]]:
    """``(log_ns, channel_id, publish_ns, data)`` of the wanted messages in a chunk, by log time."""
    out = []
    for op, a, b in _records(records):
        if op == OP_MESSAGE:
            if b - a < 22:
                raise _BadRecordError('message record shorter than its header')
            cid, _, log, pub = _MSG_HEAD.unpack_from(records, a)
            if (wanted is None or cid in wanted) and start <= log < stop:
                out.append((log, cid, pub, bytes(records[a + 22:b])))
    out.sort(key=lambda m: m[0])
    return out


# --------------------------------------------------------------------------- summary

def check_summary(path: Path, buf: Any = None) -> str | None:
    """Why the footer/summary of an MCAP file cannot be trusted, or None when it checks out."""
    with _Mapped(path) if buf is None else _NullCtx(buf) as mm:
        size = len(mm)
        if size < 8 + 29 + 8 or bytes(mm[:8]) != MAGIC:
            return 'not an MCAP file (magic missing)' if size >= 8 else f'file is {size} bytes long'
        if bytes(mm[size - 8:]) != MAGIC:
            return f'file cut at byte {size} (end magic missing: no footer and summary)'
        fpos = size - 8 - 29
        if mm[fpos] != OP_FOOTER or _U64.unpack_from(mm, fpos + 1)[0] != 20:
            return 'footer record damaged'
        summary_start, _, crc = _FOOTER.unpack_from(mm, fpos + 9)
        if summary_start and not 8 <= summary_start <= fpos:
            return 'footer points outside the file (summary offset damaged)'
        if crc and summary_start and zlib.crc32(mm[summary_start:fpos + 9 + 16]) != crc:
            return 'summary CRC mismatch (chunk index, statistics or footer damaged)'
    return None


class _NullCtx:
    def __init__(self, value: Any) -> None:
        self.value = value

    def __enter__(self) -> Any:
        return self.value

    def __exit__(self, *exc: object) -> None:
        pass


class _Mapped:
    """``with _Mapped(path) as mm``: a read-only mmap (an empty file gives b'')."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._f: Any = None
        self._mm: Any = None

    def __enter__(self) -> Any:
        self._f = self.path.open('rb')
        if os.fstat(self._f.fileno()).st_size == 0:
            return b''
        self._mm = mmap.mmap(self._f.fileno(), 0, access=mmap.ACCESS_READ)
        return self._mm

    def __exit__(self, *exc: object) -> None:
        if self._mm is not None:
            # BufferError: numpy views of the map are still alive (e.g. in the traceback of
            # the error that ends the with-block, which must not be replaced by this one): the
            # map is closed when the last of them goes
            with contextlib.suppress(BufferError):
                self._mm.close()
        self._f.close()


# --------------------------------------------------------------------------- checked reading

def checked_messages(storage: Any, connections: Sequence[Any], start: int | None, stop: int | None, *,
                     bag: str | Path, origin_ns: int | None,
                     on_damage: Callable[[DamagedSpan], None] | None = None,
                     ) -> Iterator[tuple[Any, int, bytes]]:
    """``(connection, log_ns, cdr)`` of a rosbags MCAP storage, every chunk checked.

    Chunks come from the storage's (CRC-checked, see :func:`check_summary`) chunk index and
    are merged in log-time order. A chunk that is not at its indexed offset, does not
    parse, decompress, or match its CRC raises :class:`DamagedBagError`; with ``on_damage``
    the chunk is skipped and its :class:`DamagedSpan` passed to ``on_damage`` instead (once,
    when the merge reaches the chunk's start time).
    """
    import heapq

    path = Path(storage.path)
    conn_by_id = {c.id: c for c in connections}
    lo = -1 if start is None else start
    hi = (1 << 64) if stop is None else stop
    chunks = [c for c in storage.chunks
              if c.message_end_time >= lo and c.message_start_time < hi
              and any(c.channel_count.get(cid, 0) for cid in conn_by_id)]
    if not chunks:
        return
    chunks.sort(key=lambda c: (c.message_start_time, c.chunk_start_offset))
    with _Mapped(path) as mm:
        size = len(mm)

        def load(info: Any) -> list[tuple[int, int, int, bytes]] | DamagedSpan:
            pos = info.chunk_start_offset
            try:
                if pos + 9 > size or mm[pos] != OP_CHUNK:
                    raise _BadRecordError('no chunk at its indexed offset (bytes inserted, removed or '
                                          'overwritten)',
                               truncated=pos + 9 > size)
                head = _chunk_head(mm, pos, size)
                if head.start_ns != info.message_start_time or head.end_ns != info.message_end_time:
                    raise _BadRecordError('chunk header does not match the chunk index')
                records, _ = _load_chunk(mm, head)
                return _chunk_messages(records, conn_by_id, lo, hi)
            except (_BadRecordError, struct.error) as exc:
                reason = exc.reason if isinstance(exc, _BadRecordError) else 'record unreadable'
                return DamagedSpan(str(path), pos, min(size, pos + info.chunk_length), reason,
                                   info.message_start_time, info.message_end_time,
                                   sum(info.channel_count.values()))

        def damaged(span: DamagedSpan) -> None:
            if on_damage is None:
                raise DamagedBagError(damage_message(bag, [span], origin_ns), path=bag, spans=(span,))
            on_damage(span)

        sequential = all(a.message_end_time <= b.message_start_time for a, b in itertools.pairwise(chunks))
        if sequential:
            for info in chunks:
                got = load(info)
                if isinstance(got, DamagedSpan):
                    damaged(got)
                    continue
                for log, cid, _, data in got:
                    yield conn_by_id[cid], log, data
            return

        def source(k: int, info: Any) -> Iterator[tuple[int, int, int, Any, Any]]:
            yield info.message_start_time, k, -1, None, None      # sentinel: load lazily
            got = load(info)
            if isinstance(got, DamagedSpan):
                yield info.message_start_time, k, 0, None, got
                return
            for i, (log, cid, _, data) in enumerate(got):
                yield log, k, i + 1, conn_by_id[cid], data

        for log, _, idx, conn, data in heapq.merge(*(source(k, c) for k, c in enumerate(chunks))):
            if idx < 0:
                continue
            if conn is None:
                damaged(data)
                continue
            yield conn, log, data


def diagnose_unopenable(bag: Path) -> BagError | None:
    """A precise error for a bag rosbags cannot open (cut file, empty file, missing
    metadata.yaml, damaged summary, SQLite damage), or None when nothing specific is found."""
    if bag.is_dir():
        meta = bag / 'metadata.yaml'
        files = sorted(p for p in bag.iterdir() if p.suffix in ('.mcap', '.db3'))
        if not meta.is_file():
            what = ', '.join(p.name for p in files) or 'no .mcap/.db3 file either'
            return BagError(f"{meta}: missing (the bag's index of files and topics; found {what}); "
                            f"'srm record --recover {bag}' rebuilds it from the .mcap files")
    else:
        files = [bag]
    for f in files:
        size = f.stat().st_size if f.exists() else -1
        if size == 0:
            return BagError(f'{f}: empty file (0 bytes: the recording stopped before anything was '
                            f"written); nothing to read — record again, or 'srm record --recover {bag}' "
                            'to make it a valid empty bag')
        if f.suffix == '.db3':
            problem = _sqlite_problem(f)
            if problem:
                span = DamagedSpan(str(f), 0, size, problem)
                return DamagedBagError(damage_message(bag, [span], None, skip_hint=False), path=bag,
                                       spans=(span,))
            continue
        if f.suffix != '.mcap':
            continue
        problem = check_summary(f)
        if problem is None:
            continue
        spans, origin = _walk_damage(f)
        if not spans:
            spans = [DamagedSpan(str(f), 0, size, problem)]
        return DamagedBagError(
            f'{bag}: cannot be read as it is: {spans[0].describe(origin)}'
            f'{f" (+{len(spans) - 1} more)" if len(spans) > 1 else ""}; '
            f'{_HINT_VERIFY.format(bag=bag)}, {_HINT_RECOVER.format(bag=bag)} and makes it readable',
            path=bag, spans=tuple(spans))
    return None


def _walk_damage(f: Path) -> tuple[list[DamagedSpan], int | None]:
    try:
        res = verify_mcap_file(f, decode=False)
    except Exception:  # a diagnosis must never hide the original error
        return [], None
    return res.spans, res.start_ns


def _sqlite_problem(f: Path) -> str | None:
    try:
        con = sqlite3.connect(f'file:{f}?mode=ro&immutable=1', uri=True)
        try:
            rows = con.execute('PRAGMA integrity_check').fetchall()
        finally:
            con.close()
    except sqlite3.Error as exc:
        return f'SQLite: {str(exc).splitlines()[0]}'
    if rows != [('ok',)]:
        return f'SQLite integrity check: {rows[0][0]}'.splitlines()[0][:160]
    return None


# --------------------------------------------------------------------------- decoding checks

class _Decoder:
    """Decodability of CDR messages against their schemas (fast path for SampleBlock)."""

    def __init__(self) -> None:
        # keyed by type name and the schema text the file carries: a recording made with an
        # older definition of one of our messages decodes against its own schema
        self._funcs: dict[tuple[str, bytes], Callable[[bytes], str | None] | None] = {}
        self._store: Any = None

    def check(self, msgtype: str, schema: bytes, data: bytes) -> str | None:
        key = (msgtype, bytes(schema))
        func = self._funcs.get(key, False)
        if func is False:
            func = self._make(msgtype, key[1])
            self._funcs[key] = func
        return None if func is None else func(data)

    def _make(self, msgtype: str, schema: bytes) -> Callable[[bytes], str | None] | None:
        from srm_stand.bag_io import SAMPLE_BLOCK_TYPE, normalize_type, recorded_typestore, typestore

        name = normalize_type(msgtype) if msgtype else ''
        current = _schema_is_current(name, schema)
        if name == SAMPLE_BLOCK_TYPE and current:
            return _check_sample_block
        store = typestore()
        if not current:   # decoded against the file's own definition; unknown if it does not parse
            store = recorded_typestore(name, schema.decode('utf-8', 'replace'))
            if store is None:
                return None
        if name not in store.types:
            return None

        def check(data: bytes) -> str | None:
            try:
                store.deserialize_cdr(data, name)
            except Exception as exc:
                return f'{name} does not decode ({type(exc).__name__})'
            return None

        return check


def _schema_is_current(name: str, schema: bytes) -> bool:
    """True when the file's schema for ``name`` is the definition this install knows."""
    if not schema:
        return True
    from srm_stand.recorder import message_definition

    try:
        return message_definition(name).encode() == schema
    except Exception:
        return False


_SB_HEAD = struct.Struct('<iI')


def _cdr_str(data: bytes, pos: int) -> int:
    pos = (pos + 3) & ~3
    (n,) = _U32.unpack_from(data, pos + 4)
    end = pos + 4 + n
    if n == 0 or end + 4 > len(data) or data[end + 3] != 0:
        raise ValueError('string')
    return end


def _check_sample_block(data: bytes) -> str | None:
    """CDR layout and invariants of one SampleBlock: None when good, else why not."""
    import numpy as np

    try:
        if len(data) < 4 or data[:4] != b'\x00\x01\x00\x00':
            return 'SampleBlock: not little-endian CDR'
        _, nsec = _SB_HEAD.unpack_from(data, 4)
        if nsec >= 1_000_000_000:
            return 'SampleBlock: header stamp nanoseconds >= 1e9'
        pos = 8
        for _ in range(4):       # frame_id, sensor_id, quantity, unit (positions relative to byte 4)
            pos = _cdr_str(data, pos)
        pos = (pos + 7) & ~7
        rate, _first = struct.unpack_from('<dQ', data, pos + 4)
        pos += 16
        (count,) = _U32.unpack_from(data, pos + 4)
        if count == 0 and len(data) in (pos + 8, ((pos + 4 + 7) & ~7) + 4):
            return None if math.isfinite(rate) and rate > 0 else f'SampleBlock: sample_rate {rate!r} Hz'
        pos = (pos + 4 + 7) & ~7
        if pos + 4 + 8 * count != len(data):
            return f'SampleBlock: {count} samples announced, {max(0, len(data) - pos - 4)} bytes present'
        if not (math.isfinite(rate) and rate > 0):
            return f'SampleBlock: sample_rate {rate!r} Hz'
        if count and np.isinf(np.frombuffer(data, '<f8', count, pos + 4)).any():
            return 'SampleBlock: infinite sample'
    except (struct.error, ValueError, IndexError):
        return 'SampleBlock: CDR layout broken'
    return None


def _sample_block_index(data: bytes) -> tuple[str, int, int]:
    """``(sensor_id, first_index, count)`` of a SampleBlock that passed :func:`_check_sample_block`."""
    pos = _cdr_str(data, 8)
    p = (pos + 3) & ~3
    (n,) = _U32.unpack_from(data, p + 4)
    sensor = data[p + 8:p + 8 + n - 1].decode('utf-8', 'replace')
    pos = p + 4 + n
    pos = _cdr_str(data, _cdr_str(data, pos))
    pos = (pos + 7) & ~7
    (first,) = _U64.unpack_from(data, pos + 12)
    (count,) = _U32.unpack_from(data, pos + 20)
    return sensor, first, count


# --------------------------------------------------------------------------- verification

@dataclass(slots=True)
class FileVerification:
    """Verification of one storage file."""

    file: str
    size: int = 0
    chunks: int = 0
    chunks_without_crc: int = 0
    messages: dict[str, int] = field(default_factory=dict)         # topic -> messages read intact
    spans: list[DamagedSpan] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    start_ns: int | None = None
    end_ns: int | None = None
    #: offsets of chunks whose CRC matched and whose message index was checked against every
    #: record (recovery copies them as they are without checking them again)
    trusted_chunks: set[int] = field(default_factory=set)


@dataclass(slots=True)
class BagVerification:
    """Verification of one bag: OK only when every file and ``metadata.yaml`` check out."""

    bag: str
    files: list[FileVerification] = field(default_factory=list)
    spans: list[DamagedSpan] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    origin_ns: int | None = None

    @property
    def ok(self) -> bool:
        return not self.spans

    def as_dict(self) -> dict[str, Any]:
        return {
            'bag': self.bag, 'ok': self.ok,
            'damaged': [s.as_dict(self.origin_ns) for s in self.spans],
            'files': [{'file': f.file, 'size': f.size, 'chunks': f.chunks,
                       'chunks_without_crc': f.chunks_without_crc, 'messages': f.messages,
                       'notes': f.notes} for f in self.files],
            'notes': self.notes,
        }

    def text(self) -> str:
        total = sum(sum(f.messages.values()) for f in self.files)
        size = sum(f.size for f in self.files)
        if self.ok:
            extra = ''
            unchecked = sum(f.chunks_without_crc for f in self.files)
            if unchecked:
                extra = f' (structure only for {unchecked} chunk(s) without CRC)'
            how = 'every CRC and record checked'
            if self.files and all(f.file.endswith('.db3') for f in self.files):
                how = 'SQLite integrity check passed, every message decoded (SQLite3 has no checksums)'
            lines = [f'{self.bag}: OK — {total} messages, {size} bytes, {how}{extra}']
        else:
            lines = [f'{self.bag}: DAMAGED — {len(self.spans)} damaged range(s); {total} messages intact']
            lines += [f'  {s.describe(self.origin_ns)}' for s in self.spans]
            lines.append(f"  fix: 'srm record --recover {self.bag}' keeps every intact message "
                         f'(original kept as .orig); or read around it with --skip-damaged')
        lines += [f'  note: {n}' for n in self.notes + [n for f in self.files for n in f.notes]]
        return '\n'.join(lines)


def verify_mcap_file(path: Path, *, decode: bool = True, jobs: int = 1,
                     parallel_min: int = 256 << 20) -> FileVerification:
    """Walk every record of one MCAP file (not trusting its summary).

    ``jobs`` > 1 (0: the idle cores, :func:`_idle_cores`) and a file of at least
    ``parallel_min`` bytes with an intact summary: the
    file is cut at chunk boundaries into ``jobs`` parts walked in parallel processes (the
    data-section CRC is combined from the parts); any damage found makes it walk the whole
    file again in one process, so damaged ranges are always reported the same way.
    """
    path = Path(path)
    big = path.stat().st_size >= parallel_min
    if jobs == 0:        # automatic: the cores idle right now, for a file worth splitting
        jobs = _idle_cores() if big else 1
    if jobs > 1 and big:
        got = _verify_parallel(path, decode=decode, jobs=jobs)
        if got is not None:
            return got
    res, pending, good, blocks, _ = _verify_part(path, decode=decode)
    _check_blocks(blocks, res)
    res.spans.extend(_bound_spans(str(path), pending, good))
    return res


def _verify_part(path: Path, *, decode: bool, start: int = 8, stop: int | None = None,
                 schemas: dict[int, _SchemaRec] | None = None,
                 channels: dict[int, _ChannelRec] | None = None, final: bool = True,
                 ) -> tuple[FileVerification, list[Any], list[Any], dict[str, list[Any]],
                            tuple[int, int, int | None, int]]:
    """Walk ``[start, stop)`` (record-aligned); returns (result, damage, intact chunks, blocks,
    (crc of the walked data-section bytes, bytes covered, DataEnd offset or None, stored CRC))."""
    res = FileVerification(file=str(path))
    decoder = _Decoder()
    schemas = {} if schemas is None else dict(schemas)
    channels = {} if channels is None else dict(channels)
    pending: list[tuple[int, int, str, Any]] = []   # damage before its time bounds are known
    good_chunks: list[tuple[int, int, int]] = []     # (offset, start_ns, end_ns) of intact chunks
    seen_chunks: set[tuple[int, int, int, int]] = set()
    layouts: set[tuple[int, int]] = set()          # (channel, size) decoded once in CRC-checked chunks
    blocks: dict[str, list[Any]] = {}    # sensor -> (log, first_index, count) tuples or (n, 3) arrays
    with _Mapped(path) as mm:
        size = res.size = len(mm)
        if size == 0:
            res.spans.append(DamagedSpan(str(path), 0, 0, 'empty file (0 bytes)'))
            return res, [], [], {}, (0, 0, None, 0)
        if start == 8 and (size < 8 or bytes(mm[:8]) != MAGIC):
            pending.append((0, min(8, size), 'MCAP magic missing at the start', None))
        pos = start
        stop = size if stop is None else stop
        data_end = None
        stored_crc = 0

        view = memoryview(mm)
        # running data-section CRC and the offset it covers up to (a part after the first starts at 0)
        dcrc = [zlib.crc32(view[:min(8, size)]), min(8, size)] if start == 8 else [0, start]
        batch: list[tuple[Any, ...]] = []
        batch_keys: set[tuple[int, int, int, int]] = set()
        batch_bytes = [0]

        def damage(a: int, b: int, reason: str, head: _ChunkHead | None = None) -> None:
            pending.append((a, b, reason, head))

        def crc_to(stop: int) -> None:
            if dcrc[1] <= stop and not pending:
                dcrc[0] = zlib.crc32(view[dcrc[1]:stop], dcrc[0])
                dcrc[1] = stop

        def accept(c_pos: int, head: _ChunkHead, key: tuple[int, int, int, int], checked: bool,
                   msgs: int, *, indexed: bool) -> None:
            seen_chunks.add(key)
            if not checked:
                res.chunks_without_crc += 1
            elif indexed:
                res.trusted_chunks.add(c_pos)
            if msgs:
                good_chunks.append((c_pos, head.start_ns, head.end_ns))
                res.start_ns = head.start_ns if res.start_ns is None else min(res.start_ns, head.start_ns)
                res.end_ns = head.end_ns if res.end_ns is None else max(res.end_ns, head.end_ns)

        def flush() -> None:
            """Check the pending chunks together (one vectorised pass), else one by one."""
            items = list(batch)
            batch.clear()
            batch_keys.clear()
            batch_bytes[0] = 0
            if not items:
                return
            if len(items) > 1:
                try:
                    counts = _fast_batch([(it[4], it[6]) for it in items], schemas, channels, res=res,
                                         decoder=decoder, blocks=blocks, decode=decode,
                                         checked=all(it[5] for it in items), layouts=layouts)
                except (_BadRecordError, struct.error):
                    counts = None
                if counts is not None:
                    for it, n in zip(items, counts, strict=True):
                        accept(it[0], it[2], it[3], it[5], n, indexed=True)
                    return
            for c_pos, c_end, head, key, records, checked, index in items:
                try:
                    fast = _fast_batch([(records, index)], schemas, channels, res=res, decoder=decoder,
                                       blocks=blocks, decode=decode, checked=checked, layouts=layouts)
                    msgs = fast[0] if fast is not None else _verify_records(
                        records, schemas, channels, res=res, decoder=decoder, blocks=blocks, decode=decode)
                except (_BadRecordError, struct.error) as exc:
                    why = exc.reason if isinstance(exc, _BadRecordError) else 'record unreadable'
                    damage(c_pos, c_end, why, head)
                    continue
                accept(c_pos, head, key, checked, msgs, indexed=fast is not None)

        while pos < stop:
            if pos + 9 > size:
                damage(pos, size, f'file cut at byte {size} (record header incomplete)')
                break
            op, length = _REC_HEAD.unpack_from(mm, pos)
            try:
                if op == OP_CHUNK:
                    head = _chunk_head(mm, pos, size)
                elif OP_HEADER <= op <= OP_DATA_END and pos + 9 + length <= size:
                    head = None
                elif OP_HEADER <= op <= OP_DATA_END and length < _MAX_CHUNK:
                    raise _BadRecordError(f'file cut at byte {size} inside a record', truncated=True)
                else:
                    raise _BadRecordError(f'unreadable bytes (opcode 0x{op:02x})')
            except _BadRecordError as exc:
                flush()
                nxt = _resync(mm, pos + 1, size)
                reason = exc.reason
                if exc.truncated and nxt >= size:
                    reason = f'file cut at byte {size}' if 'cut' not in reason else reason
                damage(pos, nxt, reason)
                pos = nxt
                continue
            end = pos + 9 + length
            if op == OP_CHUNK:
                res.chunks += 1
                key = head.key
                try:
                    records, checked = _load_chunk(view, head)      # uncompressed: no copy
                    if checked and (key in seen_chunks or key in batch_keys):
                        raise _BadRecordError('duplicated chunk (the same chunk appears twice)')
                except (_BadRecordError, struct.error) as exc:
                    flush()
                    why = exc.reason if isinstance(exc, _BadRecordError) else 'record unreadable'
                    nxt = _resync(mm, pos + 1, size)      # only a CRC-checked chunk is trusted again
                    damage(pos, max(end, nxt) if nxt < size else max(end, size), why, head)
                    pos = nxt
                    continue
                batch.append((pos, end, head, key, records, checked, _message_index(mm, end, size)))
                batch_keys.add(key)
                batch_bytes[0] += len(records)
                if batch_bytes[0] >= _BATCH_BYTES:
                    flush()
                crc_to(end)
                pos = end
                continue
            if op != OP_MESSAGE_INDEX:
                flush()
            if op in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE):
                try:
                    _verify_records(mm[pos:end], schemas, channels, res=res, decoder=decoder,
                                    blocks=blocks, decode=decode)
                except (_BadRecordError, struct.error) as exc:
                    damage(pos, end, exc.reason if isinstance(exc, _BadRecordError) else 'record unreadable')
                    pos = end
                    continue
            elif op == OP_DATA_END:
                data_end = pos
                (stored,) = _U32.unpack_from(mm, pos + 9) if length >= 4 else (0,)
                crc_to(pos)
                if not stored and res.chunks == 0:
                    res.notes.append('no CRC in this file (unchunked, no data-section CRC): records and '
                                     'messages checked, their bytes cannot be proven unchanged')
                stored_crc = stored
                if start == 8 and stored and not pending and dcrc[1] == pos and dcrc[0] != stored:
                    damage(8, pos, 'data-section CRC mismatch outside the chunks (index or metadata records)')
                pos = end
                break
            elif op == OP_FOOTER:
                break
            crc_to(end)
            pos = end
        flush()
        if data_end is None:
            crc_to(min(pos, stop))
        records = None      # chunk records were views of the map: drop them before it is closed
        view.release()
        if final and data_end is None and not any('cut' in p[2] for p in pending):
            damage(pos, size, f'file cut at byte {size} (no data end, summary or footer)')
        elif final and data_end is not None:
            problem = check_summary(path, mm)
            if problem:
                damage(data_end, size, problem)
    return res, pending, good_chunks, blocks, (dcrc[0], dcrc[1], data_end, stored_crc)


def _verify_parallel(path: Path, *, decode: bool, jobs: int) -> FileVerification | None:
    """See :func:`verify_mcap_file`; None when the file must be walked in one piece."""
    from concurrent.futures import ProcessPoolExecutor

    schemas: dict[int, _SchemaRec] = {}
    channels: dict[int, _ChannelRec] = {}
    with _Mapped(path) as mm:
        size = len(mm)
        if check_summary(path, mm) is not None:
            return None
        _summary_records(mm, size, schemas, channels)
        summary_start = _FOOTER.unpack_from(mm, size - 8 - 29 + 9)[0]
        offsets = []
        found, _ = _salvage_records(mm[summary_start:size - 8 - 29], complete=True)
        for op, a, _b in found:
            if op == OP_CHUNK_INDEX:
                offsets.append(_U64.unpack_from(mm, summary_start + a + 16)[0])
    offsets.sort()
    if len(offsets) < 2 * jobs or offsets[0] < 8:
        return None
    cuts = [8] + [offsets[len(offsets) * k // jobs] for k in range(1, jobs)] + [size]
    parts = list(itertools.pairwise(cuts))
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = [pool.submit(_verify_part, path, decode=decode, start=a, stop=b, schemas=schemas,
                               channels=channels, final=(k == len(parts) - 1))
                   for k, (a, b) in enumerate(parts)]
        results = [f.result() for f in futures]
    if any(r[1] for r in results):
        return None                                       # damage: walk it again in one piece
    res = FileVerification(file=str(path), size=size)
    blocks: dict[str, list[Any]] = {}
    good: list[Any] = []
    crc, covered = 0, 0
    data_end, stored = None, 0
    for (part, _, part_good, part_blocks, crc_info), (a, _) in zip(results, parts, strict=True):
        pcrc, pend, pde, pstored = crc_info
        res.chunks += part.chunks
        res.chunks_without_crc += part.chunks_without_crc
        res.trusted_chunks |= part.trusted_chunks
        for topic, n in part.messages.items():
            res.messages[topic] = res.messages.get(topic, 0) + n
        res.notes.extend(part.notes)
        for sensor, arrs in part_blocks.items():
            blocks.setdefault(sensor, []).extend(arrs)
        good.extend(part_good)
        for bound in (part.start_ns, part.end_ns):
            if bound is not None:
                res.start_ns = bound if res.start_ns is None else min(res.start_ns, bound)
                res.end_ns = bound if res.end_ns is None else max(res.end_ns, bound)
        if a == 8:
            crc, covered = pcrc, pend
        elif covered == a:
            crc, covered = crc32_combine(crc, pcrc, pend - a), pend
        if pde is not None:
            data_end, stored = pde, pstored
    pending: list[Any] = []
    if data_end is None:
        return None
    if stored and covered == data_end and crc != stored:
        pending.append((8, data_end, 'data-section CRC mismatch outside the chunks (index or metadata '
                        'records)', None))
    _check_blocks(blocks, res)
    res.spans.extend(_bound_spans(str(path), pending, good))
    return res


def _gf2_times(mat: list[int], vec: int) -> int:
    out, i = 0, 0
    while vec:
        if vec & 1:
            out ^= mat[i]
        vec >>= 1
        i += 1
    return out


def _gf2_square(mat: list[int]) -> list[int]:
    return [_gf2_times(mat, mat[n]) for n in range(32)]


def crc32_combine(crc1: int, crc2: int, len2: int) -> int:
    """CRC32 of ``A + B`` from ``crc32(A)``, ``crc32(B)`` and ``len(B)`` (zlib's crc32_combine)."""
    if len2 <= 0:
        return crc1
    odd = [0xEDB88320] + [1 << n for n in range(31)]
    even = _gf2_square(odd)
    odd = _gf2_square(even)
    while True:
        even = _gf2_square(odd)
        if len2 & 1:
            crc1 = _gf2_times(even, crc1)
        len2 >>= 1
        if not len2:
            break
        odd = _gf2_square(even)
        if len2 & 1:
            crc1 = _gf2_times(odd, crc1)
        len2 >>= 1
        if not len2:
            break
    return crc1 ^ crc2


def _plausible_next(mm: Any, pos: int, size: int) -> bool:
    if pos == size:
        return True
    if pos + 9 > size:
        return False
    op, length = _REC_HEAD.unpack_from(mm, pos)
    if op == OP_CHUNK:
        try:
            _chunk_head(mm, pos, size)
            return True
        except _BadRecordError as exc:
            return exc.truncated
    return OP_HEADER <= op <= OP_DATA_END and length < _MAX_CHUNK


def _resync(mm: Any, start: int, size: int) -> int:
    """Offset of the next chunk (header plausible, CRC matching) or DataEnd after ``start``."""
    pos = start
    while pos < size:
        m = _CHUNK_PATTERN.search(mm, pos)
        d = _DATA_END_PATTERN.search(mm, pos)
        cand = min(x.start() for x in (m, d) if x is not None) if (m or d) else size
        if cand >= size:
            return size
        if d is not None and cand == d.start():
            nxt = cand + 13
            if nxt + 9 <= size and mm[nxt] in _SUMMARY_OPS:
                return cand
        else:
            try:
                head = _chunk_head(mm, cand, size)
                _load_chunk(mm, head)
                return cand
            except _BadRecordError as exc:
                if exc.truncated and head_ok(mm, cand, size):
                    return cand            # a chunk cut by the end of the file: let the walker name it
        pos = cand + 1
    return size


def head_ok(mm: Any, pos: int, size: int) -> bool:
    """A chunk header at ``pos`` that parses except that its body runs past the end of the file."""
    try:
        if pos + 49 > size:
            return False
        _chunk_head(mm, pos, 1 << 62)
    except (_BadRecordError, struct.error):
        return False
    return True


def _bound_spans(file: str, pending: list[tuple[int, int, str, Any]],
                 good: list[tuple[int, int, int]]) -> list[DamagedSpan]:
    """Record-time bounds of each damaged byte range from the intact chunks around it."""
    import bisect

    offsets = [g[0] for g in good]
    out = []
    for a, b, reason, head in pending:
        k = bisect.bisect_left(offsets, a)
        before = max((g[2] for g in good[:k]), default=None)
        after = min((g[1] for g in good[k:]), default=None)
        s, e = before, after
        if head is not None and (before is None or head.start_ns >= before) and \
                (after is None or head.end_ns <= after):
            s, e = head.start_ns, head.end_ns      # the header's own bounds are consistent: tighter
        no_data = reason.startswith(('summary', 'footer', 'data-section', 'file cut at byte')) and \
            reason.endswith(('damaged)', 'damaged', 'records)', 'no footer and summary)'))
        if no_data:   # after the last chunk / outside the chunks: no message is missing
            out.append(DamagedSpan(file, a, b, reason, None, None, 0))
        else:
            out.append(DamagedSpan(file, a, b, reason, s, e))
    return out


def _verify_records(records: Any, schemas: dict[int, _SchemaRec], channels: dict[int, _ChannelRec], *,
                    res: FileVerification, decoder: _Decoder,
                    blocks: dict[str, list[tuple[int, int, int]]], decode: bool) -> int:
    """Parse and check the records of one chunk (or one top-level record); returns messages.

    Messages are only counted in ``res`` when the whole container checks out."""
    count: dict[str, int] = {}
    found: list[tuple[str, int, int, int]] = []
    n = 0
    for op, a, b in _records(records):
        if op == OP_SCHEMA:
            s = _parse_schema(records, a, b)
            schemas[s.id] = s
        elif op == OP_CHANNEL:
            c = _parse_channel(records, a, b)
            channels[c.id] = c
        elif op == OP_MESSAGE:
            if b - a < 22:
                raise _BadRecordError('message record shorter than its header')
            cid, _, log, _ = _MSG_HEAD.unpack_from(records, a)
            ch = channels.get(cid)
            if ch is None:
                raise _BadRecordError(f'message on unknown channel {cid}')
            if decode:
                schema = schemas.get(ch.schema_id)
                data = bytes(records[a + 22:b])
                why = decoder.check(schema.name if schema else '', schema.data if schema else b'', data)
                if why:
                    raise _BadRecordError(f'{ch.topic}: {why}')
                if why is None and schema is not None and schema.name.endswith('SampleBlock'):
                    sensor, first, cnt = _sample_block_index(data)
                    found.append((sensor, log, first, cnt))
            count[ch.topic] = count.get(ch.topic, 0) + 1
            n += 1
    for topic, k in count.items():
        res.messages[topic] = res.messages.get(topic, 0) + k
    for sensor, log, first, cnt in found:
        blocks.setdefault(sensor, []).append((log, first, cnt))
    return n


def _message_index(mm: Any, pos: int, size: int) -> dict[int, Any] | None:
    """``{channel id: (n, 2) array of (log time, offset)}`` of the MessageIndex records at ``pos``."""
    import numpy as np

    out: dict[int, Any] = {}
    while pos + 15 <= size and mm[pos] == OP_MESSAGE_INDEX:
        (length,) = _U64.unpack_from(mm, pos + 1)
        end = pos + 9 + length
        if end > size or length < 6:
            return None
        cid, nbytes = struct.unpack_from('<HI', mm, pos + 9)
        if 6 + nbytes > length or nbytes % 16:
            return None
        out[cid] = np.frombuffer(mm, dtype='<u8', count=nbytes // 8, offset=pos + 15).reshape(-1, 2).copy()
        pos = end
    return out or None


def _at(buf: Any, dtype: str) -> Any:
    """A view of ``buf`` whose element ``x`` is the ``dtype`` value at byte offset ``x``
    (stride 1 byte, unaligned): gathering fields at arbitrary offsets is one indexing op."""
    import numpy as np

    dt = np.dtype(dtype)
    n = len(buf) - dt.itemsize + 1
    return np.ndarray((max(n, 0),), dtype=dt, buffer=buf, strides=(1,)) if n > 0 else np.zeros(0, dt)


def _words(ranges: Sequence[tuple[int, int]]) -> list[tuple[str, Any]]:
    """``(dtype, relative offsets)`` covering every byte of ``ranges`` with few wide reads
    (8-byte words, the last one overlapping; 4/2/1-byte reads for short ranges)."""
    import numpy as np

    out: dict[str, list[int]] = {}
    for a, b in ranges:
        n = b - a
        for width, dt in ((8, '<u8'), (4, '<u4'), (2, '<u2'), (1, 'u1')):
            if n >= width:
                offs = list(range(a, b - width + 1, width))
                if offs[-1] != b - width:
                    offs.append(b - width)
                out.setdefault(dt, []).extend(offs)
                break
    return [(dt, np.asarray(v, dtype=np.int64)) for dt, v in out.items()]


def _fast_batch(items: Sequence[tuple[Any, dict[int, Any] | None]], schemas: dict[int, _SchemaRec],
                channels: dict[int, _ChannelRec], *, res: FileVerification, decoder: _Decoder,
                blocks: dict[str, list[Any]], decode: bool, checked: bool,
                layouts: set[tuple[int, int]]) -> list[int] | None:
    """Vectorised check of chunks (their records, their message index); None: walk them one by one.

    The indexes only say where to look: every message record they name is checked in the
    chunk itself (opcode, length, channel, log time); the records must tile each chunk
    exactly (gaps hold schema/channel records, walked one by one; no record crosses a chunk
    boundary); SampleBlocks are checked in numpy per layout (strings and sample count equal
    to a fully parsed representative; stamp, rate and every sample checked in each message).
    Other types are decoded once per (channel, size) when every chunk is CRC-checked (their
    bytes are the writer's), each one otherwise. Returns the messages of each chunk.
    """
    import numpy as np

    if any(index is None for _, index in items):
        return None
    parts = [r for r, _ in items]         # bytes, or views of the map (uncompressed chunks)
    bounds = np.cumsum([0] + [len(p) for p in parts])
    records = bytes(parts[0]) if len(parts) == 1 else b''.join(parts)   # one copy
    u8 = np.frombuffer(records, dtype=np.uint8)
    size = len(u8)
    cid_l, log_l, off_l = [], [], []
    for k, (_, index) in enumerate(items):
        for cid, pairs in index.items():
            cid_l.append(np.full(len(pairs), cid, dtype=np.int64))
            log_l.append(pairs[:, 0])
            off_l.append(pairs[:, 1].astype(np.int64) + int(bounds[k]))
    cids, logs, offs = np.concatenate(cid_l), np.concatenate(log_l), np.concatenate(off_l)
    order = np.argsort(offs, kind='stable')
    offs, cids, logs = offs[order], cids[order], logs[order]
    if not len(offs) or offs[0] < 0 or offs[-1] + 31 > size or np.any(u8[offs] != OP_MESSAGE):
        return None
    u64 = _at(records, '<u8')
    lens = u64[offs + 1].astype(np.int64)
    ends = offs + 9 + lens
    if ends[-1] > size or np.any(lens < 22):
        return None
    chunk_of = np.searchsorted(bounds, offs, side='right') - 1
    if np.any(np.searchsorted(bounds, ends - 1, side='right') - 1 != chunk_of):
        return None   # a record would cross a chunk boundary
    if np.any(_at(records, '<u2')[offs + 9] != cids) or np.any(u64[offs + 15] != logs):
        return None
    starts = np.concatenate(([0], ends))
    stops = np.concatenate((offs, [size]))
    gap = starts != stops
    walked = []
    for a, b in zip(starts[gap].tolist(), stops[gap].tolist(), strict=True):
        if b < a:
            return None
        view = records[a:b]
        for op, x, y in _records(view, base=a):
            walked.append(a + x - 9)
            if op == OP_MESSAGE:
                return None
            if op == OP_SCHEMA:
                sc = _parse_schema(view, x, y)
                schemas[sc.id] = sc
            elif op == OP_CHANNEL:
                ch = _parse_channel(view, x, y)
                channels[ch.id] = ch
    inner = bounds[1:-1]
    if len(inner):   # chunk boundaries must fall on record starts
        at = np.minimum(np.searchsorted(offs, inner), len(offs) - 1)
        off_record = offs[at] != inner
        if off_record.any() and not set(inner[off_record].tolist()) <= set(walked):
            return None
    inf_cache: dict[int, Any] = {}
    count: dict[str, int] = {}
    found: list[tuple[str, Any]] = []
    for cid in sorted({c for _, index in items for c in index}):
        ch = channels.get(cid)
        if ch is None:
            raise _BadRecordError(f'message on unknown channel {cid}')
        sel = cids == cid
        count[ch.topic] = count.get(ch.topic, 0) + int(np.count_nonzero(sel))
        if not decode:
            continue
        schema = schemas.get(ch.schema_id)
        name = schema.name if schema else ''
        d0, d1 = offs[sel] + 31, ends[sel]
        if name.endswith('SampleBlock'):
            _fast_sample_blocks(records, u8, d0, d1, logs[sel], topic=ch.topic, found=found,
                                inf_cache=inf_cache)
            continue
        if checked:   # CRC-checked bytes are the writer's: one message per (channel, size) decoded
            sizes, first = np.unique(d1 - d0, return_index=True)
            todo = [int(i) for n, i in zip(sizes.tolist(), first.tolist(), strict=True)
                    if (cid, n) not in layouts]
            d0, d1 = d0[todo], d1[todo]
        for a, b in zip(d0.tolist(), d1.tolist(), strict=True):
            if checked and (cid, b - a) in layouts:
                continue
            why = decoder.check(name, schema.data if schema else b'', records[a:b])
            if why:
                raise _BadRecordError(f'{ch.topic}: {why}')
            if checked:
                layouts.add((cid, b - a))
    for topic, k in count.items():
        res.messages[topic] = res.messages.get(topic, 0) + k
    for sensor, arr in found:
        blocks.setdefault(sensor, []).append(arr)
    return np.bincount(chunk_of, minlength=len(items)).tolist()


def _fast_sample_blocks(records: Any, u8: Any, d0: Any, d1: Any, logs: Any, *, topic: str,
                        found: list[tuple[str, Any]], inf_cache: dict[int, Any]) -> None:
    """SampleBlock invariants of many messages at once (see :func:`_fast_batch`)."""
    import numpy as np

    views = {dt: _at(records, dt) for dt in ('<u8', '<u4', '<u2', 'u1', '<f8')}

    def field(starts: Any, width: int, dtype: str) -> Any:
        return views[dtype][starts]

    isinf_by_residue = inf_cache     # byte residue -> float64 indexes of the batch that are inf
    lengths = d1 - d0
    same_length = len(lengths) and np.all(lengths == lengths[0])
    distinct = [int(lengths[0])] if same_length else np.unique(lengths).tolist()
    for length in distinct:
        todo = np.nonzero(lengths == length)[0]
        while len(todo):
            r0 = int(todo[0])
            data0 = bytes(records[int(d0[r0]):int(d1[r0])])
            why = _check_sample_block(data0)
            if why:
                raise _BadRecordError(f'{topic}: {why}')
            layout = _sample_block_layout(data0)
            starts = d0[todo]
            same = np.ones(len(todo), dtype=bool)
            for dt, rel in layout['words']:     # structure bytes equal to the representative's
                cols = views[dt][starts[:, None] + rel]
                same &= np.all(cols == cols[0], axis=1)
            group, todo = todo[same], todo[~same]
            g0 = d0[group]
            if np.any(field(g0 + 8, 4, '<u4') >= 1_000_000_000):
                raise _BadRecordError(f'{topic}: SampleBlock: header stamp nanoseconds >= 1e9')
            rate = field(g0 + layout['rate'], 8, '<f8')
            if not np.all(np.isfinite(rate) & (rate > 0)):
                raise _BadRecordError(f'{topic}: SampleBlock: sample_rate not finite and > 0')
            first = field(g0 + layout['rate'] + 8, 8, '<u8').astype(np.int64)
            n = layout['count']
            if n:
                s0 = g0 + layout['samples']
                res8 = s0 % 8
                residues = [int(res8[0])] if np.all(res8 == res8[0]) else np.unique(res8).tolist()
                for r in residues:
                    if r not in isinf_by_residue:   # the whole batch read as float64 from byte r
                        k = (len(u8) - r) // 8
                        flags = np.isinf(np.frombuffer(records, dtype='<f8', count=k, offset=r))
                        isinf_by_residue[r] = np.flatnonzero(flags)
                    hits = isinf_by_residue[r]
                    if not len(hits):
                        continue
                    k0 = np.sort((s0[res8 == r] - r) // 8)
                    j = np.searchsorted(k0, hits, side='right') - 1   # the block each inf could be in
                    if np.any((j >= 0) & (hits < k0[np.maximum(j, 0)] + n)):
                        raise _BadRecordError(f'{topic}: SampleBlock: infinite sample')
            arr = np.stack([logs[group].astype(np.int64), first, np.full(len(group), n, dtype=np.int64)],
                           axis=1)
            found.append((layout['sensor'], arr))


def _sample_block_layout(data: bytes) -> dict[str, Any]:
    """Byte positions of a (checked) SampleBlock: structure columns, rate, samples, count, sensor."""
    import numpy as np

    sensor, _, count = _sample_block_index(data)
    pos = 8
    for _ in range(4):
        pos = _cdr_str(data, pos)
    rate_rel = (pos + 7) & ~7
    rate = rate_rel + 4
    samples_rel = (rate_rel + 16 + 4 + 7) & ~7 if count else rate_rel + 20
    samples = samples_rel + 4
    ranges = [(0, 4), (12, rate), (rate + 16, samples)]
    cols = np.concatenate([np.arange(a, b) for a, b in ranges])
    return {'struct': cols, 'words': _words([(a, b) for a, b in ranges if b > a]), 'rate': rate,
            'samples': samples, 'count': count, 'sensor': sensor}


def _check_blocks(blocks: dict[str, list[Any]], res: FileVerification) -> None:
    """Index continuity per sensor: gaps and restarts are notes (a recording may hold them)."""
    import numpy as np

    for sensor in sorted(blocks):
        seq = np.concatenate([np.asarray(x, dtype=np.int64).reshape(-1, 3) for x in blocks[sensor]])
        seq = seq[np.lexsort((seq[:, 1], seq[:, 0]))]
        nxt = seq[:-1, 1] + seq[:-1, 2]
        f1 = seq[1:, 1]
        bad = f1 != nxt
        gaps = int(np.count_nonzero(bad & (f1 > nxt)))
        restarts = int(np.count_nonzero(bad & (f1 < nxt) & ((f1 == 0) | (f1 < seq[:-1, 1]))))
        overlaps = int(np.count_nonzero(bad)) - gaps - restarts
        if gaps or restarts or overlaps:
            res.notes.append(f'sensor {sensor}: index continuity: {gaps} gap(s), {restarts} restart(s), '
                             f'{overlaps} overlap(s) in {len(seq)} blocks')


def verify_sqlite_file(path: Path, *, decode: bool = True) -> FileVerification:
    """SQLite3 storage: integrity check, then every message decoded against its type."""
    res = FileVerification(file=str(path), size=path.stat().st_size)
    problem = _sqlite_problem(path)
    if problem:
        res.spans.append(DamagedSpan(str(path), 0, res.size, problem))
        return res
    decoder = _Decoder()
    try:
        con = sqlite3.connect(f'file:{path}?mode=ro&immutable=1', uri=True)
        try:
            topics = {tid: (name, typ) for tid, name, typ in
                      con.execute('SELECT id, name, type FROM topics')}
            query = 'SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp'
            for tid, ts, data in con.execute(query):
                name, typ = topics.get(tid, ('?', ''))
                why = decoder.check(typ, b'', bytes(data)) if decode else None
                if why:
                    res.spans.append(DamagedSpan(str(path), 0, res.size, f'{name}: {why}', ts, ts, 1))
                    continue
                res.messages[name] = res.messages.get(name, 0) + 1
                res.start_ns = ts if res.start_ns is None else min(res.start_ns, ts)
                res.end_ns = ts if res.end_ns is None else max(res.end_ns, ts)
        finally:
            con.close()
    except sqlite3.Error as exc:
        res.spans.append(DamagedSpan(str(path), 0, res.size, f'SQLite: {str(exc).splitlines()[0]}'))
    return res


def verify_bag(bag: str | Path, *, decode: bool = True, jobs: int = 1) -> BagVerification:
    """Verify a bag directory (or a single ``.mcap``/``.db3`` file); ``jobs`` processes for a big
    MCAP file (see :func:`verify_mcap_file`).

    Raises
    ------
    BagError
        ``bag`` does not exist or holds no storage file.
    """
    import yaml

    bag = Path(bag)
    out = BagVerification(bag=str(bag))
    if not bag.exists():
        raise BagError(f'{bag}: bag not found')
    meta: dict[str, Any] = {}
    if bag.is_dir():
        files = sorted(p for p in bag.iterdir() if p.suffix in ('.mcap', '.db3'))
        mpath = bag / 'metadata.yaml'
        if not mpath.is_file():
            out.spans.append(DamagedSpan(str(mpath), 0, 0, 'metadata.yaml missing'))
        else:
            try:
                meta = (yaml.safe_load(mpath.read_text()) or {}).get('rosbag2_bagfile_information') or {}
                if not isinstance(meta, dict):
                    raise ValueError('not a mapping')
            except (yaml.YAMLError, ValueError, AttributeError, OSError) as exc:
                out.spans.append(DamagedSpan(str(mpath), 0, mpath.stat().st_size,
                                             f'metadata.yaml unreadable ({type(exc).__name__})'))
                meta = {}
    else:
        files = [bag]
    if not files:
        raise BagError(f'{bag}: no .mcap or .db3 file in the bag')
    for f in files:
        if f.suffix == '.db3':
            fv = verify_sqlite_file(f, decode=decode)
        else:
            fv = verify_mcap_file(f, decode=decode, jobs=jobs)
        out.files.append(fv)
        out.spans.extend(fv.spans)
    starts = [f.start_ns for f in out.files if f.start_ns is not None]
    out.origin_ns = min(starts) if starts else None
    if meta:
        _check_metadata(bag, meta, files, out)
    return out


def _check_metadata(bag: Path, meta: dict[str, Any], files: Sequence[Path], out: BagVerification) -> None:
    mpath = str(bag / 'metadata.yaml')
    listed = [Path(p).name for p in meta.get('relative_file_paths') or []]
    for name in listed:
        if not (bag / name).is_file():
            out.spans.append(DamagedSpan(mpath, 0, 0, f'metadata.yaml lists {name}, which is missing'))
    for f in files:
        if listed and f.name not in listed:
            out.notes.append(f'{f.name} is not listed in metadata.yaml')
    counted: dict[str, int] = {}
    for fv in out.files:
        for topic, n in fv.messages.items():
            counted[topic] = counted.get(topic, 0) + n
    if out.spans:
        return   # counts cannot match when data is damaged; the damage is the finding
    for entry in meta.get('topics_with_message_count') or []:
        tm = (entry or {}).get('topic_metadata') or {}
        name, n = tm.get('name'), entry.get('message_count')
        if name is not None and isinstance(n, int) and n != counted.get(name, 0):
            out.spans.append(DamagedSpan(mpath, 0, 0, f'metadata.yaml says {n} messages on {name}, '
                                         f'the files hold {counted.get(name, 0)}'))
    total = meta.get('message_count')
    if isinstance(total, int) and total != sum(counted.values()):
        out.spans.append(DamagedSpan(mpath, 0, 0, f'metadata.yaml says {total} messages, '
                                     f'the files hold {sum(counted.values())}'))


def _verify_one(bag: str, decode: bool, jobs: int = 1) -> BagVerification | str:
    try:
        return verify_bag(bag, decode=decode, jobs=jobs)
    except BagError as exc:
        return str(exc)
    except Exception as exc:  # one unreadable bag must not hide the others' results
        return f'{bag}: cannot verify ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ""})'


def _is_bag(path: Path) -> bool:
    return path.is_file() or (path / 'metadata.yaml').is_file() or \
        any(path.glob('*.mcap')) or any(path.glob('*.db3'))


def _expand(paths: Sequence[Path]) -> list[Path]:
    """A bag is itself; a directory that is not a bag stands for the bags in it (``srm verify bags/``)."""
    out: list[Path] = []
    for p in paths:
        if p.is_dir() and not _is_bag(p):
            inner = sorted(d for d in p.iterdir() if d.is_dir() and _is_bag(d))
            out += inner or [p]
        else:
            out.append(p)
    return out


def _cpu_idle_ticks() -> tuple[int, int]:
    """(idle + iowait, total) jiffies of all CPUs from ``/proc/stat``."""
    with open('/proc/stat') as f:
        fields = [int(x) for x in f.readline().split()[1:]]
    return fields[3] + fields[4], sum(fields[:8])


def _idle_cores(sample: float = 0.1) -> int:
    """Cores idle right now (``/proc/stat`` over ``sample`` s; else the 1-minute load
    average): the parts of one big file run on those."""
    cores = os.cpu_count() or 1
    with contextlib.suppress(OSError, ValueError, IndexError):
        idle0, total0 = _cpu_idle_ticks()
        time.sleep(sample)
        idle1, total1 = _cpu_idle_ticks()
        if total1 > total0:
            return max(1, min(cores, round(cores * (idle1 - idle0) / (total1 - total0))))
    with contextlib.suppress(OSError, AttributeError):
        return max(1, min(cores, round(cores - os.getloadavg()[0])))
    return cores


def verify_main(argv: Sequence[str] | None = None) -> int:
    """``srm verify BAG... [--json] [-j N]``: exit 0 only when every bag is intact.

    Exit status: 0 every bag intact, 1 at least one bag damaged, 2 a bag cannot be verified
    (not found, not a bag).
    """
    parser = argparse.ArgumentParser(
        prog='srm verify', description='Check every chunk, CRC, record and message of bags; '
        'print OK or each damaged range (record-time span, byte offsets).')
    parser.add_argument('bags', nargs='+', type=Path, metavar='BAG',
                        help='bag directories or .mcap/.db3 files')
    parser.add_argument('--json', action='store_true', help='one JSON object keyed by bag')
    parser.add_argument('-j', '--jobs', type=int, default=0,
                        help='parallel processes (default: all cores for several bags, the cores idle at '
                        'the start for the parts of one big file)')
    parser.add_argument('--no-decode', action='store_true', help='skip the per-message CDR checks (faster)')
    parser.add_argument('-q', '--quiet', action='store_true', help='no progress bar')
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    if args.jobs < 0:
        parser.exit(2, f'srm verify: --jobs must be >= 0, got {args.jobs}\n')
    names = [str(b) for b in _expand(args.bags)]
    jobs = max(1, min(args.jobs or os.cpu_count() or 1, len(names)))
    bar = None
    if not args.quiet and sys.stderr.isatty() and len(names) > 1:
        from tqdm import tqdm

        bar = tqdm(total=len(names), desc='verify', unit='bag', file=sys.stderr, leave=False)
    results: dict[str, BagVerification | str] = {}
    if jobs == 1:
        for name in names:
            results[name] = _verify_one(name, not args.no_decode, args.jobs)   # 0: idle cores
            if bar is not None:
                bar.update(1)
    else:
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = {pool.submit(_verify_one, n, not args.no_decode): n for n in names}
            for fut in as_completed(futures):
                results[futures[fut]] = fut.result()
                if bar is not None:
                    bar.update(1)
    if bar is not None:
        bar.close()
    status = 0
    data: dict[str, Any] = {}
    for name in names:
        r = results[name]
        if isinstance(r, str):
            status = max(status, 2)
            data[name] = {'bag': name, 'ok': False, 'error': r}
            if not args.json:
                print(f'srm verify: {r}', file=sys.stderr)
            continue
        if not r.ok:
            status = max(status, 1)
        data[name] = r.as_dict()
        if not args.json:
            print(r.text())
    if args.json:
        print(json.dumps(data, indent=1))
    return status


# --------------------------------------------------------------------------- recovery

@dataclass(slots=True)
class FileSalvage:
    """What :func:`salvage_file` kept from one MCAP file and what it lost."""

    file: str
    kept: dict[str, int] = field(default_factory=dict)          # topic -> messages kept
    lost: dict[str, int] = field(default_factory=dict)          # topic -> messages known lost
    spans: list[DamagedSpan] = field(default_factory=list)
    kept_span: tuple[int, int] | None = None                    # log-time range kept
    dropped_bytes: int = 0
    backup: str | None = None


def _partial_records(mm: Any, pos: int, size: int) -> bytes | memoryview:
    """The decompressed records that precede a cut inside the chunk at ``pos`` (no CRC possible)."""
    (clen,) = _U32.unpack_from(mm, pos + 9 + 28)
    comp = bytes(mm[pos + 41:pos + 41 + clen])
    data_off = pos + 49 + clen
    avail = mm[data_off:size]
    if comp == b'':
        return avail
    if comp == b'zstd':
        import zstandard

        out = bytearray()
        dobj = zstandard.ZstdDecompressor().decompressobj()
        step = 1 << 16
        for k in range(0, len(avail), step):       # feed in pieces: keep what decodes before the cut
            try:
                out += dobj.decompress(bytes(avail[k:k + step]))
            except zstandard.ZstdError:
                break
        return bytes(out)
    return b''


def _salvage_records(records: Any, complete: bool) -> tuple[list[tuple[int, Any, Any]], bool]:
    """``(op, a, b)`` of the whole records in ``records``; a cut record at the end is left out."""
    out = []
    try:
        for rec in _records(records):
            out.append(rec)
    except _BadRecordError as exc:
        if complete or not exc.truncated:
            return out, False
    except struct.error:
        return out, False
    return out, True


def salvage_file(path: Path, rosbag2_metadata: dict[str, Any], *, backup: bool = True,
                 check: FileVerification | None = None) -> FileSalvage:
    """Rewrite one damaged MCAP file with every intact message; swap it in atomically.

    Intact: messages of chunks whose CRC32 matches (or that carry none and parse), and the
    whole messages before a cut inside the last, truncated chunk (uncompressed or zstd).
    A chunk whose CRC fails, or a duplicated copy of a chunk, is dropped. Schemas and
    channels come from every intact chunk, the top-level records and an intact summary.
    The new file is written next to the old one (``.recovering``), fsynced, and renamed over
    it; the original stays as ``NAME.mcap.orig`` unless ``backup`` is False.

    Raises
    ------
    RecorderError
        The backup file exists already, or the new file cannot be written.
    """
    from srm_stand.errors import RecorderError
    from srm_stand.recorder import _dump_yaml, _Sink

    report = FileSalvage(file=str(path))
    orig = path.with_name(path.name + '.orig')
    if backup and orig.exists():
        raise RecorderError(f'{orig}: a backup from an earlier recovery exists; move it away '
                            f'(or use --no-backup) before recovering {path.name} again')
    check = check if check is not None else verify_mcap_file(path, decode=False)
    report.spans = list(check.spans)
    schemas: dict[int, _SchemaRec] = {}
    channels: dict[int, _ChannelRec] = {}
    seen: set[tuple[int, int, int, int]] = set()
    tmp = path.with_name(path.name + '.recovering')
    tmp.unlink(missing_ok=True)
    sink = _Sink(tmp, lock=False)
    try:
        with _Mapped(path) as mm:
            size = len(mm)
            out = _RawMcap(sink, schemas, channels, report)
            _summary_records(mm, size, schemas, channels)
            pos = 8                          # top-level schemas/channels: walk until the first anomaly
            loose: list[tuple[int, int, int, int, bytes]] = []   # top-level messages (unchunked files)
            while pos + 9 <= size:
                op, length = _REC_HEAD.unpack_from(mm, pos)
                end = pos + 9 + length
                if end > size or not OP_HEADER <= op <= OP_DATA_END or op in (OP_DATA_END, OP_FOOTER):
                    break
                if op in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE):
                    found, whole = _salvage_records(mm[pos:end], complete=True)
                    if whole:
                        _take(mm[pos:end], found, schemas, channels, loose)
                pos = end
            out.start()
            out.messages(loose)
            # Every chunk, wherever it is: a candidate header that parses and whose records match
            # its CRC is intact and copied as it is (with its message index, when that checks out
            # against the chunk); an accepted chunk is skipped whole, so only the bytes between
            # chunks (indexes, damage) are searched.
            pos, cut_at = 8, None
            trusted = check.trusted_chunks
            while pos < size:
                m = _CHUNK_PATTERN.search(mm, pos)
                if m is None:
                    break
                cand = m.start()
                if cand in trusted:              # verified above (CRC, records, index): copied as it is
                    head = _chunk_head(mm, cand, size)
                    key = head.key
                    if key not in seen and out.copy_chunk(mm, head, None, size):
                        seen.add(key)
                        cut_at = None
                        pos = head.end
                        continue
                try:
                    head = _chunk_head(mm, cand, size)
                    recs, checked = _load_chunk(mm, head)
                except _BadRecordError as exc:
                    if exc.truncated and head_ok(mm, cand, size):
                        cut_at = cand            # a chunk cut by the end of the file (if nothing follows)
                    pos = cand + 1
                    continue
                except struct.error:
                    pos = cand + 1
                    continue
                key = head.key
                if checked and key in seen:      # a duplicated copy of a chunk is kept once
                    pos = head.end
                    continue
                if not out.copy_chunk(mm, head, recs, size):
                    found, whole = _salvage_records(recs, complete=True)
                    if not whole:
                        pos = cand + 1
                        continue
                    batch: list[tuple[int, int, int, int, bytes]] = []
                    _take(recs, found, schemas, channels, batch)
                    out.messages(batch, compression=head.compression)
                seen.add(key)
                cut_at = None
                pos = head.end
            if cut_at is not None:               # the cut: keep the whole messages that precede it
                recs = _partial_records(mm, cut_at, size)
                found, _ = _salvage_records(recs, complete=False)
                batch = []
                _take(recs, found, schemas, channels, batch)
                out.messages(batch, compression=_compression_of(mm, cut_at) or '')
        report.dropped_bytes = sum(max(0, sp.end_offset - sp.offset) for sp in check.spans)
        if report.kept_span is not None:   # a cut: what was lost starts after the last message kept
            import dataclasses

            report.spans = [dataclasses.replace(sp, start_ns=max(sp.start_ns or 0, report.kept_span[1]))
                            if sp.end_ns is None and sp.lost_messages != 0 else sp for sp in report.spans]
        out.finish({'serialized_metadata': _dump_yaml(rosbag2_metadata).strip()})
        sink.fsync()
    except OSError as exc:
        sink.close()
        tmp.unlink(missing_ok=True)
        raise RecorderError(f'{tmp}: cannot write the recovered file ({exc.strerror})') from None
    except BaseException:
        sink.close()
        tmp.unlink(missing_ok=True)
        raise
    sink.close()
    if backup:
        os.link(path, orig)            # the original bytes stay, under a new name (no copy)
        report.backup = str(orig)
    os.replace(tmp, path)              # atomic: readers see the old or the new file, never half
    with contextlib.suppress(OSError):
        fd = os.open(path.parent, os.O_RDONLY)
        os.fsync(fd)
        os.close(fd)
    return report


def _str(text: str) -> bytes:
    raw = text.encode()
    return _U32.pack(len(raw)) + raw


def _map(entries: dict[Any, Any], fmt_key: str, fmt_value: str) -> bytes:
    body = b''.join((struct.pack(f'<{fmt_key}', k) if fmt_key != 's' else _str(k)) +
                    (struct.pack(f'<{fmt_value}', v) if fmt_value != 's' else _str(v))
                    for k, v in entries.items())
    return _U32.pack(len(body)) + body


def _record(op: int, content: bytes) -> bytes:
    return _REC_HEAD.pack(op, len(content)) + content


class _RawMcap:
    """A minimal MCAP writer for recovery: intact chunks are copied byte for byte (with their
    message index), salvaged messages go into new CRC-checked chunks; summary (schemas,
    channels, statistics, chunk indexes, metadata index), data-section and summary CRCs."""

    def __init__(self, sink: Any, schemas: dict[int, _SchemaRec], channels: dict[int, _ChannelRec],
                 report: FileSalvage) -> None:
        self.sink, self.schemas, self.channels, self.report = sink, schemas, channels, report
        self.crc = 0
        self.written_schemas: set[int] = set()
        self.written_channels: set[int] = set()
        self.chunk_indexes: list[bytes] = []
        self.counts: dict[int, int] = {}
        self.start_ns: int | None = None
        self.end_ns: int | None = None

    def _write(self, data: bytes | memoryview) -> None:
        self.sink.write(data)
        self.crc = zlib.crc32(data, self.crc)

    def start(self) -> None:
        self._write(MAGIC + _record(OP_HEADER, _str('ros2') + _str('srm_stand.integrity (recovered)')))
        for cid in sorted(self.channels):
            self._ensure_channel(cid)

    def _schema_rec(self, sc: _SchemaRec) -> bytes:
        return _record(OP_SCHEMA, _U16.pack(sc.id) + _str(sc.name) + _str(sc.encoding) +
                       _U32.pack(len(sc.data)) + sc.data)

    def _channel_rec(self, ch: _ChannelRec) -> bytes:
        return _record(OP_CHANNEL, struct.pack('<HH', ch.id, ch.schema_id) + _str(ch.topic) +
                       _str(ch.encoding) + _map(ch.metadata, 's', 's'))

    def _ensure_channel(self, cid: int) -> bool:
        ch = self.channels.get(cid)
        if ch is None:
            return False
        if cid not in self.written_channels:
            sc = self.schemas.get(ch.schema_id)
            if sc is not None and sc.id not in self.written_schemas:
                self._write(self._schema_rec(sc))
                self.written_schemas.add(sc.id)
            self._write(self._channel_rec(ch))
            self.written_channels.add(cid)
        return True

    def _account(self, start: int, end: int, counts: dict[int, int]) -> None:
        self.start_ns = start if self.start_ns is None else min(self.start_ns, start)
        self.end_ns = end if self.end_ns is None else max(self.end_ns, end)
        for cid, n in counts.items():
            self.counts[cid] = self.counts.get(cid, 0) + n
            topic = self.channels[cid].topic
            self.report.kept[topic] = self.report.kept.get(topic, 0) + n
        span = self.report.kept_span
        self.report.kept_span = (start, end) if span is None else (min(span[0], start), max(span[1], end))

    def _chunk_index(self, times: tuple[int, int], offset: int, length: int, *, mi_offsets: dict[int, int],
                     mi_length: int, compression: str, sizes: tuple[int, int]) -> None:
        self.chunk_indexes.append(_record(
            OP_CHUNK_INDEX, struct.pack('<QQQQ', times[0], times[1], offset, length) +
            _map(mi_offsets, 'H', 'Q') + _U64.pack(mi_length) + _str(compression) +
            struct.pack('<QQ', *sizes)))

    def copy_chunk(self, mm: Any, head: _ChunkHead, recs: Any, size: int) -> bool:
        """Copy an intact chunk and its message index verbatim; False if they do not check out.

        ``recs`` None: a chunk verification already trusts (CRC, records and index checked);
        copied when every channel of its index (and its schema) is known already.
        """
        index = _message_index(mm, head.end, size)
        if index is None:
            return False
        for cid in index:
            if cid not in self.channels:
                return False
        if recs is None:
            if any(self.channels[cid].schema_id not in self.schemas for cid in index
                   if self.channels[cid].schema_id):
                return False
        else:
            scratch = FileVerification(file='')
            try:
                counts = _fast_batch([(recs, index)], self.schemas, self.channels, res=scratch,
                                     decoder=_Decoder(), blocks={}, decode=False, checked=True, layouts=set())
            except (_BadRecordError, struct.error):
                return False
            if counts is None:
                return False
        for cid in index:            # channels whose only record sits inside this chunk count as written
            self.written_channels.add(cid)
            self.written_schemas.add(self.channels[cid].schema_id)
        idx_end = head.end
        mi_offsets: dict[int, int] = {}
        offset = self.sink.tell()
        while idx_end + 9 <= size and mm[idx_end] == OP_MESSAGE_INDEX:
            (cid,) = _U16.unpack_from(mm, idx_end + 9)
            mi_offsets[cid] = offset + (idx_end - head.offset)
            idx_end += 9 + _U64.unpack_from(mm, idx_end + 1)[0]
        view = memoryview(mm)
        try:
            self._write(view[head.offset:idx_end])
        finally:
            view.release()
        self._chunk_index((head.start_ns, head.end_ns), offset, head.end - head.offset, mi_offsets=mi_offsets,
                          mi_length=idx_end - head.end, compression=head.compression,
                          sizes=(head.data_len, head.usize))
        self._account(head.start_ns, head.end_ns, {cid: len(v) for cid, v in index.items()})
        return True

    def messages(self, msgs: Sequence[tuple[int, int, int, int, bytes]], *, compression: str = '') -> None:
        """Salvaged messages into one new chunk (messages on an unknown channel are lost)."""
        keep = []
        for m in msgs:
            if self._ensure_channel(m[0]):
                keep.append(m)
            else:
                lost = self.report.lost
                lost['(channel record lost)'] = lost.get('(channel record lost)', 0) + 1
        if not keep:
            return
        keep.sort(key=lambda m: m[2])
        parts, index = [], {}
        pos = 0
        for cid, seq, log, pub, data in keep:
            rec = _record(OP_MESSAGE, _MSG_HEAD.pack(cid, seq, log, pub) + data)
            index.setdefault(cid, []).append((log, pos))
            parts.append(rec)
            pos += len(rec)
        raw = b''.join(parts)
        if compression == 'zstd':
            import zstandard

            data = zstandard.ZstdCompressor().compress(raw)
        else:
            compression, data = '', raw
        start, end = keep[0][2], keep[-1][2]
        chunk = _record(OP_CHUNK, struct.pack('<QQQI', start, end, len(raw), zlib.crc32(raw)) +
                        _str(compression) + _U64.pack(len(data)) + data)
        offset = self.sink.tell()
        self._write(chunk)
        mi_offsets = {}
        mi_start = self.sink.tell()
        for cid, entries in index.items():
            mi_offsets[cid] = self.sink.tell()
            body = b''.join(struct.pack('<QQ', log, off) for log, off in entries)
            self._write(_record(OP_MESSAGE_INDEX, _U16.pack(cid) + _U32.pack(len(body)) + body))
        self._chunk_index((start, end), offset, len(chunk), mi_offsets=mi_offsets,
                          mi_length=self.sink.tell() - mi_start, compression=compression,
                          sizes=(len(data), len(raw)))
        counts: dict[int, int] = {}
        for m in keep:
            counts[m[0]] = counts.get(m[0], 0) + 1
        self._account(start, end, counts)

    def finish(self, rosbag2: dict[str, str]) -> None:
        """Metadata record, DataEnd, summary and footer."""
        meta_offset = self.sink.tell()
        meta = _record(OP_METADATA, _str('rosbag2') + _map(rosbag2, 's', 's'))
        self._write(meta)
        self.sink.write(_record(OP_DATA_END, _U32.pack(self.crc)))
        summary_start = self.sink.tell()
        parts = [self._schema_rec(sc) for _, sc in sorted(self.schemas.items())
                 if any(ch.schema_id == sc.id for ch in self.channels.values())]
        parts += [self._channel_rec(ch) for _, ch in sorted(self.channels.items())]
        total = sum(self.counts.values())
        parts.append(_record(OP_STATISTICS, struct.pack('<QHIIII', total, len(parts) - len(self.channels),
                                                         len(self.channels), 0, 1, len(self.chunk_indexes)) +
                             struct.pack('<QQ', self.start_ns or 0, self.end_ns or 0) +
                             _map(self.counts, 'H', 'Q')))
        parts += self.chunk_indexes
        parts.append(_record(OP_METADATA_INDEX, struct.pack('<QQ', meta_offset, len(meta)) + _str('rosbag2')))
        summary = b''.join(parts)
        footer_head = _REC_HEAD.pack(OP_FOOTER, 20) + struct.pack('<QQ', summary_start, 0)
        crc = zlib.crc32(footer_head, zlib.crc32(summary))
        self.sink.write(summary + footer_head + _U32.pack(crc) + MAGIC)


def _compression_of(mm: Any, pos: int) -> str | None:
    try:
        (clen,) = _U32.unpack_from(mm, pos + 9 + 28)
        comp = bytes(mm[pos + 41:pos + 41 + clen]).decode()
        return comp or 'none'
    except (struct.error, UnicodeDecodeError):
        return None


def _take(records: Any, found: Sequence[tuple[int, int, int]], schemas: dict[int, _SchemaRec],
          channels: dict[int, _ChannelRec], kept: Any) -> None:
    for op, a, b in found:
        try:
            if op == OP_SCHEMA:
                s = _parse_schema(records, a, b)
                schemas.setdefault(s.id, s)
            elif op == OP_CHANNEL:
                c = _parse_channel(records, a, b)
                channels.setdefault(c.id, c)
            elif op == OP_MESSAGE and b - a >= 22:
                cid, seq, log, pub = _MSG_HEAD.unpack_from(records, a)
                kept.append((cid, seq, log, pub, bytes(records[a + 22:b])))
        except (_BadRecordError, struct.error):
            continue


def _summary_records(mm: Any, size: int, schemas: dict[int, _SchemaRec],
                     channels: dict[int, _ChannelRec]) -> None:
    """Schemas and channels of the summary section: through the footer when it checks out,
    else from the records after the last DataEnd (bytes inserted or removed before it make
    the footer's offsets stale; each record still parses on its own)."""
    if check_summary(Path('.'), mm) is None:
        fpos = size - 8 - 29
        summary_start, _, _ = _FOOTER.unpack_from(mm, fpos + 9)
        if summary_start:
            found, _ = _salvage_records(mm[summary_start:fpos], complete=True)
            wanted = [f for f in found if f[0] in (OP_SCHEMA, OP_CHANNEL)]
            _take(mm[summary_start:fpos], wanted, schemas, channels, [])
        return
    last = mm.rfind(_DATA_END_BYTES)   # the last DataEnd record header (opcode 0x0f, length 4)
    if last < 0:
        return
    pos = last + 13
    while pos + 9 <= size:
        op, length = _REC_HEAD.unpack_from(mm, pos)
        end = pos + 9 + length
        if end > size or op not in _SUMMARY_OPS or op == OP_FOOTER:
            break
        if op in (OP_SCHEMA, OP_CHANNEL):
            _take(mm, [(op, pos + 9, end)], schemas, channels, [])
        pos = end


def damaged_chunks(reader: Any) -> list[DamagedSpan]:
    """Every chunk of every MCAP storage of an open rosbags reader that fails its checks
    (indexed offset, header, decompression, CRC32); messages are not decoded. A pre-check for
    readers that must not publish anything from a damaged bag (replay)."""
    out: list[DamagedSpan] = []
    for storage in getattr(getattr(reader, 'storage', None), 'storages', None) or []:
        if not hasattr(storage, 'chunks'):
            continue
        path = Path(storage.path)
        with _Mapped(path) as mm:
            size = len(mm)
            for info in storage.chunks:
                pos = info.chunk_start_offset
                try:
                    if pos + 9 > size or mm[pos] != OP_CHUNK:
                        raise _BadRecordError('no chunk at its indexed offset')
                    head = _chunk_head(mm, pos, size)
                    if head.start_ns != info.message_start_time or head.end_ns != info.message_end_time:
                        raise _BadRecordError('chunk header does not match the chunk index')
                    _load_chunk(mm, head)
                except (_BadRecordError, struct.error) as exc:
                    reason = exc.reason if isinstance(exc, _BadRecordError) else 'record unreadable'
                    out.append(DamagedSpan(str(path), pos, min(size, pos + info.chunk_length), reason,
                                           info.message_start_time, info.message_end_time,
                                           sum(info.channel_count.values())))
    return out


def recover_main(dirs: Sequence[str], *, backup: bool = True) -> int:
    """``srm record --recover DIR... [--no-backup]``: 0 when every bag was recovered."""
    from srm_stand.errors import RecorderError
    from srm_stand.recorder import recover_bag as recover

    status = 0
    for d in dirs:
        try:
            report = recover(d, backup=backup)
        except RecorderError as exc:
            print(f'srm record --recover: {exc}', file=sys.stderr)
            status = 1
            continue
        print(report.text())
    return status


def record_main(argv: Sequence[str] | None = None) -> int:
    """``srm record``: ``--recover DIR... [--no-backup]`` here (no ROS needed), else the recorder node."""
    args = list(sys.argv[1:] if argv is None else argv)
    own = args[:args.index('--ros-args')] if '--ros-args' in args else args
    if '--recover' not in own:
        from srm_stand.recorder_node import main

        return main(args)
    parser = argparse.ArgumentParser(
        prog='srm record --recover',
        description='Repair killed or damaged recordings: keep every intact message, rebuild summary, '
        'index and metadata.yaml; the original file is kept as NAME.mcap.orig.')
    parser.add_argument('--recover', action='store_true', required=True, help='recover the bags given')
    parser.add_argument('dirs', nargs='+', metavar='DIR', help='bag directories')
    parser.add_argument('--no-backup', action='store_true', help='do not keep NAME.mcap.orig')
    ns = parser.parse_args(own)
    return recover_main(ns.dirs, backup=not ns.no_backup)


