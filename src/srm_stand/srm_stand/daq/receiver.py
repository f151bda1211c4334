"""Receivers: a TCP server and a UDP socket feeding decoded frames into a bounded queue.

Both put ``(kind, payload)`` items on an :class:`IngestQueue` that one consumer (the
acquisition loop, :mod:`srm_stand.daq.acquisition`) drains into an
:class:`~srm_stand.daq.session.Assembler`:

* ``('hello', (Hello, peer))``, ``('data', Data)``, ``('bye', Bye)``,
  ``('disconnect', session_id)``, ``('notice', Notice)``.

The queue is bounded in bytes. TCP puts block when it is full, so the receiver stops
reading the socket and the sender's ``send`` blocks: back-pressure, nothing dropped. UDP
cannot be slowed down: a datagram that finds the queue full is dropped and counted
(``overflow_frames``) and reported as an error; the sequence gap it leaves is counted as a
gap by the assembler.

Bad input (garbage, wrong magic or version, truncated or corrupted frames, absurd counts,
a sender silent for ``hello_timeout``/``idle_timeout``, a second sender while one is
streaming) gives one :class:`Notice` line naming the peer; the TCP connection gets an
ERROR frame with that line and is closed; every other session keeps being served.
Default address 127.0.0.1: another interface only when asked. No rclpy here.
"""

from __future__ import annotations

import contextlib
import socket
import threading
import time
from collections import deque
from typing import Any

from srm_stand.daq.protocol import (
    HEADER_SIZE,
    Bye,
    Data,
    Hello,
    Keepalive,
    decode_datagram,
    encode_error,
    read_frame,
)
from srm_stand.daq.session import Notice
from srm_stand.errors import DaqError, DaqProtocolError

__all__ = ['IngestQueue', 'TcpReceiver', 'UdpReceiver']


class IngestQueue:
    """Bounded (by bytes) FIFO between the network threads and the consumer.

    Parameters
    ----------
    max_bytes : int
        Capacity, bytes of sample payload.
    """

    def __init__(self, max_bytes: int = 64 << 20) -> None:
        if max_bytes < 1:
            raise DaqError(f"parameter 'queue_bytes': {max_bytes} must be >= 1")
        self.max_bytes = int(max_bytes)
        self._items: deque[tuple[str, Any, int]] = deque()
        self._bytes = 0
        self._cond = threading.Condition()
        self.high_water = 0
        self.overflow_frames = 0
        self.overflow_bytes = 0

    def put(
        self,
        kind: str,
        payload: Any,
        nbytes: int = 0,
        *,
        block: bool = True,
        stop: threading.Event | None = None,
    ) -> bool:
        """Queue one item; blocks while full (``block``), else returns False and counts the drop."""
        with self._cond:
            while self._bytes and self._bytes + nbytes > self.max_bytes:
                if not block:
                    self.overflow_frames += 1
                    self.overflow_bytes += nbytes
                    return False
                self._cond.wait(timeout=0.2)
                if stop is not None and stop.is_set():
                    return False
            self._items.append((kind, payload, nbytes))
            self._bytes += nbytes
            self.high_water = max(self.high_water, self._bytes)
            self._cond.notify_all()
            return True

    def get(self, timeout: float | None = None) -> tuple[str, Any] | None:
        """Next item, or None after ``timeout`` s."""
        with self._cond:
            if not self._items:
                self._cond.wait(timeout=timeout)
                if not self._items:
                    return None
            kind, payload, nbytes = self._items.popleft()
            self._bytes -= nbytes
            self._cond.notify_all()
            return kind, payload

    def __len__(self) -> int:
        return len(self._items)

    @property
    def bytes(self) -> int:
        """Bytes queued now."""
        return self._bytes


def _nbytes(frame: Any) -> int:
    if isinstance(frame, Data):
        return sum(s.raw.nbytes for s in frame.sections) + 64
    return 64


class _Base:
    """What both receivers share: the bound socket (``scheme``), the serving thread, the counters."""

    scheme = ''
    _kind = socket.SOCK_STREAM
    _bind_verb = 'listen'

    def __init__(
        self,
        queue: IngestQueue,
        host: str = '127.0.0.1',
        port: int = 0,
        *,
        hello_timeout: float = 5.0,
        idle_timeout: float = 10.0,
    ) -> None:
        self.queue = queue
        self.host, self.port = host, int(port)
        self.hello_timeout = float(hello_timeout)
        self.idle_timeout = float(idle_timeout)
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self.refused = 0
        self.errors = 0
        self.frames = 0
        self._sock = socket.socket(socket.AF_INET, self._kind)
        for opt in self._options():
            self._sock.setsockopt(*opt)
        try:
            self._sock.bind((host, self.port))
        except OSError as exc:
            self._sock.close()
            where = f'{self.scheme}://{host}:{port}'
            raise DaqError(f'{where}: cannot {self._bind_verb} ({exc.strerror})') from None
        if self._kind == socket.SOCK_STREAM:
            self._sock.listen(8)
        self._sock.settimeout(0.2)
        self.port = self._sock.getsockname()[1]

    @property
    def url(self) -> str:
        """``scheme://host:port`` actually bound (the port chosen when 0 was asked)."""
        return f'{self.scheme}://{self.host}:{self.port}'

    def start(self) -> None:
        """Serve in a daemon thread."""
        t = threading.Thread(target=self._run, name=f'daq-{self.scheme}', daemon=True)
        t.start()
        self._threads.append(t)

    def _options(self) -> tuple[tuple[int, int, int], ...]:
        """``setsockopt`` arguments applied before binding."""
        return ()

    def _run(self) -> None:
        raise NotImplementedError

    def notice(self, level: str, text: str) -> None:
        self.queue.put('notice', Notice(level, text), 0)

    def stop(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(timeout=2.0)


class TcpReceiver(_Base):
    """TCP server: one session per connection, one streaming session at a time.

    A connection whose HELLO carries the id of the streaming session replaces that
    session's connection (a reconnect). Any other second sender is refused with an ERROR
    frame ``another sender is streaming ...`` and closed.

    Connections from one host are taken in the order they were accepted: a connection's first
    frame waits (at most ``hello_timeout``) until every earlier connection from that host has
    read its own, so that a sender reconnecting at once, whose old connection still holds
    frames the receiver has not read, resumes after them instead of cutting them off.

    Parameters
    ----------
    queue : IngestQueue
    host, port : str, int
        Listening address (default 127.0.0.1; port 0 = any free port, see :attr:`port`).
    hello_timeout : float, keyword
        A connection must send HELLO within this, s (default 5).
    idle_timeout : float, keyword
        A session silent (no frame, not even KEEPALIVE) this long is closed, s (default 10).
    """

    scheme = 'tcp'

    def __init__(self, queue: IngestQueue, host: str = '127.0.0.1', port: int = 0, **timeouts: float) -> None:
        super().__init__(queue, host, port, **timeouts)
        self._lock = threading.Lock()
        self._active: tuple[int, socket.socket, str] | None = None  # (session_id, conn, peer)
        self._done: dict[int, threading.Event] = {}
        # accepted connections still before their first frame: (host, accept number, first frame read)
        self._opening: list[tuple[str, int, threading.Event]] = []
        #: a reconnecting session waits this long for its old connection to drain, s
        self.takeover_wait = 1.0
        self.connections = 0

    def _options(self) -> tuple[tuple[int, int, int], ...]:
        return ((socket.SOL_SOCKET, socket.SO_REUSEADDR, 1),)

    def stop(self) -> None:
        self._stop.set()
        self._sock.close()
        with self._lock:
            if self._active is not None:
                _close(self._active[1])
        super().stop()

    def drop_active(self, text: str) -> None:
        """Close the streaming session's connection with an ERROR frame (the consumer found it broken)."""
        with self._lock:
            act = self._active
        if act is not None:
            with contextlib.suppress(OSError):
                act[1].sendall(encode_error(text))
            _close(act[1])

    def _run(self) -> None:  # accept connections
        while not self._stop.is_set():
            try:
                conn, addr = self._sock.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            self.connections += 1
            peer = f'tcp://{addr[0]}:{addr[1]}'
            opened = threading.Event()
            with self._lock:
                self._opening.append((addr[0], self.connections, opened))
            t = threading.Thread(
                target=self._serve, args=(conn, peer, opened), name=f'daq-tcp-{addr[1]}', daemon=True
            )
            t.start()
            self._threads = [x for x in self._threads if x.is_alive()] + [t]

    def _serve(self, conn: socket.socket, peer: str, opened: threading.Event) -> None:
        done = self._done[id(conn)] = threading.Event()
        try:
            self._serve_conn(conn, peer, opened)
        finally:
            self._opened(opened)
            done.set()
            self._done.pop(id(conn), None)

    def _opened(self, opened: threading.Event) -> None:
        """This connection has read its first frame (or ended): later ones may go on."""
        opened.set()
        with self._lock:
            self._opening = [o for o in self._opening if o[2] is not opened]

    def _wait_earlier(self, opened: threading.Event, deadline: float) -> None:
        """Wait until the earlier connections from this one's host have read their first frame."""
        with self._lock:
            mine = next((o for o in self._opening if o[2] is opened), None)
            earlier = [o[2] for o in self._opening if mine is not None and o[0] == mine[0] and o[1] < mine[1]]
        for ev in earlier:
            ev.wait(max(0.0, deadline - time.monotonic()))

    def _serve_conn(self, conn: socket.socket, peer: str, opened: threading.Event) -> None:
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        session: int | None = None
        channels = None

        def exact(n: int, at_boundary: bool) -> bytes:
            buf = bytearray(n)
            view = memoryview(buf)
            got = 0
            while got < n:
                k = conn.recv_into(view[got:], n - got)
                if k == 0:
                    if at_boundary and not got:
                        raise EOFError('')
                    total = got + (0 if at_boundary else HEADER_SIZE)
                    raise EOFError(f'truncated frame: connection closed after {total} bytes of the frame')
                got += k
            return bytes(buf)

        try:
            conn.settimeout(self.hello_timeout)
            deadline = time.monotonic() + self.hello_timeout
            try:
                first = read_frame(exact, None)
            except TimeoutError:
                self._refuse(
                    conn, peer, f'sent nothing for {self.hello_timeout:g} s (no HELLO); connection closed'
                )
                return
            self._wait_earlier(opened, deadline)
            if not isinstance(first, Hello):
                raise DaqProtocolError(f'first frame is {type(first).__name__.upper()}, expected HELLO')
            with self._lock:
                act = self._active
                if act is not None and act[0] != first.session_id:
                    self.refused += 1
                    msg = (
                        f'refused: another sender is streaming (session {act[0]:#x} from {act[2]}); '
                        'one session at a time'
                    )
                    conn.sendall(encode_error(msg))
                    self.notice('warn', f'{peer}: {msg}')
                    _close(conn)
                    return
                if act is None:
                    self._active = (first.session_id, conn, peer)
            self._opened(opened)  # registered (or taking over): later connections may go on
            if act is not None:
                # Reconnect of the streaming session: let the old connection deliver what it still
                # holds (a sender that closed it), or cut it after takeover_wait (a dead half-open one).
                done = self._done.get(id(act[1]))
                if done is not None and not done.wait(self.takeover_wait):
                    _close(act[1])
                    done.wait(2.0)
                with self._lock:
                    self._active = (first.session_id, conn, peer)
            session, channels = first.session_id, first.channels
            self.queue.put('hello', (first, peer), 64, stop=self._stop)
            conn.settimeout(self.idle_timeout)
            while not self._stop.is_set():
                try:
                    frame = read_frame(exact, channels)
                except TimeoutError:
                    self._refuse(
                        conn,
                        peer,
                        f'session {session:#x} silent for {self.idle_timeout:g} s; connection closed',
                    )
                    self.queue.put('disconnect', session, 0)
                    return
                self.frames += 1
                if isinstance(frame, Hello):
                    if frame.session_id != session:
                        raise DaqProtocolError(
                            f'HELLO of session {frame.session_id:#x} inside session {session:#x}'
                        )
                    channels = frame.channels
                    self.queue.put('hello', (frame, peer), 64, stop=self._stop)
                elif isinstance(frame, Data):
                    if frame.session_id != session:
                        raise DaqProtocolError(
                            f'DATA of session {frame.session_id:#x} inside session {session:#x}'
                        )
                    self.queue.put('data', frame, _nbytes(frame), stop=self._stop)  # blocks: back-pressure
                elif isinstance(frame, Bye):
                    self.queue.put('bye', frame, 0, stop=self._stop)
                    session = None
                    return
                elif isinstance(frame, Keepalive):
                    continue
                else:
                    raise DaqProtocolError('ERROR frames go from the receiver to the sender only')
        except EOFError as exc:
            if str(exc) and str(exc) != 'stopping':
                self.errors += 1
                self.notice('error', f'{peer}: {exc}')
            elif session is not None and not self._stop.is_set():
                self.notice(
                    'warn',
                    f'{peer}: connection closed without BYE (session {session:#x}); waiting for a reconnect',
                )
        except DaqProtocolError as exc:
            self.errors += 1
            self._refuse(conn, peer, f'{exc}; connection closed', level='error')
        except OSError as exc:
            if not self._stop.is_set() and session is not None:
                self.notice('warn', f'{peer}: connection lost ({exc.strerror or exc})')
        finally:
            with self._lock:
                if self._active is not None and self._active[1] is conn:
                    self._active = None
                    if session is not None:
                        self.queue.put('disconnect', session, 0)
            _close(conn)

    def _refuse(self, conn: socket.socket, peer: str, text: str, *, level: str = 'warn') -> None:
        with contextlib.suppress(OSError):
            conn.sendall(encode_error(text))
        self.notice(level, f'{peer}: {text}')
        _close(conn)


def _close(conn: socket.socket) -> None:
    with contextlib.suppress(OSError):
        conn.shutdown(socket.SHUT_RDWR)
    conn.close()


class UdpReceiver(_Base):
    """UDP socket: one datagram = one frame; one streaming session at a time.

    Datagrams of an unknown session before its HELLO are counted (``before_hello``) and
    dropped; senders repeat HELLO every ``hello_interval``. A session silent for
    ``idle_timeout`` ends; then another session may start.
    """

    scheme = 'udp'
    _kind = socket.SOCK_DGRAM
    _bind_verb = 'bind'

    def __init__(
        self, queue: IngestQueue, host: str = '127.0.0.1', port: int = 0, *, rcvbuf: int = 8 << 20,
        **timeouts: float,
    ) -> None:
        self.rcvbuf = int(rcvbuf)
        super().__init__(queue, host, port, **timeouts)
        self.before_hello = 0
        self.foreign = 0
        self._session: int | None = None
        self._channels = None
        self._last = 0.0
        self._last_error = 0.0
        self._suppressed = 0

    def _options(self) -> tuple[tuple[int, int, int], ...]:
        return ((socket.SOL_SOCKET, socket.SO_RCVBUF, self.rcvbuf),)

    def stop(self) -> None:
        super().stop()
        self._sock.close()

    def _error(self, text: str) -> None:
        now = time.monotonic()
        self.errors += 1
        if now - self._last_error >= 1.0:
            more = f' (+{self._suppressed} more bad datagrams)' if self._suppressed else ''
            self.notice('error', text + more)
            self._last_error, self._suppressed = now, 0
        else:
            self._suppressed += 1

    def _run(self) -> None:
        buf = bytearray(1 << 16)
        while not self._stop.is_set():
            if self._session is not None and time.monotonic() - self._last > self.idle_timeout:
                self.notice(
                    'warn', f'udp session {self._session:#x} silent for {self.idle_timeout:g} s; ended'
                )
                self.queue.put('disconnect', self._session, 0)
                self._session, self._channels = None, None
            try:
                n, addr = self._sock.recvfrom_into(buf)
            except TimeoutError:
                continue
            except OSError:
                return
            peer = f'udp://{addr[0]}:{addr[1]}'
            data = bytes(buf[:n])
            try:
                frame = decode_datagram(data, None if self._session is None else self._channels)
            except DaqProtocolError as exc:
                text = str(exc)
                if text.startswith('DATA before HELLO'):
                    self.before_hello += 1
                    continue
                self._error(f'{peer}: {exc}; datagram dropped')
                continue
            sid = frame.session_id
            if self._session is not None and sid != self._session:
                self.foreign += 1
                if self.foreign == 1 or self.foreign % 1000 == 0:
                    self.notice(
                        'warn',
                        f'{peer}: refused: another sender is streaming (session '
                        f'{self._session:#x}); {self.foreign} datagram(s) of session '
                        f'{sid:#x} dropped',
                    )
                continue
            self._last = time.monotonic()
            self.frames += 1
            if isinstance(frame, Hello):
                new = self._session is None
                self._session, self._channels = sid, frame.channels
                if new:
                    self.queue.put('hello', (frame, peer), 64, stop=self._stop)
                else:
                    self.queue.put('hello', (frame, peer), 64, block=False)
            elif isinstance(frame, Data):
                if not self.queue.put('data', frame, _nbytes(frame), block=False):
                    self._error(
                        f'{peer}: ingest ring buffer full ({self.queue.max_bytes} bytes): '
                        f'{self.queue.overflow_frames} frame(s), {self.queue.overflow_bytes} bytes '
                        'dropped so far'
                    )
            elif isinstance(frame, Bye):
                self.queue.put('bye', frame, 0, stop=self._stop)
                self._session, self._channels = None, None
