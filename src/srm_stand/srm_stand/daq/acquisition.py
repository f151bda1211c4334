"""The acquisition loop: a source, the assembler, the sink (publishing) and the trigger recorder.

:class:`Acquisition` owns one source (a TCP server, a UDP socket, or a growing-file
follower, :func:`open_source`), the :class:`~srm_stand.daq.receiver.IngestQueue` it feeds
and one consumer thread that turns queued frames into record events
(:class:`~srm_stand.daq.session.Assembler`) and hands them, in order, to

* a :class:`Sink` (the acquisition node publishes blocks, ``/stand/firing``, gaps in
  ``/diagnostics``; tests and benchmarks use plain callables), and
* an optional :class:`~srm_stand.daq.trigger.TriggeredRecorder` (one bag per firing).

Counters for ``/diagnostics`` and the exit summary are in :meth:`Acquisition.stats`.
This module never imports rclpy.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

from srm_stand.bag_io import Block
from srm_stand.daq.receiver import IngestQueue, TcpReceiver, UdpReceiver
from srm_stand.daq.sender import parse_url
from srm_stand.daq.session import Assembler, Gap, Notice, RecordStart
from srm_stand.daq.trigger import TriggeredRecorder
from srm_stand.errors import DaqError, DaqProtocolError, SrmStandError

__all__ = ['Acquisition', 'Sink', 'open_source']


class Sink(Protocol):
    """Where record events go (the node's publishers)."""

    def record_start(self, rs: RecordStart) -> None: ...

    def block(self, block: Block) -> None: ...

    def gap(self, gap: Gap) -> None: ...

    def notice(self, notice: Notice) -> None: ...

    def end_batch(self) -> None:
        """The events of one received frame have all been given (optional: work deferred to
        here, e.g. the decimated streams, does not delay the blocks of the other channels)."""


def open_source(
    source: str,
    queue: IngestQueue,
    *,
    hello_timeout: float = 5.0,
    idle_timeout: float = 10.0,
    follow_options: dict[str, Any] | None = None,
) -> Any:
    """The receiver or follower for ``source``: ``tcp://HOST:PORT``, ``udp://HOST:PORT``, or a
    CSV/TSV/TDMS path (optionally ``file:PATH``) to follow while it grows.

    Raises
    ------
    DaqError
        Unknown scheme, bad address, port in use, missing file.
    """
    if source.startswith(('tcp://', 'udp://')):
        scheme, host, port = parse_url(source, what='--source')
        cls = TcpReceiver if scheme == 'tcp' else UdpReceiver
        return cls(queue, host, port, hello_timeout=hello_timeout, idle_timeout=idle_timeout)
    path = Path(source.removeprefix('file:'))
    suffix = path.suffix.lower()
    if suffix in ('.csv', '.tsv', '.txt', '.tdms'):
        from srm_stand.daq.follow import CsvFollower, TdmsFollower

        cls = TdmsFollower if suffix == '.tdms' else CsvFollower
        return cls(path, queue, **(follow_options or {}))
    raise DaqError(f'--source: {source!r} is not tcp://HOST:PORT, udp://HOST:PORT or a .csv/.tsv/.tdms file')


class Acquisition:
    """One source into the sink and the trigger recorder (see the module docstring).

    Parameters
    ----------
    source : str
        See :func:`open_source`.
    sink : Sink
    recorder : TriggeredRecorder, optional
    block_duration : float
        Published block length, s (0 = as the sender cut them).
    queue_bytes : int
        Ingest ring-buffer capacity, bytes.
    hello_timeout, idle_timeout : float
        Silent-sender limits, s.
    """

    def __init__(
        self,
        source: str,
        sink: Sink,
        *,
        recorder: TriggeredRecorder | None = None,
        block_duration: float = 0.01,
        queue_bytes: int = 64 << 20,
        hello_timeout: float = 5.0,
        idle_timeout: float = 10.0,
        follow_options: dict[str, Any] | None = None,
        log: Callable[[str, str], None] | None = None,
    ) -> None:
        self.queue = IngestQueue(queue_bytes)
        self.source = open_source(
            source,
            self.queue,
            hello_timeout=hello_timeout,
            idle_timeout=idle_timeout,
            follow_options=follow_options,
        )
        self.sink = sink
        self.recorder = recorder
        self.assembler = Assembler(block_duration=block_duration)
        self._log = log or (lambda level, text: None)
        self._stop = threading.Event()
        #: held while events are dispatched (manual start/stop of the recorder take it too)
        self.lock = threading.RLock()
        self._thread = threading.Thread(target=self._run, name='daq-consumer', daemon=True)
        self.blocks = 0
        self.samples = 0
        self.gaps = 0
        self.samples_missing = 0
        self.errors = 0
        self.notices: list[Notice] = []
        self.last_error = ''
        self.ingest_latency_ns: list[int] = []
        self.idle = threading.Event()

    @property
    def url(self) -> str:
        """Where the source listens (with the real port when 0 was asked) or the followed file."""
        return getattr(self.source, 'url', str(getattr(self.source, 'path', '')))

    def start(self) -> None:
        """Start the consumer, then the source (nothing is read before the consumer runs)."""
        self._thread.start()
        self.source.start()

    def stop(self) -> None:
        """Stop the source, drain what was queued, flush partial blocks, close a firing in progress."""
        self.source.stop()
        self._stop.set()
        self._thread.join(timeout=10.0)
        self._dispatch(self.assembler.flush())
        if self.recorder is not None:
            with self.lock:
                self.recorder.close()

    def _run(self) -> None:
        q = self.queue
        while True:
            item = q.get(timeout=0.1)
            if item is None:
                self.idle.set()
                if self.recorder is not None:
                    with self.lock:
                        self.recorder.poll()
                if self._stop.is_set():
                    return
                continue
            self.idle.clear()
            kind, payload = item
            try:
                if kind == 'data':
                    events = self.assembler.on_data(payload)
                elif kind == 'hello':
                    hello, peer = payload
                    events = self.assembler.on_hello(hello, peer=peer)
                    self._log(
                        'info',
                        f'{peer}: session {hello.session_id:#x}: '
                        + ', '.join(
                            f'{c.name} ({c.quantity}, {c.sample_rate:g} Hz {c.dtype})' for c in hello.channels
                        ),
                    )
                elif kind == 'bye':
                    events = self.assembler.on_bye(payload)
                    self._log('info', f'session {payload.session_id:#x} ended (BYE)')
                    self._dispatch(events)
                    events = []
                    if self.recorder is not None:
                        with self.lock:
                            self.recorder.end_of_data()
                elif kind == 'disconnect':
                    events = self.assembler.on_disconnect()
                else:
                    events = [payload]
                self._dispatch(events)
            except DaqProtocolError as exc:
                self._dispatch(self.assembler.flush())
                self._dispatch([Notice('error', f'{exc}; session dropped')])
                drop = getattr(self.source, 'drop_active', None)
                if drop is not None:
                    drop(str(exc))
            except SrmStandError as exc:  # a firing bag cannot be written: say so, keep acquiring
                self._dispatch([Notice('error', str(exc))])
            except Exception as exc:
                self.errors += 1
                self.last_error = f'{type(exc).__name__}: {exc}'
                self._log('error', f'internal error while handling a {kind} frame: {self.last_error}')

    def _dispatch(self, events: list[Any]) -> None:
        with self.lock:
            self._dispatch_locked(events)

    def _dispatch_locked(self, events: list[Any]) -> None:
        sink, rec = self.sink, self.recorder
        for ev in events:
            if isinstance(ev, Block):
                self.blocks += 1
                self.samples += len(ev.samples)
                sink.block(ev)
                if rec is not None:
                    rec.feed(ev)
            elif isinstance(ev, Gap):
                self.gaps += 1
                self.samples_missing += ev.missing
                sink.gap(ev)
                if rec is not None:
                    rec.gap(ev)
            elif isinstance(ev, RecordStart):
                sink.record_start(ev)
                if rec is not None:
                    rec.record_start(ev)
            elif isinstance(ev, Notice):
                if ev.level == 'error':
                    self.errors += 1
                    self.last_error = ev.text
                self.notices.append(ev)
                del self.notices[:-100]
                sink.notice(ev)
        end_batch = getattr(sink, 'end_batch', None)
        if end_batch is not None:
            end_batch()

    def wait_idle(self, timeout: float = 10.0) -> bool:
        """Wait until the queue is drained (tests)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if not len(self.queue) and self.idle.wait(0.05):
                return True
        return False

    def stats(self) -> dict[str, Any]:
        """Counters of the whole acquisition (for ``/diagnostics`` and the exit summary)."""
        a = self.assembler
        src = self.source
        return {
            'source': self.url,
            'blocks': self.blocks,
            'samples': self.samples,
            'gaps': self.gaps,
            'samples_missing': self.samples_missing,
            'frames': a.frames,
            'frames_lost': a.frames_lost,
            'frames_duplicate': a.frames_duplicate,
            'sessions': a.sessions,
            'records': a.record + 1,
            'errors': self.errors,
            'refused': getattr(src, 'refused', 0),
            'overflow_frames': self.queue.overflow_frames,
            'overflow_bytes': self.queue.overflow_bytes,
            'queue_high_water_bytes': self.queue.high_water,
            'last_error': self.last_error,
            'firings': len(self.recorder.results) if self.recorder else 0,
            'channels': a.summary()['channels'],
        }
