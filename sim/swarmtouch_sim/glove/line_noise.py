"""What a noisy radio or a second host puts on the glove's line: random bytes, and well-formed
frames from a peer built from another spec (good CRC, foreign schema hash)."""

from __future__ import annotations

import random
import struct

from swarmtouch import protocol


def foreign_frame(schema_hash: int, seq: int = 0) -> bytes:
    """A well-formed frame (good CRC) from a peer built from another spec: a Play of pattern 1.

    The firmware answers it with its Identity, which the host must not take for a restart.
    """
    body = struct.pack("<IBB", schema_hash, seq, protocol.Play.MSG_ID) + bytes((1, 1, 0))
    return b"\x00" + protocol.cobs_encode(body + struct.pack("<H", protocol.crc16(body))) + b"\x00"


def line_noise(n_bytes: int, seed: int = 0, foreign_every: int = 256) -> bytes:
    """``n_bytes`` of random bytes with a foreign-schema frame (schema 0xDEADBEEF) every
    ``foreign_every`` bytes, ending on a frame delimiter so the next real frame is read whole."""
    rng = random.Random(seed)
    out = bytearray()
    while len(out) < n_bytes:
        out += bytes(rng.randrange(256) for _ in range(min(foreign_every, n_bytes - len(out))))
        out += foreign_frame(0xDEADBEEF, seq=len(out) & 0xFF)
    return bytes(out) + b"\x00"
