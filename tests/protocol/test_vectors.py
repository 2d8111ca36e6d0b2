"""The generated Python protocol against protocol/vectors.json and an independent reference."""

from __future__ import annotations

import binascii
import dataclasses
import json
import struct
from pathlib import Path

import pytest

from swarmtouch import protocol

VECTORS = json.loads((Path(__file__).resolve().parents[2] / "protocol" / "vectors.json").read_text())


def _build(cls, fields: dict):
    """Rebuild a message from the vector's JSON fields (nested structs and arrays included)."""
    types = {f.name: str(f.type) for f in dataclasses.fields(cls)}
    values = {}
    for name, value in fields.items():
        annotation = types[name]
        if isinstance(value, list):
            element = annotation.removeprefix("tuple[").split(",")[0]
            struct_cls = getattr(protocol, element, None)
            value = tuple(_build(struct_cls, v) if isinstance(v, dict) else v for v in value)
        values[name] = value
    return cls(**values)


@pytest.mark.parametrize("vector", VECTORS["valid"], ids=[v["name"] for v in VECTORS["valid"]])
def test_valid_vector_decodes_to_its_fields_and_reencodes_byte_for_byte(vector):
    wire = bytes.fromhex(vector["hex"])
    frame = protocol.decode_frame(wire[1:-1])
    expected = _build(protocol.MESSAGES_BY_NAME[vector["message"]], vector["fields"])
    assert frame.message == expected
    assert frame.seq == vector["seq"]
    assert protocol.encode_frame(frame.message, frame.seq) == wire


@pytest.mark.parametrize("vector", VECTORS["invalid"], ids=[v["name"] for v in VECTORS["invalid"]])
def test_invalid_vector_is_dropped_for_its_reason(vector):
    decoder = protocol.FrameDecoder()
    events = decoder.feed(bytes.fromhex(vector["hex"]))
    assert len(events) == 1
    assert isinstance(events[0], protocol.Dropped)
    assert events[0].reason.name == vector["error"]
    assert decoder.counters[vector["error"].lower()] == 1
    assert decoder.counters["ok"] == 0


def test_stream_vector_yields_the_recorded_events():
    stream = VECTORS["streams"][0]
    events = protocol.FrameDecoder().feed(bytes.fromhex(stream["hex"]))
    names = [e.message.__class__.__name__ if isinstance(e, protocol.Frame) else e.reason.name for e in events]
    assert names == stream["events"]
    assert sum(isinstance(e, protocol.Frame) for e in events) == 2


def _reference_cobs(data: bytes) -> bytes:
    """Textbook COBS, written independently of the generated encoder."""
    out, start = bytearray(), 0
    while True:
        chunk_end = data.find(0, start)
        chunk = data[start:] if chunk_end < 0 else data[start:chunk_end]
        while len(chunk) >= 254:
            out += bytes([255]) + chunk[:254]
            chunk = chunk[254:]
        out += bytes([len(chunk) + 1]) + chunk
        if chunk_end < 0:
            return bytes(out)
        start = chunk_end + 1


def test_play_frame_matches_a_hand_built_reference_frame():
    body = struct.pack("<IBBBBB", protocol.SCHEMA_HASH, 3, 0x10, 1, 0, 5)
    raw = body + struct.pack("<H", binascii.crc_hqx(body, 0xFFFF))
    assert protocol.encode_frame(protocol.Play(pattern=1, repeat=0, priority=5), 3) == b"\0" + _reference_cobs(raw) + b"\0"


def test_crc_is_ccitt_false():
    assert protocol.crc16(b"123456789") == 0x29B1


def test_foreign_schema_drop_reports_the_peers_hash():
    frame = bytearray(protocol.encode_frame(protocol.Heartbeat(), 0))
    raw = bytearray(protocol.cobs_decode(bytes(frame[1:-1])))
    raw[0:4] = struct.pack("<I", 0x12345678)
    raw[-2:] = struct.pack("<H", protocol.crc16(bytes(raw[:-2])))
    (event,) = protocol.FrameDecoder().feed(b"\0" + protocol.cobs_encode(bytes(raw)) + b"\0")
    assert event.reason == protocol.DropReason.BAD_SCHEMA
    assert event.peer_schema_hash == 0x12345678


def test_universal_identity_decodes_whatever_the_schema():
    identity = protocol.Identity(schema_hash=0xDEADBEEF, protocol_version=9, fw_major=2, fw_minor=0, fw_patch=1)
    frame = protocol.decode_frame(protocol.encode_frame(identity, 1)[1:-1])
    assert frame.schema_hash == protocol.UNIVERSAL_SCHEMA_HASH
    assert frame.message == identity


@pytest.mark.parametrize(
    "message, match",
    [
        (protocol.Play(pattern=256), r"Play\.pattern = 256 does not fit u8"),
        (protocol.Ping(nonce=-1), r"Ping\.nonce = -1 does not fit u32"),
        (protocol.DefinePattern(slot=0, steps=(protocol.Step(),) * (protocol.MAX_STEPS + 1)), r"at most 8 items"),
        (protocol.SetCalibration(duty=(1, 2, 3)), r"exactly 15 items"),
    ],
)
def test_encoding_an_out_of_range_field_names_the_field(message, match):
    with pytest.raises(ValueError, match=match):
        protocol.encode_frame(message, 0)


def test_largest_frame_fits_the_unos_ram_comfortably():
    assert protocol.MAX_ENCODED_FRAME_BYTES + 2 <= 128
