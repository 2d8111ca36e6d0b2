"""What runtime and link hosts say to each other over Zenoh, and how their sessions are set up.

Messages are JSON objects (``{"op": ...}``): one per host per tick and kind is a few hundred
bytes for a dozen drones; encoding and decoding it costs tens of microseconds (bench/), far below
the per-packet cost of cflib, so a binary format would buy nothing measurable.

Keys: the runtime publishes to ``swarmtouch/link/NAME/down``, host NAME to ``swarmtouch/link/NAME/up``.
"""

from __future__ import annotations

import json
import socket
from typing import Any

PREFIX = "swarmtouch/link"

#: The runtime sends at least this often (a ping when it has nothing else to say) [s].
RUNTIME_HEARTBEAT_S = 0.1
#: A link host publishes its state (its heartbeat too) this often [s].
HOST_STATE_PERIOD_S = 0.05
#: A host with no runtime yet says hello this often [s].
HELLO_PERIOD_S = 0.2


def down_key(name: str) -> str:
    """Key of the runtime's messages to host ``name``."""
    return f"{PREFIX}/{name}/down"


def up_key(name: str) -> str:
    """Key of host ``name``'s messages to the runtime (``*`` for every host)."""
    return f"{PREFIX}/{name}/up"


def encode(message: dict[str, Any]) -> bytes:
    """One message as bytes (compact JSON; NaN travels as JSON's ``NaN``)."""
    return json.dumps(message, separators=(",", ":")).encode()


def decode(payload: bytes) -> dict[str, Any]:
    """The message in ``payload``; raises ValueError on anything but a JSON object with an ``op``."""
    message = json.loads(payload)
    if not isinstance(message, dict) or "op" not in message:
        raise ValueError(f"not a link message: {payload[:80]!r}")
    return message


def session_config(*, listen: list[str] | None = None, connect: list[str] | None = None) -> Any:
    """A Zenoh peer config that listens on / connects to the given endpoints only.

    Multicast scouting is off: runtimes (and parallel tests) on one network must not find each
    other's hosts; a host joins by the endpoint it is given.
    """
    import zenoh

    config = zenoh.Config()
    config.insert_json5("mode", '"peer"')
    config.insert_json5("scouting/multicast/enabled", "false")
    if listen:
        config.insert_json5("listen/endpoints", json.dumps(listen))
    if connect:
        config.insert_json5("connect/endpoints", json.dumps(connect))
    return config


def free_loopback_endpoint() -> str:
    """``tcp/127.0.0.1:PORT`` with a port free right now (for hosts on this machine and tests)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"
