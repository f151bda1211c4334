"""srm-daq framing: round trips, the documented example frames, and every malformed input."""

from __future__ import annotations

import re
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

from srm_stand.daq.protocol import (
    HEADER,
    MAX_PAYLOAD,
    NO_TIME,
    Bye,
    ChannelSpec,
    Data,
    FrameDecoder,
    Hello,
    Section,
    decode_datagram,
    encode_bye,
    encode_data,
    encode_hello,
    read_frame,
)
from srm_stand.errors import DaqProtocolError

DOC = Path(__file__).resolve().parents[3] / 'docs' / 'daq-protocol.md'
CHANS = (
    ChannelSpec('p_head', 'pressure', 'Pa', 20000.0, dtype='int16', scale=305.17578125, frame_id='head_end'),
    ChannelSpec('p_aft', 'pressure', 'Pa', 20000.0, dtype='int32', scale=0.5, offset=101325.0),
    ChannelSpec('thrust', 'force', 'N', 5000.0, dtype='float32'),
    ChannelSpec('acc_x', 'acceleration', 'm/s^2', 50000.0, dtype='float64', scale=9.80665),
)


def _hexdump(b: bytes) -> str:
    return '\n'.join(f'{o:04x}  ' + ' '.join(f'{x:02x}' for x in b[o : o + 16]) for o in range(0, len(b), 16))


def _doc_blocks() -> list[str]:
    text = DOC.read_text()
    section = text[text.index('## Example frames') :]
    return [m.strip() for m in re.findall(r'```\n(0000.*?)```', section, flags=re.DOTALL)]


def test_documented_example_frames_are_what_the_encoder_writes() -> None:
    ch = (CHANS[0],)
    hello = encode_hello(Hello(session_id=0x2A, sequence=0, channels=ch, scenario='T42'))
    counts = np.array([3277, 3280, 3275, 3290])
    data = encode_data(0x2A, 1, [Section(0, 200, counts, 1765000000000000000)], ch)
    assert _doc_blocks() == [_hexdump(hello), _hexdump(data)]
    assert f'({len(hello)} bytes)' in DOC.read_text() and f'({len(data)} bytes)' in DOC.read_text()
    frame = decode_datagram(data, ch)
    assert isinstance(frame, Data)
    np.testing.assert_allclose(
        ch[0].to_si(frame.sections[0].raw), np.array([1.00006, 1.00098, 0.99945, 1.00403]) * 1e6, rtol=5e-6
    )


def test_round_trip_every_dtype_scale_offset_and_timestamp() -> None:
    rng = np.random.default_rng(3)
    hello = Hello(
        session_id=0xDEADBEEF,
        sequence=0,
        channels=CHANS,
        motor='sprm01',
        propellant='dbp01',
        grain_temperature=233.0,
        scenario='T1',
        description='d',
        definition_yaml='a: 1\n',
        t0_ns=123,
    )
    dec = FrameDecoder()
    raws = [
        rng.integers(-30000, 30000, 100).astype(np.int16),
        rng.integers(-(2**31), 2**31 - 1, 100),
        rng.normal(size=25).astype(np.float32),
        rng.normal(size=250),
    ]
    sections = [Section(k, 1000 * k, r, NO_TIME if k % 2 else 10**18 + k) for k, r in enumerate(raws)]
    stream = (
        encode_hello(hello)
        + encode_data(hello.session_id, 1, sections, CHANS)
        + encode_bye(hello.session_id, 2, [100, 1100, 2025, 3250])
    )
    frames = []
    for k in range(0, len(stream), 7):  # arbitrary TCP segmentation
        frames.extend(dec.feed(stream[k : k + 7]))
    dec.check_partial()
    got_hello, got_data, got_bye = frames
    assert got_hello == hello
    assert isinstance(got_data, Data) and got_data.sequence == 1
    for spec, sec, raw, orig in zip(CHANS, got_data.sections, raws, sections, strict=True):
        assert sec.first_index == orig.first_index and sec.daq_time_ns == orig.daq_time_ns
        np.testing.assert_array_equal(sec.raw, raw.astype(spec.np_dtype))
        np.testing.assert_allclose(spec.to_si(sec.raw), raw.astype(np.float64) * spec.scale + spec.offset)
    assert got_bye == Bye(hello.session_id, 2, (100, 1100, 2025, 3250))


def _data_frame() -> bytes:
    return encode_data(7, 1, [Section(0, 0, np.arange(10))], (CHANS[0],))


def _refix_crc(frame: bytearray) -> bytes:
    frame[28:32] = struct.pack('<I', zlib.crc32(bytes(frame[32:]), zlib.crc32(bytes(frame[:28]))))
    return bytes(frame)


@pytest.mark.parametrize(
    ('mutate', 'message'),
    [
        (lambda f: b'GARBAGE!' * 8, r"not an srm-daq stream: magic b'GARB'"),
        (lambda f: f[:4] + bytes([2]) + f[5:], r'unsupported protocol version 2 \(this receiver speaks 1\)'),
        (lambda f: f[:5] + bytes([9]) + f[6:], r'unknown frame kind 9'),
        (lambda f: f[:-3], r'truncated DATA frame: 45 of 48 payload bytes'),
        (lambda f: f[:20], r'truncated frame: 20 bytes, the header alone has 32'),
        (lambda f: f[:-1] + bytes([f[-1] ^ 0xFF]), r'DATA frame sequence 1: CRC mismatch'),
        (
            lambda f: f[:8] + struct.pack('<I', MAX_PAYLOAD + 1) + f[12:],
            r'absurd payload size 16777217 bytes',
        ),
        (
            lambda f: _refix_crc(bytearray(f[:40] + struct.pack('<I', 10**6) + f[44:])),
            r"channel 'p_head': absurd sample count 1000000",
        ),
        (lambda f: _refix_crc(bytearray(f[:32] + struct.pack('<H', 3) + f[34:])), r'absurd section count 3'),
    ],
)
def test_bad_datagrams_give_one_line(mutate, message) -> None:
    with pytest.raises(DaqProtocolError, match=message) as err:
        decode_datagram(mutate(_data_frame()), (CHANS[0],))
    assert '\n' not in str(err.value)


def test_data_before_hello_and_absurd_hello() -> None:
    with pytest.raises(DaqProtocolError, match='DATA before HELLO'):
        decode_datagram(_data_frame(), None)
    bad_rate = ChannelSpec('p', 'pressure', 'Pa', 1e12)
    with pytest.raises(DaqProtocolError, match=r"channel 'p': absurd sample rate 1000000000000.0 Hz"):
        encode_hello(Hello(1, 0, (bad_rate,)))
    with pytest.raises(DaqProtocolError, match='not unique'):
        encode_hello(Hello(1, 0, (CHANS[0], CHANS[0])))
    with pytest.raises(DaqProtocolError, match="dtype 'uint8' is not one of"):
        encode_hello(Hello(1, 0, (ChannelSpec('p', 'pressure', 'Pa', 1e3, dtype='uint8'),)))
    # A HELLO whose rate was damaged on the wire (CRC recomputed): refused by the decoder too.
    frame = bytearray(encode_hello(Hello(1, 0, (CHANS[2],))))
    pos = frame.index(struct.pack('<d', 5000.0))
    frame[pos : pos + 8] = struct.pack('<d', float('inf'))
    with pytest.raises(DaqProtocolError, match=r"channel 'thrust': absurd sample rate inf"):
        decode_datagram(_refix_crc(frame), None)
    frame = bytearray(encode_hello(Hello(1, 0, (CHANS[2],))))
    frame[32:34] = struct.pack('<H', 0)
    with pytest.raises(DaqProtocolError, match='absurd channel count 0'):
        decode_datagram(_refix_crc(frame), None)


def test_stream_truncated_at_end_and_read_frame() -> None:
    hello = encode_hello(Hello(5, 0, (CHANS[0],)))
    dec = FrameDecoder()
    assert len(list(dec.feed(hello + _data_frame()[:40]))) == 1
    with pytest.raises(DaqProtocolError, match=r'truncated frame: connection closed after 40 of 80 bytes'):
        dec.check_partial()
    buf = memoryview(hello)
    pos = [0]

    def exact(n: int, _boundary: bool) -> bytes:
        out = bytes(buf[pos[0] : pos[0] + n])
        pos[0] += n
        return out

    assert isinstance(read_frame(exact, None), Hello)
    assert HEADER.size == 32
