"""The srm-daq wire format, version 1: little-endian binary frames (see docs/daq-protocol.md).

Every frame is a 32-byte header followed by ``payload_size`` bytes::

    off size  field
    0   4     magic 'SRMD' (53 52 4D 44)
    4   1     version (1)
    5   1     kind: 1 HELLO, 2 DATA, 3 BYE, 4 KEEPALIVE, 5 ERROR
    6   2     header_size (32)
    8   4     payload_size, bytes (<= MAX_PAYLOAD)
    12  4     session_id (chosen by the sender; a new id = a DAQ restart)
    16  8     sequence (0 for the first frame of a session, +1 per frame)
    24  4     flags (0)
    28  4     CRC-32 (IEEE 802.3, as zlib.crc32) of header bytes 0-27 then the payload

HELLO carries the channel descriptors (name, quantity, SI unit, frame id, dtype, rate,
scale, offset) and what is fired; DATA carries one section per channel it holds (channel
index, sample count, first sample index, optional DAQ timestamp, raw samples); BYE carries
each channel's final sample index so the receiver can tell whether the tail arrived.

No pickles, no text parsing on the hot path: a DATA section is ``numpy.frombuffer`` of
the raw bytes. This module never imports rclpy.
"""

from __future__ import annotations

import math
import struct
import zlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from srm_stand.errors import DaqProtocolError

__all__ = [
    'DTYPES',
    'HEADER',
    'KIND_BYE',
    'KIND_DATA',
    'KIND_ERROR',
    'KIND_HELLO',
    'KIND_KEEPALIVE',
    'MAGIC',
    'MAX_CHANNELS',
    'MAX_PAYLOAD',
    'MAX_RATE',
    'NO_TIME',
    'VERSION',
    'Bye',
    'ChannelSpec',
    'Data',
    'ErrorFrame',
    'FrameDecoder',
    'Hello',
    'Keepalive',
    'Section',
    'channel_specs',
    'decode_datagram',
    'encode_bye',
    'encode_data',
    'encode_error',
    'encode_hello',
    'encode_keepalive',
    'read_frame',
]

MAGIC = b'SRMD'
VERSION = 1
HEADER = struct.Struct('<4sBBHIIQII')
HEADER_SIZE = HEADER.size  # 32
KIND_HELLO, KIND_DATA, KIND_BYE, KIND_KEEPALIVE, KIND_ERROR = 1, 2, 3, 4, 5
_KIND_NAMES = {1: 'HELLO', 2: 'DATA', 3: 'BYE', 4: 'KEEPALIVE', 5: 'ERROR'}

#: dtype code -> numpy dtype (little-endian)
DTYPES: dict[int, np.dtype] = {1: np.dtype('<i2'), 2: np.dtype('<i4'), 3: np.dtype('<f4'), 4: np.dtype('<f8')}
_DTYPE_CODES = {v: k for k, v in DTYPES.items()}
#: "no DAQ timestamp" in a DATA section
NO_TIME = -(1 << 63)
#: Largest accepted payload, bytes (16 MiB: 4 s of 16 channels x 200 kHz int16 fits).
MAX_PAYLOAD = 16 << 20
MAX_CHANNELS = 256
#: Highest accepted sample rate, Hz.
MAX_RATE = 10e6
MAX_STRING = 1 << 20  # definition_yaml may be long; names are limited separately
MAX_NAME = 255

_HELLO_FIXED = struct.Struct('<HHdq')  # n_channels, reserved, grain_temperature, t0_ns
_CHANNEL_FIXED = struct.Struct('<BBHddd')  # dtype, reserved, reserved, rate, scale, offset
_DATA_FIXED = struct.Struct('<HH')  # n_sections, reserved
_SECTION = struct.Struct('<HHIQq')  # channel, reserved, n_samples, first_index, daq_time_ns
_BYE_FIXED = struct.Struct('<HH')  # n_channels, reserved
_U32 = struct.Struct('<I')
_U64 = struct.Struct('<Q')


@dataclass(frozen=True, slots=True)
class ChannelSpec:
    """One channel of a stream (sent once, in HELLO).

    Attributes
    ----------
    name : str
        Sensor id, unique in the stream (``p_head``, ``thrust``, ``acc_x``).
    quantity : str
        ``pressure``, ``force``, ``acceleration``, ... (pressure goes to
        ``/stand/pressure/block``, force to ``/stand/thrust/block``).
    unit : str
        SI unit of ``raw * scale + offset`` (``Pa``, ``N``, ``m/s^2``).
    sample_rate : float
        Hz, ``0 < rate <= MAX_RATE``.
    dtype : str
        ``int16``, ``int32``, ``float32`` or ``float64`` on the wire.
    scale, offset : float
        SI value = raw * scale + offset.
    frame_id : str
        Sensor location (``head_end``).
    """

    name: str
    quantity: str
    unit: str
    sample_rate: float
    dtype: str = 'float64'
    scale: float = 1.0
    offset: float = 0.0
    frame_id: str = ''

    @property
    def np_dtype(self) -> np.dtype:
        """Wire dtype (little-endian)."""
        return np.dtype(self.dtype).newbyteorder('<')

    def check(self, where: str = 'channel') -> None:
        """Raise DaqProtocolError for a descriptor no DAQ can mean."""
        if not self.name or len(self.name.encode()) > MAX_NAME:
            raise DaqProtocolError(f'{where}: channel name must be 1 to {MAX_NAME} bytes, got {self.name!r}')
        for label, text in (('quantity', self.quantity), ('unit', self.unit), ('frame_id', self.frame_id)):
            if len(text.encode()) > MAX_NAME:
                raise DaqProtocolError(
                    f'{where}: channel {self.name!r}: {label} longer than {MAX_NAME} bytes'
                )
        if not self.quantity or not self.unit:
            raise DaqProtocolError(f'{where}: channel {self.name!r}: quantity and unit must not be empty')
        if not (math.isfinite(self.sample_rate) and 0 < self.sample_rate <= MAX_RATE):
            raise DaqProtocolError(
                f'{where}: channel {self.name!r}: absurd sample rate '
                f'{self.sample_rate!r} Hz (accepted 0 < rate <= {MAX_RATE:g})'
            )
        if not (math.isfinite(self.scale) and self.scale != 0 and math.isfinite(self.offset)):
            raise DaqProtocolError(
                f'{where}: channel {self.name!r}: scale {self.scale!r} / offset '
                f'{self.offset!r} must be finite (scale non-zero)'
            )
        try:
            code = _DTYPE_CODES[np.dtype(self.dtype).newbyteorder('<')]
        except (TypeError, KeyError):
            code = None
        if code is None:
            raise DaqProtocolError(
                f'{where}: channel {self.name!r}: dtype {self.dtype!r} is not one of '
                'int16, int32, float32, float64'
            )

    def to_si(self, raw: np.ndarray) -> np.ndarray:
        """float64 SI values of raw wire samples (vectorised)."""
        out = raw.astype(np.float64)
        if self.scale != 1.0:
            out *= self.scale
        if self.offset != 0.0:
            out += self.offset
        return out


@dataclass(frozen=True, slots=True)
class Hello:
    """Session start: channel descriptors and what is fired."""

    session_id: int
    sequence: int
    channels: tuple[ChannelSpec, ...]
    stream: str = ''
    motor: str = ''
    propellant: str = ''
    grain_temperature: float = float('nan')
    scenario: str = ''
    description: str = ''
    definition_yaml: str = ''
    t0_ns: int = NO_TIME


@dataclass(frozen=True, slots=True)
class Section:
    """Consecutive samples of one channel in a DATA frame (raw wire values)."""

    channel: int
    first_index: int
    raw: np.ndarray
    daq_time_ns: int = NO_TIME


@dataclass(frozen=True, slots=True)
class Data:
    """A DATA frame."""

    session_id: int
    sequence: int
    sections: tuple[Section, ...]


@dataclass(frozen=True, slots=True)
class Bye:
    """End of a session: each channel's index one past its last sample sent."""

    session_id: int
    sequence: int
    end_indices: tuple[int, ...] = ()


@dataclass(frozen=True, slots=True)
class Keepalive:
    """Nothing to send right now (keeps a quiet session from timing out)."""

    session_id: int
    sequence: int


@dataclass(frozen=True, slots=True)
class ErrorFrame:
    """A one-line refusal or error, receiver to sender (TCP only)."""

    session_id: int
    sequence: int
    message: str


Frame = Hello | Data | Bye | Keepalive | ErrorFrame


# ----------------------------------------------------------------------------- encoding


def _string(text: str) -> bytes:
    raw = text.encode('utf-8')
    return _U32.pack(len(raw)) + raw


def _frame(kind: int, session_id: int, sequence: int, payload: bytes | bytearray | memoryview) -> bytes:
    if len(payload) > MAX_PAYLOAD:
        raise DaqProtocolError(
            f'frame payload of {len(payload)} bytes exceeds {MAX_PAYLOAD} (send fewer samples per frame)'
        )
    head = HEADER.pack(
        MAGIC, VERSION, kind, HEADER_SIZE, len(payload), session_id & 0xFFFFFFFF, sequence, 0, 0
    )
    crc = zlib.crc32(payload, zlib.crc32(head[:28]))
    return head[:28] + _U32.pack(crc) + bytes(payload)


def encode_hello(hello: Hello) -> bytes:
    """Bytes of a HELLO frame (checks every descriptor)."""
    if not 1 <= len(hello.channels) <= MAX_CHANNELS:
        raise DaqProtocolError(f'HELLO: {len(hello.channels)} channels (1 to {MAX_CHANNELS} accepted)')
    names = [c.name for c in hello.channels]
    if len(set(names)) != len(names):
        raise DaqProtocolError(f'HELLO: channel names are not unique: {", ".join(names)}')
    parts = [_HELLO_FIXED.pack(len(hello.channels), 0, float(hello.grain_temperature), int(hello.t0_ns))]
    parts += [
        _string(s)
        for s in (
            hello.stream,
            hello.motor,
            hello.propellant,
            hello.scenario,
            hello.description,
            hello.definition_yaml,
        )
    ]
    for c in hello.channels:
        c.check('HELLO')
        parts.append(
            _CHANNEL_FIXED.pack(
                _DTYPE_CODES[c.np_dtype], 0, 0, float(c.sample_rate), float(c.scale), float(c.offset)
            )
        )
        parts += [_string(s) for s in (c.name, c.quantity, c.unit, c.frame_id)]
    return _frame(KIND_HELLO, hello.session_id, hello.sequence, b''.join(parts))


def encode_data(
    session_id: int, sequence: int, sections: Sequence[Section], channels: Sequence[ChannelSpec]
) -> bytes:
    """Bytes of a DATA frame; each section's ``raw`` is converted to its channel's wire dtype."""
    parts = [_DATA_FIXED.pack(len(sections), 0)]
    for s in sections:
        spec = channels[s.channel]
        raw = np.ascontiguousarray(s.raw, dtype=spec.np_dtype)
        if raw.ndim != 1 or raw.size == 0:
            raise DaqProtocolError(f'DATA: channel {spec.name!r}: need a non-empty 1-D array')
        parts.append(_SECTION.pack(s.channel, 0, raw.size, int(s.first_index), int(s.daq_time_ns)))
        parts.append(raw.tobytes())
    return _frame(KIND_DATA, session_id, sequence, b''.join(parts))


def encode_bye(session_id: int, sequence: int, end_indices: Sequence[int]) -> bytes:
    """Bytes of a BYE frame."""
    payload = _BYE_FIXED.pack(len(end_indices), 0) + b''.join(_U64.pack(int(i)) for i in end_indices)
    return _frame(KIND_BYE, session_id, sequence, payload)


def encode_keepalive(session_id: int, sequence: int) -> bytes:
    """Bytes of a KEEPALIVE frame."""
    return _frame(KIND_KEEPALIVE, session_id, sequence, b'')


def encode_error(message: str) -> bytes:
    """Bytes of an ERROR frame (receiver to sender)."""
    return _frame(KIND_ERROR, 0, 0, message.encode('utf-8')[:4096])


# ----------------------------------------------------------------------------- decoding


class _Reader:
    def __init__(self, buf: memoryview, what: str) -> None:
        self.buf, self.pos, self.what = buf, 0, what

    def take(self, n: int) -> memoryview:
        if self.pos + n > len(self.buf):
            raise DaqProtocolError(
                f'{self.what}: payload too short ({len(self.buf)} bytes, '
                f'field at byte {self.pos} needs {n} more)'
            )
        out = self.buf[self.pos : self.pos + n]
        self.pos += n
        return out

    def unpack(self, st: struct.Struct) -> tuple:
        return st.unpack(self.take(st.size))

    def string(self, limit: int = MAX_STRING) -> str:
        (n,) = self.unpack(_U32)
        if n > limit:
            raise DaqProtocolError(
                f'{self.what}: string of {n} bytes at byte {self.pos - 4} (at most {limit} accepted)'
            )
        try:
            return bytes(self.take(n)).decode('utf-8')
        except UnicodeDecodeError:
            raise DaqProtocolError(f'{self.what}: string at byte {self.pos - n} is not UTF-8') from None

    def done(self) -> None:
        if self.pos != len(self.buf):
            raise DaqProtocolError(
                f'{self.what}: {len(self.buf) - self.pos} unexpected bytes after the last field'
            )


def _hello(session_id: int, seq: int, payload: memoryview) -> Hello:
    r = _Reader(payload, 'HELLO')
    n, _, t_i, t0 = r.unpack(_HELLO_FIXED)
    if not 1 <= n <= MAX_CHANNELS:
        raise DaqProtocolError(f'HELLO: absurd channel count {n} (1 to {MAX_CHANNELS} accepted)')
    stream, motor, prop, scen, desc, defn = (r.string() for _ in range(6))
    chans = []
    for _k in range(n):
        code, _, _, rate, scale, offset = r.unpack(_CHANNEL_FIXED)
        if code not in DTYPES:
            raise DaqProtocolError(
                f'HELLO: channel {_k}: unknown dtype code {code} (1 int16, 2 int32, 3 float32, 4 float64)'
            )
        name, quantity, unit, frame_id = (r.string(MAX_NAME) for _ in range(4))
        spec = ChannelSpec(
            name=name,
            quantity=quantity,
            unit=unit,
            sample_rate=rate,
            dtype=DTYPES[code].name,
            scale=scale,
            offset=offset,
            frame_id=frame_id,
        )
        spec.check('HELLO')
        chans.append(spec)
    r.done()
    names = [c.name for c in chans]
    if len(set(names)) != len(names):
        raise DaqProtocolError(f'HELLO: channel names are not unique: {", ".join(names)}')
    return Hello(
        session_id=session_id,
        sequence=seq,
        channels=tuple(chans),
        stream=stream,
        motor=motor,
        propellant=prop,
        grain_temperature=t_i,
        scenario=scen,
        description=desc,
        definition_yaml=defn,
        t0_ns=t0,
    )


def _data(session_id: int, seq: int, payload: memoryview, channels: Sequence[ChannelSpec] | None) -> Data:
    r = _Reader(payload, 'DATA')
    (n, _) = r.unpack(_DATA_FIXED)
    if channels is None:
        raise DaqProtocolError('DATA before HELLO: the channel descriptors must come first')
    if not 1 <= n <= len(channels):
        raise DaqProtocolError(f'DATA: absurd section count {n} (1 to {len(channels)} channels)')
    sections = []
    for _ in range(n):
        ch, _, count, first, t_ns = r.unpack(_SECTION)
        if ch >= len(channels):
            raise DaqProtocolError(f'DATA: section for channel {ch}, the stream has {len(channels)}')
        dt = channels[ch].np_dtype
        if count == 0 or count * dt.itemsize > len(payload) - r.pos:
            raise DaqProtocolError(
                f'DATA: channel {channels[ch].name!r}: absurd sample count {count} '
                f'({len(payload) - r.pos} payload bytes left)'
            )
        if first > (1 << 62):
            raise DaqProtocolError(f'DATA: channel {channels[ch].name!r}: absurd first sample index {first}')
        raw = np.frombuffer(r.take(count * dt.itemsize), dtype=dt)
        sections.append(Section(channel=ch, first_index=first, raw=raw, daq_time_ns=t_ns))
    r.done()
    return Data(session_id=session_id, sequence=seq, sections=tuple(sections))


def _bye(session_id: int, seq: int, payload: memoryview) -> Bye:
    r = _Reader(payload, 'BYE')
    (n, _) = r.unpack(_BYE_FIXED)
    ends = tuple(r.unpack(_U64)[0] for _ in range(n))
    r.done()
    return Bye(session_id=session_id, sequence=seq, end_indices=ends)


def _check_header(head: bytes | memoryview) -> tuple[int, int, int, int, int]:
    """(kind, payload_size, session_id, sequence, crc) of a header; DaqProtocolError if unusable."""
    magic, version, kind, hsize, psize, sid, seq, _flags, crc = HEADER.unpack(head)
    if magic != MAGIC:
        raise DaqProtocolError(f'not an srm-daq stream: magic {bytes(magic)!r}, expected {MAGIC!r}')
    if version != VERSION:
        raise DaqProtocolError(f'unsupported protocol version {version} (this receiver speaks {VERSION})')
    if kind not in _KIND_NAMES:
        raise DaqProtocolError(f'unknown frame kind {kind}')
    if hsize != HEADER_SIZE:
        raise DaqProtocolError(f'header_size {hsize}, version {VERSION} has {HEADER_SIZE}')
    if psize > MAX_PAYLOAD:
        raise DaqProtocolError(f'absurd payload size {psize} bytes (at most {MAX_PAYLOAD})')
    return kind, psize, sid, seq, crc


def _decode(head: bytes | memoryview, payload: memoryview, channels: Sequence[ChannelSpec] | None) -> Frame:
    kind, psize, sid, seq, crc = _check_header(head)
    if len(payload) != psize:
        raise DaqProtocolError(
            f'truncated {_KIND_NAMES[kind]} frame: {len(payload)} of {psize} payload bytes'
        )
    if zlib.crc32(payload, zlib.crc32(head[:28])) != crc:
        raise DaqProtocolError(f'{_KIND_NAMES[kind]} frame sequence {seq}: CRC mismatch (corrupted bytes)')
    if kind == KIND_HELLO:
        return _hello(sid, seq, payload)
    if kind == KIND_DATA:
        return _data(sid, seq, payload, channels)
    if kind == KIND_BYE:
        return _bye(sid, seq, payload)
    if kind == KIND_KEEPALIVE:
        if psize:
            raise DaqProtocolError('KEEPALIVE with a payload')
        return Keepalive(sid, seq)
    return ErrorFrame(sid, seq, bytes(payload).decode('utf-8', errors='replace'))


def decode_datagram(datagram: bytes | memoryview, channels: Sequence[ChannelSpec] | None) -> Frame:
    """One UDP datagram = exactly one frame. ``channels``: the session's HELLO descriptors (None before)."""
    view = memoryview(datagram)
    if len(view) < HEADER_SIZE:
        if bytes(view[:4]) != MAGIC[: len(view[:4])]:
            raise DaqProtocolError(f'not an srm-daq stream: magic {bytes(view[:4])!r}, expected {MAGIC!r}')
        raise DaqProtocolError(f'truncated frame: {len(view)} bytes, the header alone has {HEADER_SIZE}')
    return _decode(view[:HEADER_SIZE], view[HEADER_SIZE:], channels)


@dataclass
class FrameDecoder:
    """Incremental decoder of a byte stream (TCP): :meth:`feed` bytes, get whole frames.

    After a HELLO it remembers the channel descriptors to decode DATA. A protocol error is
    raised at the first bad byte: a stream cannot be resynchronised safely, so the
    connection must be closed.
    """

    channels: tuple[ChannelSpec, ...] | None = None
    _buf: bytearray = field(default_factory=bytearray)
    bytes_in: int = 0

    def feed(self, data: bytes | memoryview) -> Iterator[Frame]:
        """Frames completed by ``data`` (possibly none)."""
        self._buf += data
        self.bytes_in += len(data)
        buf = self._buf
        pos = 0
        try:
            while len(buf) - pos >= HEADER_SIZE:
                head = bytes(buf[pos : pos + HEADER_SIZE])
                _, psize, *_ = _check_header(head)
                end = pos + HEADER_SIZE + psize
                if len(buf) < end:
                    break
                frame = _decode(head, memoryview(bytes(buf[pos + HEADER_SIZE : end])), self.channels)
                pos = end
                if isinstance(frame, Hello):
                    self.channels = frame.channels
                yield frame
        finally:
            del buf[:pos]

    @property
    def pending(self) -> int:
        """Bytes of an incomplete frame held back."""
        return len(self._buf)

    def check_partial(self) -> None:
        """At end of stream: raise if an incomplete frame is left (truncated frame)."""
        if self._buf:
            n = len(self._buf)
            if n >= 4 and bytes(self._buf[:4]) != MAGIC:
                raise DaqProtocolError(
                    f'not an srm-daq stream: magic {bytes(self._buf[:4])!r}, expected {MAGIC!r}'
                )
            want = ''
            if n >= HEADER_SIZE:
                _, psize, *_ = _check_header(bytes(self._buf[:HEADER_SIZE]))
                want = f' of {HEADER_SIZE + psize}'
            raise DaqProtocolError(f'truncated frame: connection closed after {n}{want} bytes')


def channel_specs(items: Sequence[ChannelSpec | Mapping[str, object]]) -> tuple[ChannelSpec, ...]:
    """ChannelSpecs from specs or mappings of their fields (sender API convenience)."""
    out = []
    for item in items:
        out.append(item if isinstance(item, ChannelSpec) else ChannelSpec(**item))  # type: ignore[arg-type]
    return tuple(out)


def read_frame(recv_exact: Callable[[int, bool], bytes], channels: Sequence[ChannelSpec] | None) -> Frame:
    """Read one frame with ``recv_exact(n, at_boundary)`` (exactly n bytes, or EOFError).

    ``at_boundary`` is True for the header read: an end of stream there is a clean close,
    anywhere else a truncated frame.

    The header is checked before the payload is read, so garbage or an absurd size is
    refused without waiting for (or allocating) the announced payload.
    """
    head = recv_exact(HEADER_SIZE, True)
    _, psize, *_ = _check_header(head)
    payload = recv_exact(psize, False) if psize else b''
    return _decode(head, memoryview(payload), channels)
