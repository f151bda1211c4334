"""Foxglove live view: serve ROS 2 CDR messages over the Foxglove WebSocket protocol.

The bookkeeping behind ``foxglove_bridge_node``: a ``foxglove-sdk`` WebSocket server with
one channel per ROS topic, advertised with message encoding ``cdr`` and schema encoding
``ros2msg`` (the full ``.msg`` text with every nested definition appended, in the format
rosbag2 and ``foxglove_bridge`` use), so the Foxglove app decodes the bytes exactly as it
does from ``foxglove_bridge``. Definitions come from
:func:`srm_stand.recorder.message_definition` (srm_interfaces from
:func:`srm_stand.bag_io.interface_definitions`, standard types from
``$AMENT_PREFIX_PATH/share/<pkg>/msg/``), the same text the recorder stores in its MCAP.

This module never imports rclpy: the node hands it serialized CDR bytes.
"""

from __future__ import annotations

import fnmatch
import ipaddress
import threading
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from srm_stand.errors import BridgeError, RecorderError
from srm_stand.recorder import message_definition
from srm_stand.topics import FOXGLOVE_TOPICS, TOPICS

__all__ = [
    'DEFAULT_PORT',
    'DEFAULT_TOPICS',
    'TOPIC_TYPES',
    'FoxgloveBridge',
    'check_host',
    'parse_topics',
    'schema_for',
    'topic_selected',
]

DEFAULT_PORT = 8765
#: Our topics and their types (:mod:`srm_stand.topics`, docs/topics.md). The node takes each
#: topic's type from the graph; this table documents the default selection and is what the
#: shipped layout uses.
TOPIC_TYPES: dict[str, str] = {name: TOPICS[name].type for name in FOXGLOVE_TOPICS}
#: Topics served by default: the stand, the analysis and the flight.
DEFAULT_TOPICS: tuple[str, ...] = tuple(TOPIC_TYPES)


def topic_selected(topic: str, patterns: Iterable[str]) -> bool:
    """True if ``topic`` equals one of ``patterns`` or matches it as an ``fnmatch`` glob (``/flight/*``)."""
    return any(topic == p or fnmatch.fnmatchcase(topic, p) for p in patterns)


def check_host(host: str) -> str:
    """Validate the bind address (an IP address or ``localhost``); returns it.

    Raises
    ------
    BridgeError
        Empty or not an address.
    """
    if host == 'localhost':
        return host
    try:
        ipaddress.ip_address(host)
    except ValueError:
        raise BridgeError(
            f'parameter host: {host!r} is not an IP address (e.g. 127.0.0.1 or 0.0.0.0)'
        ) from None
    return host


def schema_for(msgtype: str) -> Any:
    """``foxglove.Schema`` (name ``pkg/msg/Type``, encoding ``ros2msg``) of a ROS 2 message type.

    Raises
    ------
    BridgeError
        No definition text can be found for the type or one of its nested types.
    """
    import foxglove

    try:
        text = message_definition(msgtype)
    except RecorderError as exc:
        raise BridgeError(str(exc)) from None
    return foxglove.Schema(name=msgtype, encoding='ros2msg', data=text.encode())


class _Listener:
    """``foxglove.websocket.ServerListener``: counts client subscriptions per topic."""

    def __init__(self, bridge: FoxgloveBridge) -> None:
        self._bridge = bridge

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self._bridge._subscribed(channel.topic, +1)

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        self._bridge._subscribed(channel.topic, -1)


class FoxgloveBridge:
    """A Foxglove WebSocket server with one ``cdr``/``ros2msg`` channel per ROS topic.

    Parameters
    ----------
    host : str
        Bind address (default loopback only: the stand's data is not served to the network
        unless asked for).
    port : int
        TCP port; 0 picks a free one (see :attr:`port`).
    name : str
        Server name shown by the Foxglove app.
    message_backlog : int
        Messages buffered per client before the oldest is dropped (slow client).
    on_first_subscribe : callable, optional
        ``f(topic)`` called (from the server's thread) when a topic gets its first client
        subscription; the node uses it to re-deliver transient-local (latched) messages.

    Raises
    ------
    BridgeError
        Bad host or port, or the server cannot bind (port in use).
    """

    def __init__(
        self,
        *,
        host: str = '127.0.0.1',
        port: int = DEFAULT_PORT,
        name: str = 'srm-stand',
        message_backlog: int = 1024,
        on_first_subscribe: Callable[[str], None] | None = None,
    ) -> None:
        import foxglove

        check_host(host)
        if not 0 <= int(port) <= 65535:
            raise BridgeError(f'parameter port: must be in 0..65535, got {port}')
        if int(message_backlog) < 1:
            raise BridgeError(f'parameter message_backlog: must be >= 1, got {message_backlog}')
        self._lock = threading.Lock()
        self._subscribers: dict[str, int] = {}
        self._on_first_subscribe = on_first_subscribe
        self._channels: dict[str, tuple[str, Any]] = {}
        self._context = foxglove.Context()
        try:
            self._server = foxglove.start_server(
                name=name,
                host=host,
                port=int(port),
                context=self._context,
                server_listener=_Listener(self),
                supported_encodings=['cdr'],
                message_backlog_size=int(message_backlog),
            )
        except Exception as exc:  # the SDK raises RuntimeError/OSError-like errors from Rust
            raise BridgeError(f'parameter port: cannot serve on {host}:{port} ({exc})') from None
        self.host = host

    @property
    def port(self) -> int:
        """The TCP port the server listens on."""
        return int(self._server.port)

    @property
    def url(self) -> str:
        """``ws://host:port`` for the Foxglove app's "Foxglove WebSocket" connection."""
        return f'ws://{self.host}:{self.port}'

    @property
    def topics(self) -> dict[str, str]:
        """Advertised ``{topic: msgtype}``."""
        return {t: m for t, (m, _) in self._channels.items()}

    def advertise(self, topic: str, msgtype: str, *, metadata: dict[str, str] | None = None) -> None:
        """Advertise ``topic`` with the ``ros2msg`` schema of ``msgtype`` (no-op if already so).

        Raises
        ------
        BridgeError
            The type's definition is unknown.
        """
        import foxglove

        current = self._channels.get(topic)
        if current is not None:
            if current[0] == msgtype:
                return
            self.unadvertise(topic)
        schema = schema_for(msgtype)
        channel = foxglove.Channel(
            topic, schema=schema, message_encoding='cdr', context=self._context, metadata=dict(metadata or {})
        )
        self._channels[topic] = (msgtype, channel)

    def unadvertise(self, topic: str) -> None:
        """Remove ``topic``'s channel (clients see it disappear)."""
        entry = self._channels.pop(topic, None)
        if entry is not None:
            entry[1].close()
        with self._lock:
            self._subscribers.pop(topic, None)

    def has_subscribers(self, topic: str) -> bool:
        """True if at least one client is subscribed to ``topic``."""
        entry = self._channels.get(topic)
        return entry is not None and entry[1].has_sinks()

    def publish(self, topic: str, data: bytes, log_time_ns: int | None = None) -> bool:
        """Send one serialized CDR message to the clients subscribed to ``topic``.

        Returns False (and sends nothing) when the topic is not advertised or nobody listens.
        """
        entry = self._channels.get(topic)
        if entry is None or not entry[1].has_sinks():
            return False
        entry[1].log(bytes(data), log_time=log_time_ns)
        return True

    def subscriber_count(self, topic: str) -> int:
        """Client subscriptions to ``topic`` (as counted from the server's callbacks)."""
        with self._lock:
            return self._subscribers.get(topic, 0)

    def _subscribed(self, topic: str, delta: int) -> None:
        with self._lock:
            before = self._subscribers.get(topic, 0)
            self._subscribers[topic] = max(0, before + delta)
        if before == 0 and delta > 0 and self._on_first_subscribe is not None:
            self._on_first_subscribe(topic)

    def close(self) -> None:
        """Close every channel and stop the server (idempotent)."""
        for topic in list(self._channels):
            self.unadvertise(topic)
        server, self._server = getattr(self, '_server', None), None
        if server is not None:
            server.stop()

    def __enter__(self) -> FoxgloveBridge:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def parse_topics(values: Sequence[str]) -> list[str]:
    """Clean the ``topics`` parameter: drop empty entries; each must start with ``/``.

    Raises
    ------
    BridgeError
        Empty list, or an entry that is not an absolute topic name or glob.
    """
    topics = [v.strip() for v in values if v and v.strip()]
    if not topics:
        raise BridgeError('parameter topics: empty; name the topics (or globs such as /analysis/*) to serve')
    for t in topics:
        if not t.startswith('/'):
            raise BridgeError(f'parameter topics: {t!r} is not an absolute topic name (must start with /)')
    return topics
