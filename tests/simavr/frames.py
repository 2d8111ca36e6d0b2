"""Hand-made frames that are wrong in exactly one way, built from the protocol's own pieces."""

from __future__ import annotations

import struct

from swarmtouch import protocol

HEADER = struct.Struct("<IBB")  # schema hash, seq, msg id (the spec's frame header)


def raw_frame(msg_id: int, payload: bytes = b"", *, seq: int = 0, schema: int = protocol.SCHEMA_HASH, crc_xor: int = 0) -> bytes:
    """A delimited wire frame; ``crc_xor`` flips CRC bits to make it corrupt."""
    body = HEADER.pack(schema, seq, msg_id) + payload
    crc = protocol.crc16(body) ^ crc_xor
    return b"\x00" + protocol.cobs_encode(body + struct.pack("<H", crc)) + b"\x00"
