"""Receivers over real loopback sockets: bad input, several senders, reconnects, loss, back-pressure."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest
from _daq_sink import ListSink, wait_for

from srm_stand.daq import ChannelSpec, DaqSender
from srm_stand.daq.acquisition import Acquisition
from srm_stand.daq.protocol import Hello, encode_data, encode_hello
from srm_stand.errors import DaqError

FS = 20_000.0
CH = [
    ChannelSpec('p_head', 'pressure', 'Pa', FS, dtype='float32'),
    ChannelSpec('thrust', 'force', 'N', FS, dtype='int16', scale=2.0),
]


def _signal(k: int, n: int = 200) -> np.ndarray:
    i = np.arange(k * n, (k + 1) * n)
    return np.column_stack([1e6 + i, i % 1000])


def _acq(
    source: str = 'tcp://127.0.0.1:0', sink: ListSink | None = None, **kw
) -> tuple[Acquisition, ListSink]:
    sink = sink or ListSink()
    acq = Acquisition(source, sink, hello_timeout=kw.pop('hello_timeout', 0.5), **kw)
    acq.start()
    return acq, sink


def _raw_connect(url: str) -> socket.socket:
    host, port = url.removeprefix('tcp://').split(':')
    return socket.create_connection((host, int(port)), timeout=5)


def _reply(sock: socket.socket) -> bytes:
    sock.settimeout(5)
    out = b''
    while True:
        part = sock.recv(4096)
        if not part:
            return out
        out += part


def test_good_stream_is_complete_and_listens_on_loopback_only() -> None:
    acq, sink = _acq()
    try:
        assert acq.url.startswith('tcp://127.0.0.1:')
        with DaqSender(acq.url, CH) as tx:
            for k in range(50):
                tx.send(_signal(k))
        wait_for(lambda: acq.assembler.session_id is None and acq.wait_idle(0.1), what='BYE processed')
    finally:
        acq.stop()
    np.testing.assert_array_equal(sink.samples('p_head'), 1e6 + np.arange(10_000))
    np.testing.assert_array_equal(sink.samples('thrust'), 2.0 * (np.arange(10_000) % 1000))
    s = acq.stats()
    assert (s['gaps'], s['samples_missing'], s['frames_lost'], s['errors']) == (0, 0, 0, 0)


@pytest.mark.parametrize(
    ('payload', 'expected'),
    [
        (b'GET / HTTP/1.1\r\nHost: x\r\n\r\n' + b'\0' * 8, r"not an srm-daq stream: magic b'GET '"),
        (
            encode_hello(Hello(7, 0, tuple(CH)))[:4] + b'\x02' + encode_hello(Hello(7, 0, tuple(CH)))[5:],
            'unsupported protocol version 2',
        ),
        (encode_hello(Hello(7, 0, tuple(CH)))[:60], 'truncated frame: connection closed after 60 bytes'),
        (encode_hello(Hello(7, 0, tuple(CH))), r'refused: another sender is streaming \(session 0x'),
    ],
)
def test_bad_input_one_line_connection_closed_others_served(payload: bytes, expected: str) -> None:
    acq, sink = _acq()
    try:
        good = DaqSender(acq.url, CH)
        for k in range(5):
            good.send(_signal(k))
        # The good session must hold the receiver before the bad one connects: on a loaded
        # machine its HELLO may still sit unread in the socket, and the bad HELLO would win.
        wait_for(lambda: acq.assembler.session_id == good.session_id, what='good session')
        bad = _raw_connect(acq.url)
        bad.sendall(payload)
        if 'truncated' in expected:
            bad.shutdown(socket.SHUT_WR)
        reply = _reply(bad)  # the receiver closes the connection
        bad.close()
        wait_for(lambda: any(expected.split(':', maxsplit=1)[0] in t for t in sink.texts()), what=expected)
        for k in range(5, 10):  # the good sender is still being served
            good.send(_signal(k))
        good.close()
        wait_for(lambda: acq.assembler.session_id is None and acq.wait_idle(0.1), what='BYE')
    finally:
        acq.stop()
    lines = [t for t in sink.texts() if expected.split(':', maxsplit=1)[0] in t]
    assert len(lines) == 1 and '\n' not in lines[0] and lines[0].startswith('tcp://127.0.0.1:')
    import re

    assert re.search(expected, lines[0])
    if 'truncated' not in expected:  # refused while the connection was still open: it was told why
        assert re.search(expected.encode(), reply)
    np.testing.assert_array_equal(sink.samples('p_head'), 1e6 + np.arange(2000))
    assert acq.stats()['samples_missing'] == 0


def test_absurd_counts_inside_a_session_keep_what_was_received() -> None:
    acq, sink = _acq()
    try:
        tx = DaqSender(acq.url, CH)
        for k in range(3):
            tx.send(_signal(k))
        bogus = bytearray(encode_data(tx.session_id, tx.sequence, [], tuple(CH)))
        tx.send_bytes(bytes(bogus))
        wait_for(lambda: sink.texts('error'), what='protocol error')
        with pytest.raises(DaqError, match='absurd section count 0'):
            for k in range(3, 200):
                tx.send(_signal(k))
                time.sleep(0.005)
        again = DaqSender(acq.url, CH)  # the receiver serves the next sender
        again.send(_signal(0))
        again.close()
        wait_for(
            lambda: acq.stats()['sessions'] == 2 and acq.assembler.session_id is None and acq.wait_idle(0.1),
            what='second session',
        )
    finally:
        acq.stop()
    assert next(t for t in sink.texts('error') if 'absurd section count 0' in t).startswith(
        'tcp://127.0.0.1:'
    )
    assert len(sink.samples('p_head')) == 3 * 200 + 200


def test_sender_silent_after_hello_is_closed_data_kept() -> None:
    acq, sink = _acq(idle_timeout=0.5)
    try:
        tx = DaqSender(acq.url, CH)
        for k in range(3):
            tx.send(_signal(k))
        wait_for(lambda: any('silent for 0.5 s' in t for t in sink.texts()), what='idle timeout')
        with pytest.raises(DaqError, match=r'silent for 0.5 s; connection closed'):
            for k in range(3, 100):
                tx.send(_signal(k))
                time.sleep(0.01)
    finally:
        acq.stop()
    assert len(sink.samples('p_head')) == 600 and acq.stats()['samples_missing'] == 0


def test_silent_sender_times_out_and_second_sender_is_refused() -> None:
    acq, sink = _acq(hello_timeout=0.3)
    try:
        silent = _raw_connect(acq.url)
        assert b'sent nothing for 0.3 s' in _reply(silent)
        first = DaqSender(acq.url, CH)
        first.send(_signal(0))
        wait_for(lambda: acq.assembler.session_id == first.session_id, what='first session')
        with pytest.raises(
            DaqError,
            match=r'receiver refused: refused: another sender is streaming \(session '
            rf'{first.session_id:#x}',
        ):
            second = DaqSender(acq.url, CH)
            for k in range(200):
                second.send(_signal(k))
                time.sleep(0.005)
        first.send(_signal(1))
        first.close()
        wait_for(lambda: acq.assembler.session_id is None and acq.wait_idle(0.1), what='BYE')
    finally:
        acq.stop()
    assert any('sent nothing for 0.3 s (no HELLO)' in t for t in sink.texts())
    assert acq.stats()['refused'] == 1
    np.testing.assert_array_equal(sink.samples('p_head'), 1e6 + np.arange(400))


@pytest.mark.parametrize('lost', [0, 3])
def test_tcp_reconnect_counts_exactly_what_was_lost(lost: int) -> None:
    acq, sink = _acq()
    try:
        tx = DaqSender(acq.url, CH)
        for k in range(10):
            tx.send(_signal(k))
        tx.drop_connection()
        for k in range(10, 10 + lost):  # sent into a dead connection: lost
            tx.send(_signal(k), transmit=False)
        tx.connect()  # same session, sequence and indices continue
        for k in range(10 + lost, 20):
            tx.send(_signal(k))
        tx.close()
        try:
            wait_for(
                lambda: acq.stats()['sessions'] >= 1
                and acq.assembler.session_id is None
                and acq.wait_idle(0.1),
                what='BYE',
            )
        except AssertionError:  # what the receiver saw, for the record
            raise AssertionError(f'{acq.stats()} {sink.texts()} {acq.assembler.session_id}') from None
    finally:
        acq.stop()
    s = acq.stats()
    assert s['samples_missing'] == 2 * 200 * lost and s['gaps'] == (2 if lost else 0)
    assert s['records'] == 1
    assert len(sink.samples('p_head')) == 200 * (20 - lost)
    if lost:
        g = next(g for g in sink.gaps if g.sensor_id == 'p_head')
        assert (g.index, g.missing, g.frames) == (2000, 600, 3)


def _captured_connections(n_first: int, n_second: int, session_id: int) -> list[bytes]:
    """The bytes a DaqSender writes on its connection and on its reconnect (captured by a
    plain TCP listener that reads each connection to its end)."""
    lst = socket.create_server(('127.0.0.1', 0))
    got: list[bytes] = []

    def serve() -> None:
        for _ in range(2):
            conn, _ = lst.accept()
            got.append(_reply(conn))
            conn.close()

    import threading

    t = threading.Thread(target=serve, daemon=True)
    t.start()
    tx = DaqSender(f'tcp://127.0.0.1:{lst.getsockname()[1]}', CH, session_id=session_id)
    for k in range(n_first):
        tx.send(_signal(k))
    tx.drop_connection()
    tx.connect()
    for k in range(n_first, n_first + n_second):
        tx.send(_signal(k))
    tx.close()
    t.join(10)
    lst.close()
    return got


def test_reconnect_read_before_the_old_connection_resumes_after_it() -> None:
    # A sender reconnects at once; the receiver reads the new connection's HELLO before the old
    # connection's frames (a loaded machine): the new one waits, the old frames come first.
    first, second = _captured_connections(5, 5, 0x5EED)
    acq, sink = _acq(hello_timeout=5.0)
    try:
        old = _raw_connect(acq.url)
        new = _raw_connect(acq.url)
        new.sendall(second)  # its HELLO is read first ...
        time.sleep(0.3)
        old.sendall(first)  # ... the old connection's frames only now
        old.shutdown(socket.SHUT_WR)
        new.shutdown(socket.SHUT_WR)
        _reply(old), _reply(new)
        wait_for(lambda: acq.assembler.session_id is None and acq.wait_idle(0.1), what='BYE')
    finally:
        acq.stop()
    s = acq.stats()
    assert (s['gaps'], s['samples_missing'], s['frames_lost'], s['frames_duplicate']) == (0, 0, 0, 0), (
        s, sink.texts())
    np.testing.assert_array_equal(sink.samples('p_head'), 1e6 + np.arange(2000))


def test_udp_loss_counted_exactly() -> None:
    acq, sink = _acq('udp://127.0.0.1:0')
    drop = {4, 5, 17, 30}
    try:
        tx = DaqSender(acq.url, CH)
        for k in range(40):
            tx.send(_signal(k), transmit=k not in drop)
            time.sleep(0.001)
        tx.close()
        wait_for(lambda: acq.assembler.session_id is None and acq.wait_idle(0.1), what='BYE over UDP')
    finally:
        acq.stop()
    s = acq.stats()
    assert s['frames_lost'] == len(drop)
    assert s['samples_missing'] == len(drop) * 200 * 2
    assert [g.index for g in sink.gaps if g.sensor_id == 'p_head'] == [800, 3400, 6000]
    assert len(sink.samples('p_head')) == (40 - len(drop)) * 200


def test_garbage_udp_datagrams_are_dropped_with_one_line() -> None:
    acq, sink = _acq('udp://127.0.0.1:0')
    try:
        host, port = acq.url.removeprefix('udp://').split(':')
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        raw.sendto(b'\xff' * 100, (host, int(port)))
        tx = DaqSender(acq.url, CH)
        tx.send(_signal(0))
        tx.close()
        wait_for(lambda: acq.assembler.session_id is None and acq.wait_idle(0.1), what='BYE')
    finally:
        acq.stop()
    assert any("magic b'\\xff\\xff\\xff\\xff'" in t and 'datagram dropped' in t for t in sink.texts('error'))
    assert len(sink.samples('p_head')) == 200


class SlowSink(ListSink):
    def block(self, block) -> None:
        time.sleep(0.002)
        super().block(block)


def test_tcp_back_pressure_blocks_the_sender_and_loses_nothing() -> None:
    acq, sink = _acq(sink=SlowSink(), queue_bytes=20_000)
    try:
        tx = DaqSender(acq.url, CH)
        t0 = time.monotonic()
        for k in range(300):
            tx.send(_signal(k))
        tx.close()
        wall = time.monotonic() - t0
        wait_for(lambda: acq.assembler.session_id is None and acq.wait_idle(0.1), timeout=30, what='drain')
    finally:
        acq.stop()
    assert acq.queue.high_water <= 20_000 + 2 * 200 * 6 + 64
    assert wall > 0.5  # the sender was held back by the slow consumer (2 ms per block)
    np.testing.assert_array_equal(sink.samples('p_head'), 1e6 + np.arange(60_000))
    assert acq.stats()['samples_missing'] == 0


def test_udp_ring_buffer_overflow_is_an_error_with_counts() -> None:
    acq, sink = _acq('udp://127.0.0.1:0', sink=SlowSink(), queue_bytes=5_000)
    try:
        tx = DaqSender(acq.url, CH)
        for k in range(200):
            tx.send(_signal(k))
        tx.close()
        wait_for(lambda: acq.assembler.session_id is None and acq.wait_idle(0.1), timeout=30, what='drain')
    finally:
        acq.stop()
    s = acq.stats()
    assert s['overflow_frames'] > 0
    assert any('ingest ring buffer full (5000 bytes)' in t for t in sink.texts('error'))
    # every frame dropped on overflow is a counted gap: received + missing = sent
    assert len(sink.samples('p_head')) + s['samples_missing'] // 2 == 200 * 200
    assert s['frames_lost'] >= s['overflow_frames']


def test_bad_source_urls() -> None:
    with pytest.raises(DaqError, match=r"--source: 'http://x:1' is not tcp://HOST:PORT"):
        Acquisition('http://x:1', ListSink())
    blocker = socket.socket()
    blocker.bind(('127.0.0.1', 0))
    port = blocker.getsockname()[1]
    blocker.listen()
    try:
        with pytest.raises(
            DaqError, match=rf'tcp://127.0.0.1:{port}: cannot listen \(Address already in use\)'
        ):
            Acquisition(f'tcp://127.0.0.1:{port}', ListSink())
    finally:
        blocker.close()
    with pytest.raises(DaqError, match=r'127.0.0.1:1: cannot connect'):
        DaqSender('tcp://127.0.0.1:1', CH, connect_timeout=0.1)
    lst = socket.socket()
    lst.bind(('127.0.0.1', 0))
    lst.listen()
    tx = DaqSender(f'tcp://127.0.0.1:{lst.getsockname()[1]}', CH)  # connected from the backlog
    conn, _ = lst.accept()  # a quiet receiver: the connection stays open
    with pytest.raises(DaqError, match=r'samples of shape \(10,\), expected \(n, 2\)'):
        tx.send(np.ones(10))
    with pytest.raises(DaqError, match=r"no channel 'p_x' in this stream \(p_head, thrust\)"):
        tx.send({'p_x': np.ones(3)})
    tx.drop_connection()
    conn.close()
    lst.close()


def test_daq_restart_is_an_estimated_gap_and_a_new_channel_set_a_new_record() -> None:
    acq, sink = _acq()
    try:
        with DaqSender(acq.url, CH, scenario='T1') as tx:
            for k in range(5):
                tx.send(_signal(k))
        wait_for(lambda: acq.assembler.session_id is None and acq.wait_idle(0.1), what='first BYE')
        time.sleep(0.5)  # the DAQ is off for a while
        with DaqSender(acq.url, CH, scenario='T1') as tx:  # restarted: a new session id
            tx.send(_signal(0))
        wait_for(
            lambda: acq.stats()['sessions'] == 2 and acq.assembler.session_id is None and acq.wait_idle(0.1),
            what='second BYE',
        )
        other = [ChannelSpec('p_head', 'pressure', 'Pa', 2 * FS)]
        with DaqSender(acq.url, other, scenario='T1') as tx:
            tx.send(np.ones(100))
        wait_for(
            lambda: acq.stats()['sessions'] == 3 and acq.assembler.session_id is None and acq.wait_idle(0.1),
            what='third BYE',
        )
    finally:
        acq.stop()
    g = next(g for g in sink.gaps if g.sensor_id == 'p_head')
    assert g.reason == 'daq restart' and g.estimated and g.index == 1000
    assert 0.4 * FS < g.missing < 5.0 * FS  # about the time the DAQ was off
    restarted = next(b for b in sink.blocks if b.sensor_id == 'p_head' and b.first_index > 1000)
    assert restarted.first_index == 1000 + g.missing  # never bridged
    assert [r.record for r in sink.records] == [0, 1]
    assert any('record 0 ends, record 1 starts' in t for t in sink.texts('warn'))
    assert sink.blocks[-1].first_index == 0 and sink.blocks[-1].sample_rate == 2 * FS
