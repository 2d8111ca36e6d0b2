"""The live Foxglove stream: a ``foxglove-sdk`` WebSocket server with the run's channels and
two services, ``/land_all`` and ``/emergency_stop``.

Messages arrive already encoded (from the run log's writer thread, the same bytes that go to
``run.mcap``); channels are created on their first message, in a context of their own so
nothing else in the process logs to this server. Foxglove connects with "Open connection" ->
``ws://HOST:PORT``.
"""

from __future__ import annotations

import json
import threading
from typing import Callable

import foxglove
from foxglove import Channel, Context, Schema, Service, ServiceRequest

#: Foxglove's default port.
DEFAULT_PORT = 8765
LAND_SERVICE = "/land_all"
EMERGENCY_SERVICE = "/emergency_stop"
_EMPTY_SCHEMA = Schema(name="swarmtouch.Empty", encoding="jsonschema",
                       data=json.dumps({"type": "object", "properties": {}}).encode())
_REPLY_SCHEMA = Schema(name="swarmtouch.CommandReply", encoding="jsonschema", data=json.dumps(
    {"type": "object", "properties": {"ok": {"type": "boolean"}, "message": {"type": "string"}}}).encode())


class LiveServer:
    """Serves the run's channels over Foxglove's WebSocket protocol while flying.

    Parameters
    ----------
    host, port : str, int
        Where to listen (port 0 picks a free one; see :attr:`port`).
    on_land, on_emergency_stop : callable
        ``f()`` run when a client calls the service (from the server's thread); returns a
        one-line reply.
    """

    def __init__(self, host: str, port: int, *, on_land: Callable[[], str], on_emergency_stop: Callable[[], str]) -> None:
        self._context = Context()
        self._channels: dict[str, Channel] = {}
        self._lock = threading.Lock()
        services = [self._service(LAND_SERVICE, on_land), self._service(EMERGENCY_SERVICE, on_emergency_stop)]
        try:
            self._server = foxglove.start_server(name="SwarmTouch", host=host, port=port, context=self._context,
                                                 services=services, capabilities=[foxglove.Capability.Services],
                                                 supported_encodings=["json"])
        except RuntimeError as exc:  # foxglove.FoxgloveError: the port is taken, the address is not ours
            from swarmtouch.paramsets import ConfigError

            raise ConfigError(f"--foxglove: cannot serve on {host}:{port} ({exc}); give another port "
                              f"(--foxglove {port + 1 if port else DEFAULT_PORT + 1}, or 0 for any free one) "
                              "or a local address (--foxglove-host)") from None
        self.port = self._server.port

    @staticmethod
    def _service(name: str, action: Callable[[], str]) -> Service:
        def handler(request: ServiceRequest) -> bytes:
            return json.dumps({"ok": True, "message": action()}).encode()

        schema = foxglove.ServiceSchema(name=f"swarmtouch{name.replace('/', '.')}",
                                        request=foxglove.MessageSchema(encoding="json", schema=_EMPTY_SCHEMA),
                                        response=foxglove.MessageSchema(encoding="json", schema=_REPLY_SCHEMA))
        return Service(name, schema=schema, handler=handler)

    def log(self, topic: str, encoding: str, schema: tuple[str, str, bytes], data: bytes, log_time_ns: int) -> None:
        """Send one encoded message (its channel is advertised on first use)."""
        channel = self._channels.get(topic)
        if channel is None:
            with self._lock:
                name, schema_encoding, schema_data = schema
                channel = self._channels[topic] = Channel(
                    topic, schema=Schema(name=name, encoding=schema_encoding, data=schema_data),
                    message_encoding=encoding, context=self._context)
        channel.log(data, log_time=log_time_ns)

    def close(self) -> None:
        """Stop serving (clients see the server go away)."""
        self._server.stop()
