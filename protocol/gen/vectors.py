"""Build the cross-language test vectors, and emit them as JSON and as doctest cases.

Valid vectors are encoded by the freshly generated Python module; the C++ tests must produce the
same bytes and decode them back to the same fields. Invalid vectors are built by hand so each
has one unambiguous reason to be dropped.
"""

from __future__ import annotations

import dataclasses
import json
import random
import struct
import types

from .model import SCALARS, FieldType, Spec

FLOAT_SAMPLES = (-2.5, 0.0, 1.25, 2.5)
# Bytes that stress COBS (0x00) and XBee API-mode-2 escaping (0x7E 0x7D 0x11 0x13).
AWKWARD_BYTES = (0x00, 0x7E, 0x7D, 0x11, 0x13, 0xFF)


def _scalar_value(name: str, mode: str, rng: random.Random):
    s = SCALARS[name]
    if s.is_float:
        return {"min": FLOAT_SAMPLES[0], "max": FLOAT_SAMPLES[-1]}.get(mode) or rng.choice(FLOAT_SAMPLES)
    if mode == "min":
        return int(s.minimum)
    if mode == "max":
        return int(s.maximum)
    raw = bytes(rng.choice(AWKWARD_BYTES) if rng.random() < 0.6 else rng.randrange(256) for _ in range(s.size))
    return struct.unpack("<" + s.struct_char, raw)[0]


def _value(ftype: FieldType, mode: str, rng: random.Random, gen: types.ModuleType, spec: Spec):
    def element():
        if ftype.element in SCALARS:
            return _scalar_value(ftype.element, mode, rng)
        fields = spec.struct(ftype.element).fields
        return getattr(gen, ftype.element)(**{f.name: _value(f.type, mode, rng, gen, spec) for f in fields})

    if ftype.kind == "array":
        return tuple(element() for _ in range(ftype.length))
    if ftype.kind == "vararray":
        count = {"min": 0, "max": ftype.length}.get(mode)
        if count is None:
            count = rng.randrange(1, ftype.length + 1)
        return tuple(element() for _ in range(count))
    return element()


def _plain(value):
    """A message or struct as JSON-ready data."""
    if dataclasses.is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def build(spec: Spec, gen: types.ModuleType) -> dict:
    """All vectors as a JSON-ready dict."""
    valid = []
    for m in spec.all_messages:
        for mode in ("min", "max", "mixed"):
            rng = random.Random(f"{m.name}/{mode}")
            cls = getattr(gen, m.name)
            message = cls(**{f.name: _value(f.type, mode, rng, gen, spec) for f in m.fields})
            seq = {"min": 0, "max": 255}.get(mode, rng.randrange(256))
            wire = gen.encode_frame(message, seq)
            valid.append({
                "name": f"{m.name}/{mode}", "message": m.name, "direction": m.direction,
                "universal": m.universal, "seq": seq, "fields": _plain(message), "hex": wire.hex(),
            })

    def raw_frame(schema: int, seq: int, msg_id: int, payload: bytes, crc_xor: int = 0) -> bytes:
        body = struct.pack("<IBB", schema, seq, msg_id) + payload
        return body + struct.pack("<H", gen.crc16(body) ^ crc_xor)

    def wire(raw: bytes) -> str:
        return (b"\x00" + gen.cobs_encode(raw) + b"\x00").hex()

    play = gen.MESSAGES_BY_NAME["Play"](pattern=1, repeat=2, priority=3)
    play_payload = gen.encode_payload(play)
    status = gen.MESSAGES_BY_NAME["Status"](fw_major=1, schema_hash=spec.schema_hash, uptime_ms=123456)
    status_raw = raw_frame(spec.schema_hash, 7, status.MSG_ID, gen.encode_payload(status))
    flipped = bytearray(raw_frame(spec.schema_hash, 1, play.MSG_ID, play_payload))
    flipped[7] ^= 0x04
    max_steps = spec.constants["max_steps"]
    step_bytes = bytes(spec.struct("Step").size)
    invalid = [
        ("crc_flipped", wire(raw_frame(spec.schema_hash, 1, play.MSG_ID, play_payload, crc_xor=0x0100)), "BAD_CRC", "to_glove"),
        ("payload_bit_flipped", wire(bytes(flipped)), "BAD_CRC", "to_glove"),
        ("truncated_by_five_bytes", wire(status_raw[:-5]), "BAD_CRC", "to_host"),
        ("shorter_than_a_frame", wire(b"\x01\x02\x03\x04\x05"), "BAD_LENGTH", "to_glove"),
        ("payload_too_short_for_play", wire(raw_frame(spec.schema_hash, 1, play.MSG_ID, play_payload[:-1])), "BAD_LENGTH", "to_glove"),
        ("payload_too_long_for_play", wire(raw_frame(spec.schema_hash, 1, play.MSG_ID, play_payload + b"\x00")), "BAD_LENGTH", "to_glove"),
        ("step_count_over_max", wire(raw_frame(spec.schema_hash, 1, 0x12, bytes([0, max_steps + 1]) + step_bytes)), "BAD_LENGTH", "to_glove"),
        ("cobs_block_past_end", "0005112200", "BAD_COBS", "to_glove"),
        ("oversize", "00" + "55" * (spec.max_encoded_frame_bytes + 1) + "00", "OVERSIZE", "to_glove"),
        ("foreign_schema", wire(raw_frame(spec.schema_hash ^ 0x5A5A0001, 1, play.MSG_ID, play_payload)), "BAD_SCHEMA", "to_glove"),
        ("unknown_message_id", wire(raw_frame(spec.schema_hash, 1, 0x7F, b"")), "UNKNOWN_ID", "to_glove"),
        ("unknown_universal_id", wire(raw_frame(0, 1, 0x55, b"")), "UNKNOWN_ID", "to_glove"),
    ]
    assert gen.MESSAGES_BY_ID[0x12].__name__ == "DefinePattern"
    assert 0x7F not in gen.MESSAGES_BY_ID and 0x55 not in gen.UNIVERSAL_BY_ID
    invalid_vectors = [{"name": n, "hex": h, "error": e, "direction": d} for n, h, e, d in invalid]
    for v in invalid_vectors:  # each must be dropped by the generated Python for its stated reason
        try:
            gen.decode_frame(bytes.fromhex(v["hex"])[1:-1])
        except gen.FrameError as exc:
            assert exc.reason.name == v["error"], f"vector {v['name']}: {exc.reason.name}, expected {v['error']}"
        else:
            raise AssertionError(f"vector {v['name']} decoded, expected {v['error']}")

    # A stream: garbage, a frame, a garbled frame, another frame, then half a frame.
    rng = random.Random("stream")
    garbage = bytes(rng.randrange(1, 256) for _ in range(40))
    first = bytes.fromhex(valid[0]["hex"])
    second = bytes.fromhex(valid[-1]["hex"])
    garbled = bytearray(bytes.fromhex(valid[3]["hex"]))
    garbled[len(garbled) // 2] ^= 0x20
    stream = garbage + first + bytes(garbled) + garbage[:7] + second + second[: len(second) // 2]
    decoder = gen.FrameDecoder()
    events = [e.message.__class__.__name__ if isinstance(e, gen.Frame) else e.reason.name for e in decoder.feed(stream)]

    return {
        "spec": f"protocol/{spec.source}",
        "schema_hash": f"0x{spec.schema_hash:08X}",
        "note": "Generated by protocol/generate.py. Wire frames are hex: 00 COBS(frame) 00.",
        "valid": valid,
        "invalid": invalid_vectors,
        "streams": [{"name": "garbage_frames_and_a_partial_tail", "hex": stream.hex(), "events": events}],
    }


def emit_json(vectors: dict) -> str:
    return json.dumps(vectors, indent=1) + "\n"


def _cpp_literal(value, element: str) -> str:
    s = SCALARS[element]
    if s.is_float:
        return f"{float(value)!r}f"
    if element == "i32" and value == -0x80000000:
        return "(-2147483647 - 1)"
    if element == "u32":
        return f"{value}UL"
    return str(value)


def _cpp_assign(target: str, ftype: FieldType, value, spec: Spec) -> list[str]:
    def element(t: str, v) -> list[str]:
        if ftype.element in SCALARS:
            return [f"{t} = {_cpp_literal(v, ftype.element)};"]
        lines = []
        for f in spec.struct(ftype.element).fields:
            lines += _cpp_assign(f"{t}.{f.name}", f.type, v[f.name], spec)
        return lines

    if ftype.kind == "array":
        return [line for i, v in enumerate(value) for line in element(f"{target}[{i}]", v)]
    if ftype.kind == "vararray":
        return [f"{target}_count = {len(value)};"] + [line for i, v in enumerate(value) for line in element(f"{target}[{i}]", v)]
    return element(target, value)


def _cpp_bytes(hex_text: str) -> str:
    data = bytes.fromhex(hex_text)
    return ", ".join(f"0x{b:02X}" for b in data)


def emit_cpp(spec: Spec, vectors: dict, banner: str) -> str:
    """Doctest cases for every vector; included by firmware/glove/test/test_protocol."""
    out = [f"// {line}".rstrip() for line in banner.splitlines()]
    out += ["// Expects check_valid_vector() and check_invalid_vector() in scope.", ""]
    messages = {m.name: m for m in spec.all_messages}
    for v in vectors["valid"]:
        m = messages[v["message"]]
        out += [f'TEST_CASE("protocol vector {v["name"]}") {{',
                f"  static const uint8_t wire[] = {{{_cpp_bytes(v['hex'])}}};",
                f"  {m.name} m;",
                "  memset(&m, 0, sizeof m);"]
        for f in m.fields:
            out += [f"  {line}" for line in _cpp_assign(f"m.{f.name}", f.type, v["fields"][f.name], spec)]
        out += [f"  check_valid_vector(m, {v['seq']}, wire, sizeof wire, Direction::{'ToGlove' if m.direction == 'to_glove' else 'ToHost'});",
                "}", ""]
    for v in vectors["invalid"]:
        out += [f'TEST_CASE("protocol vector invalid {v["name"]}") {{',
                f"  static const uint8_t wire[] = {{{_cpp_bytes(v['hex'])}}};",
                f"  check_invalid_vector(wire, sizeof wire, DropReason::{v['error']}, Direction::{'ToGlove' if v['direction'] == 'to_glove' else 'ToHost'});",
                "}", ""]
    return "\n".join(out)
