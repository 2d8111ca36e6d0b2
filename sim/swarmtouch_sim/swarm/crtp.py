"""CRTP framing and the port/channel numbers the simulated firmware serves.

One UDP datagram carries one CRTP packet: a header byte ``port << 4 | 0b1100 | channel``
followed by at most 30 payload bytes (cflib's UDP driver, CrazySim).
"""

from __future__ import annotations

import math
import struct
from typing import NamedTuple

MAX_PAYLOAD = 30

PORT_CONSOLE = 0x0
PORT_PARAM = 0x2
PORT_COMMANDER = 0x3
PORT_MEM = 0x4
PORT_LOG = 0x5
PORT_LOCALIZATION = 0x6
PORT_GENERIC_SETPOINT = 0x7
PORT_HIGH_LEVEL = 0x8
PORT_SUPERVISOR = 0x9
PORT_PLATFORM = 0xD
PORT_LINK = 0xF

PORT_NAMES = {PORT_CONSOLE: "console", PORT_PARAM: "param", PORT_COMMANDER: "commander",
              PORT_MEM: "mem", PORT_LOG: "log", PORT_LOCALIZATION: "localization",
              PORT_GENERIC_SETPOINT: "setpoint", PORT_HIGH_LEVEL: "high-level",
              PORT_SUPERVISOR: "supervisor", PORT_PLATFORM: "platform", PORT_LINK: "link"}

# errno values the firmware answers with.
ENOENT, E2BIG, ENOEXEC, ENOMEM, EEXIST, EINVAL = 2, 7, 8, 12, 17, 22


class Packet(NamedTuple):
    """A decoded CRTP packet (immutable; a named tuple because one is built per received
    datagram, 16 000 a second at 100 drones, and a frozen dataclass costs 4x as much)."""

    port: int
    channel: int
    data: bytes

    @classmethod
    def decode(cls, raw: bytes) -> "Packet":
        """Split a datagram into header fields and payload."""
        if not raw:
            raise ValueError("empty datagram")
        header = raw[0]
        return cls((header >> 4) & 0x0F, header & 0x03, bytes(raw[1:]))

    def encode(self) -> bytes:
        """The datagram for this packet."""
        return encode(self.port, self.channel, self.data)


def encode(port: int, channel: int, data: bytes) -> bytes:
    """Build one datagram: header byte and payload (truncated to the CRTP maximum)."""
    return bytes([((port & 0x0F) << 4) | 0x0C | (channel & 0x03)]) + bytes(data[:MAX_PAYLOAD])


def yaw_deg_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Yaw (about world z, degrees) of a quaternion."""
    return math.degrees(math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def unpack(fmt: str, data: bytes) -> tuple:
    """``struct.unpack`` of the leading bytes; raises ``struct.error`` when too short."""
    return struct.unpack_from(fmt, data)
