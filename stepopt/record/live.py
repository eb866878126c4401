"""The live view: every message a :class:`~stepopt.record.writer.Recorder` logs, also streamed to a viewer.

:class:`LiveSink` runs foxglove-sdk's WebSocket server (an optional dependency: ``pip install
'stepopt[live]'``; imported here, when a sink is made, never when this module is imported) on
its own :class:`foxglove.Context`, and a recorder given the sink (``Recorder(..., live=sink)``)
hands it each message as it encodes it: the same topic, the same bundled JSON schema and the
same JSON bytes as the MCAP file gets, with the same ``log_time``. Channels are made lazily,
one per topic, on its first message.

Topics sent once or on a change only (the robot's drawing, the obstacles, the latest plan's
footsteps: :data:`LATCHED`) would be missed by a viewer that connects later, the SDK keeping no
message: the sink keeps the last message of each and sends it again when a viewer subscribes
(to every subscriber of that channel: the entities are replaced by themselves).

A live view must never break the recording: a failing ``log`` is counted and logged once,
never raised. ``channel.log`` does not block (the SDK queues the frame for each subscribed
client and drops the oldest data message of a client that cannot keep up); with no viewer
subscribed to a topic it costs almost nothing.

The server speaks the ``foxglove.sdk.v1`` (and ``foxglove.sdk.v1.1``) WebSocket subprotocol
and refuses ``foxglove.websocket.v1`` (HTTP 400; foxglove-sdk 0.30).
"""

from __future__ import annotations

import logging
import threading
from typing import Any

from stepopt.record import topics as T
from stepopt.record.errors import RecordingError
from stepopt.record.schemas import MESSAGE_ENCODING, SCHEMA_ENCODING
from stepopt.record.topics import Topic

log = logging.getLogger("stepopt.record.live")

DEFAULT_PORT = 8765
"""The port of Foxglove's WebSocket connection dialog."""
INSTALL_HINT = "pip install 'stepopt[live]'"
"""How to get the optional dependency."""
LATCHED = frozenset({T.ROBOT_LINKS.name, T.OBSTACLES.name, T.FOOTSTEPS.name})
"""Topics whose last message is the current state: sent again to a viewer that subscribes."""


class LiveUnavailableError(RecordingError):
    """foxglove-sdk is not installed (or cannot be imported)."""


def import_foxglove() -> Any:
    """The ``foxglove`` module (foxglove-sdk).

    Raises:
        LiveUnavailableError: it is not installed.
    """
    try:
        import foxglove
    except ImportError as e:
        raise LiveUnavailableError(
            f"the live view needs foxglove-sdk, which is not installed ({e}); {INSTALL_HINT}"
        ) from None
    return foxglove


class LiveSink:
    """A foxglove-sdk WebSocket server bound to ``host`` (loopback by default), fed by a recorder.

    Args:
        host: Address to bind; ``127.0.0.1`` keeps the view on this machine.
        port: TCP port (0: a free one; :attr:`port` says which).
        name: The server name viewers show.

    Attributes:
        logged: Messages handed to the server. failed: Messages that raised (logged once).

    Raises:
        LiveUnavailableError: foxglove-sdk is not installed.
        RecordingError: the server cannot start (the port is taken, ...).
    """

    def __init__(self, host: str = "127.0.0.1", port: int = DEFAULT_PORT, name: str = "stepopt") -> None:
        fg = import_foxglove()
        self._fg = fg
        self._context = fg.Context()
        self._last: dict[str, tuple[bytes, int]] = {}  # latched topic -> its last message and log time
        self._channels: dict[str, Any] = {}
        self._lock = threading.Lock()
        self._closed = False
        sink = self

        listener_base: Any = fg.websocket.ServerListener

        class Listener(listener_base):
            def on_subscribe(self, client: Any, channel: Any) -> None:
                sink._resend(channel.topic)

        try:
            self._server = fg.start_server(
                name=name, host=host, port=port, context=self._context, server_listener=Listener()
            )
        except Exception as e:  # the SDK raises RuntimeError for a port in use
            raise RecordingError(f"cannot start the live view on {host}:{port}: {e}; choose another port") from None
        self.host = host
        self.logged = 0
        self.failed = 0

    @property
    def port(self) -> int:
        """The port the server listens on."""
        return int(self._server.port)

    @property
    def url(self) -> str:
        """``ws://host:port``, what a viewer's WebSocket connection takes."""
        return f"ws://{self.host}:{self.port}"

    def _channel(self, topic: Topic, schema: bytes) -> Any:
        with self._lock:
            channel = self._channels.get(topic.name)
            if channel is None:
                fg = self._fg
                channel = self._channels[topic.name] = fg.Channel(
                    topic.name,
                    message_encoding=MESSAGE_ENCODING,
                    schema=fg.Schema(name=topic.schema, encoding=SCHEMA_ENCODING, data=schema),
                    context=self._context,
                )
            return channel

    def log(self, topic: Topic, schema: bytes, data: bytes, log_time_ns: int) -> None:
        """Stream one encoded message (``schema``: the bundled schema of ``topic``); never raises."""
        if self._closed:
            return
        try:
            channel = self._channels.get(topic.name) or self._channel(topic, schema)
            channel.log(data, log_time=log_time_ns)
            self.logged += 1
            if topic.name in LATCHED:
                self._last[topic.name] = (data, log_time_ns)
        except Exception:
            self.failed += 1
            if self.failed == 1:
                log.exception("live view: cannot stream a message on %s (further failures are not logged)", topic.name)

    def _resend(self, topic: str) -> None:
        """A viewer subscribed to ``topic`` (the server's thread): its last message again if it is latched."""
        try:
            last = self._last.get(topic)
            channel = self._channels.get(topic)
            if last is not None and channel is not None and not self._closed:
                channel.log(last[0], log_time=last[1])
        except Exception:
            log.exception("live view: cannot send %s again to a new viewer", topic)

    def close(self) -> None:
        """Stop the server (viewers are disconnected). Idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            with self._lock:
                for channel in self._channels.values():
                    channel.close()
            self._server.stop()
        except Exception:
            log.exception("live view: stopping the server failed")

    def __enter__(self) -> LiveSink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["DEFAULT_PORT", "INSTALL_HINT", "LATCHED", "LiveSink", "LiveUnavailableError", "import_foxglove"]
