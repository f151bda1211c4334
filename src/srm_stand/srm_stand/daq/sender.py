"""Python sender API: lab code streams numpy arrays to ``srm acquire`` (TCP or UDP).

::

    from srm_stand.daq import ChannelSpec, DaqSender

    chans = [ChannelSpec('p_head', 'pressure', 'Pa', 100e3, dtype='int16', scale=305.18),
             ChannelSpec('thrust', 'force', 'N', 100e3, dtype='float32')]
    with DaqSender('tcp://127.0.0.1:7600', chans, scenario='T42') as tx:
        while acquiring:
            tx.send(block)            # (n_samples, n_channels) array, or {'p_head': arr, ...}

Each :meth:`DaqSender.send` is one DATA frame (UDP: split into datagrams of at most
``max_datagram`` bytes); sample indices are counted per channel. Over TCP ``send``
blocks when the receiver is slower (back-pressure); a refusal from the receiver (another
sender is streaming, a protocol error) is raised as :class:`DaqError` with its message.
This module never imports rclpy.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import select
import socket
import struct
import time
from collections.abc import Mapping, Sequence
from typing import Any
from urllib.parse import urlparse

import numpy as np

from srm_stand.daq.protocol import (
    HEADER_SIZE,
    NO_TIME,
    ChannelSpec,
    ErrorFrame,
    Hello,
    Section,
    channel_specs,
    encode_bye,
    encode_data,
    encode_hello,
    encode_keepalive,
    read_frame,
)
from srm_stand.errors import DaqError, DaqProtocolError

__all__ = ['DaqSender', 'parse_url']

#: Largest UDP payload on IPv4 (65535 - 20 IP - 8 UDP).
UDP_MAX = 65507


def parse_url(url: str, *, what: str = '--to') -> tuple[str, str, int]:
    """``('tcp'|'udp', host, port)`` of ``tcp://HOST:PORT`` / ``udp://HOST:PORT``."""
    u = urlparse(url)
    if u.scheme not in ('tcp', 'udp') or not u.hostname or u.port is None:
        raise DaqError(f'{what}: {url!r} is not tcp://HOST:PORT or udp://HOST:PORT')
    return u.scheme, u.hostname, int(u.port)


class DaqSender:
    """One session streamed to a receiver.

    Parameters
    ----------
    url : str
        ``tcp://HOST:PORT`` or ``udp://HOST:PORT``.
    channels : sequence of ChannelSpec (or mappings of its fields)
    session_id : int, optional
        32-bit id; default random (a new id tells the receiver the DAQ restarted).
    stream, motor, propellant, scenario, description, definition_yaml : str
        Sent in HELLO (``/stand/firing``).
    grain_temperature : float
        Initial grain temperature, K (NaN = unknown).
    connect_timeout : float
        TCP: keep retrying to connect for this long, s (the receiver may still be starting).
    hello_interval : float
        UDP: repeat HELLO this often, s (a receiver started late, or a lost HELLO).
    max_datagram : int
        UDP: largest datagram, bytes.
    """

    def __init__(
        self,
        url: str,
        channels: Sequence[ChannelSpec | Mapping[str, Any]],
        *,
        session_id: int | None = None,
        stream: str = '',
        motor: str = '',
        propellant: str = '',
        grain_temperature: float = float('nan'),
        scenario: str = '',
        description: str = '',
        definition_yaml: str = '',
        t0_ns: int = NO_TIME,
        connect_timeout: float = 10.0,
        hello_interval: float = 1.0,
        max_datagram: int = UDP_MAX,
    ) -> None:
        self.url = url
        self.scheme, self.host, self.port = parse_url(url)
        self.channels = channel_specs(channels)
        self.session_id = int.from_bytes(os.urandom(4), 'little') if session_id is None else int(session_id)
        self.hello = Hello(
            session_id=self.session_id,
            sequence=0,
            channels=self.channels,
            stream=stream,
            motor=motor,
            propellant=propellant,
            grain_temperature=grain_temperature,
            scenario=scenario,
            description=description,
            definition_yaml=definition_yaml,
            t0_ns=t0_ns,
        )
        encode_hello(self.hello)  # checks the descriptors before anything is sent
        self.sequence = 0
        self.next_index = [0] * len(self.channels)
        self._names = {c.name: k for k, c in enumerate(self.channels)}
        self.connect_timeout = float(connect_timeout)
        self.hello_interval = float(hello_interval)
        self.max_datagram = int(max_datagram)
        self._sock: socket.socket | None = None
        self._last_hello = 0.0
        self.frames_sent = 0
        self.bytes_sent = 0
        self.closed = False
        self.connect()

    # ------------------------------------------------------------------ connection
    def connect(self) -> None:
        """Open the socket and send HELLO (again, after :meth:`drop_connection`: a TCP reconnect)."""
        if self.scheme == 'udp':
            self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._sock.connect((self.host, self.port))
        else:
            deadline = time.monotonic() + self.connect_timeout
            while True:
                try:
                    self._sock = socket.create_connection((self.host, self.port), timeout=5.0)
                    break
                except OSError as exc:
                    if time.monotonic() > deadline:
                        raise DaqError(f'{self.url}: cannot connect ({exc.strerror or exc})') from None
                    time.sleep(0.05)
            self._sock.settimeout(None)
            self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._send_hello()

    def _send_hello(self) -> None:
        # HELLO takes the next sequence number, so the receiver can count frames exactly.
        hello = dataclasses.replace(self.hello, sequence=self.sequence)
        self._raw(encode_hello(hello))
        self.sequence += 1
        self._last_hello = time.monotonic()

    def drop_connection(self) -> None:
        """Close the socket without BYE (what a cable pull or a crashed DAQ does); :meth:`connect` resumes."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def close(self) -> None:
        """Send BYE (each channel's final index) and close."""
        if self.closed:
            return
        self.closed = True
        if self._sock is not None:
            try:
                self._raw(encode_bye(self.session_id, self.sequence, self.next_index))
                self.sequence += 1
                if self.scheme == 'tcp':
                    self._sock.shutdown(socket.SHUT_WR)
                    self._drain_reply(timeout=2.0)
            except (OSError, DaqError):
                pass
            finally:
                self._sock.close()
                self._sock = None

    def __enter__(self) -> DaqSender:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ sending
    def keepalive(self) -> None:
        """Tell the receiver the sender is alive while there is nothing to send."""
        self._raw(encode_keepalive(self.session_id, self.sequence))
        self.sequence += 1

    def skip(self, frames: int = 1) -> None:
        """Consume sequence numbers without sending (tests: a frame lost on the way)."""
        self.sequence += int(frames)

    def send(
        self,
        samples: np.ndarray | Mapping[str, np.ndarray],
        *,
        daq_time_ns: int | Mapping[str, int] | None = None,
        first_index: Mapping[str, int] | None = None,
        transmit: bool = True,
    ) -> int:
        """Send samples as one DATA frame; returns the number of frames sent.

        Parameters
        ----------
        samples : ndarray or mapping
            ``(n_samples, n_channels)`` array for every channel (same rate), a 1-D array
            for a single-channel stream, or ``{name: 1-D array}`` for some channels.
        daq_time_ns : int or mapping, optional
            DAQ clock time of each channel's first sample here, ns since the epoch.
        first_index : mapping, optional
            Override the sample index of a channel's first sample (default: continues).
        transmit : bool
            False counts the samples and sequence number but sends nothing (tests: a lost frame).
        """
        items = self._items(samples)
        if self.scheme == 'udp' and time.monotonic() - self._last_hello > self.hello_interval:
            self._send_hello()
        times = daq_time_ns if isinstance(daq_time_ns, Mapping) else {}
        sections = []
        for k, arr in items:
            name = self.channels[k].name
            if first_index and name in first_index:
                self.next_index[k] = int(first_index[name])
            t = times.get(name, NO_TIME) if times else (NO_TIME if daq_time_ns is None else int(daq_time_ns))
            sections.append(Section(channel=k, first_index=self.next_index[k], raw=arr, daq_time_ns=t))
            self.next_index[k] += arr.size
        frames = self._split(sections)
        for secs in frames:
            data = encode_data(self.session_id, self.sequence, secs, self.channels)
            self.sequence += 1
            if transmit:
                self._raw(data)
        return len(frames)

    def _items(self, samples: np.ndarray | Mapping[str, np.ndarray]) -> list[tuple[int, np.ndarray]]:
        if isinstance(samples, Mapping):
            out = []
            for name, arr in samples.items():
                if name not in self._names:
                    raise DaqError(
                        f'{self.url}: no channel {name!r} in this stream ({", ".join(self._names)})'
                    )
                out.append((self._names[name], np.asarray(arr).reshape(-1)))
            return out
        arr = np.asarray(samples)
        if arr.ndim == 1 and len(self.channels) == 1:
            return [(0, arr)]
        if arr.ndim != 2 or arr.shape[1] != len(self.channels):
            raise DaqError(f'{self.url}: samples of shape {arr.shape}, expected (n, {len(self.channels)})')
        rates = {c.sample_rate for c in self.channels}
        if len(rates) > 1:
            raise DaqError(f'{self.url}: channels have different rates; send a mapping name -> array')
        return [(k, arr[:, k]) for k in range(arr.shape[1])]

    def _split(self, sections: list[Section]) -> list[list[Section]]:
        """UDP: cut the sections in time so that each datagram fits ``max_datagram``."""
        if self.scheme != 'udp':
            return [sections]
        per_sample = sum(self.channels[s.channel].np_dtype.itemsize for s in sections)
        overhead = HEADER_SIZE + 4 + 24 * len(sections)
        n = max(s.raw.size for s in sections)
        fit = (self.max_datagram - overhead) // max(per_sample, 1)
        if fit < 1:
            raise DaqError(f'{self.url}: {len(sections)} channels do not fit one datagram')
        if n <= fit:
            return [sections]
        if len({s.raw.size for s in sections}) > 1:
            raise DaqError(
                f'{self.url}: a frame of {n} samples per channel exceeds one UDP datagram '
                f'({fit} fit); send fewer samples per call'
            )
        out = []
        for start in range(0, n, fit):
            piece = []
            for s in sections:
                t = s.daq_time_ns
                if t != NO_TIME:
                    t += round(start * 1e9 / self.channels[s.channel].sample_rate)
                piece.append(Section(s.channel, s.first_index + start, s.raw[start : start + fit], t))
            out.append(piece)
        return out

    def send_bytes(self, data: bytes) -> None:
        """Send raw bytes (tests: garbage, damaged frames)."""
        self._raw(data)

    def _raw(self, data: bytes) -> None:
        if self._sock is None:
            raise DaqError(f'{self.url}: not connected')
        try:
            if self.scheme == 'udp':
                self._sock.send(data)
            else:
                self._check_reply()
                self._sock.sendall(data)
        except (BrokenPipeError, ConnectionResetError, ConnectionRefusedError) as exc:
            msg = self._drain_reply(timeout=0.5)
            raise DaqError(
                f'{self.url}: receiver '
                + (f'refused: {msg}' if msg else f'closed the connection ({exc.strerror})')
            ) from None
        self.frames_sent += 1
        self.bytes_sent += len(data)

    def _check_reply(self) -> None:
        """TCP: the receiver only ever writes an ERROR frame before closing; raise it."""
        ready, _, _ = select.select([self._sock], [], [], 0)
        if ready:
            msg = self._drain_reply(timeout=0.5)
            raise DaqError(f'{self.url}: receiver ' + (f'refused: {msg}' if msg else 'closed the connection'))

    def _drain_reply(self, timeout: float) -> str:
        sock = self._sock
        if sock is None or self.scheme != 'tcp':
            return ''
        sock.settimeout(timeout)

        def exact(n: int, _boundary: bool = True) -> bytes:
            buf = b''
            while len(buf) < n:
                part = sock.recv(n - len(buf))
                if not part:
                    raise EOFError
                buf += part
            return buf

        try:
            frame = read_frame(exact, None)
        except (OSError, EOFError, DaqProtocolError, struct.error):
            return ''
        finally:
            with contextlib.suppress(OSError):
                sock.settimeout(None)
        return frame.message if isinstance(frame, ErrorFrame) else ''
