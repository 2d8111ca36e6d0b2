"""Property tests: any message round-trips; any byte stream is survived; frames are recovered."""

from __future__ import annotations

import struct

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.protocol.spec_model import SPEC, model
from swarmtouch import protocol


def _scalar(name: str) -> st.SearchStrategy:
    s = model.SCALARS[name]
    if s.is_float:
        return st.floats(width=32, allow_nan=False)
    return st.integers(int(s.minimum), int(s.maximum))


def _field(ftype: model.FieldType) -> st.SearchStrategy:
    if ftype.element in model.SCALARS:
        element = _scalar(ftype.element)
    else:
        struct_def = SPEC.struct(ftype.element)
        element = st.builds(getattr(protocol, ftype.element), **{f.name: _field(f.type) for f in struct_def.fields})
    if ftype.kind == "array":
        return st.tuples(*[element] * ftype.length)
    if ftype.kind == "vararray":
        return st.lists(element, max_size=ftype.length).map(tuple)
    return element


MESSAGES = st.one_of(
    [st.builds(getattr(protocol, m.name), **{f.name: _field(f.type) for f in m.fields}) for m in SPEC.all_messages]
)


@given(MESSAGES, st.integers(0, 255))
def test_any_message_round_trips(message, seq):
    wire = protocol.encode_frame(message, seq)
    assert 0 not in wire[1:-1]
    frame = protocol.decode_frame(wire[1:-1])
    assert frame.message == message
    assert frame.seq == seq


@given(st.binary(max_size=600))
def test_any_byte_stream_never_crashes_the_decoder(data):
    decoder = protocol.FrameDecoder()
    events = decoder.feed(data)
    assert sum(decoder.counters.values()) == len(events)


@settings(suppress_health_check=[HealthCheck.too_slow], max_examples=150)
@given(
    st.lists(st.tuples(st.binary(max_size=120), MESSAGES), min_size=1, max_size=6),
    st.binary(max_size=60),
    st.lists(st.integers(1, 64), min_size=1, max_size=20),
)
def test_every_valid_frame_embedded_in_garbage_is_recovered(parts, tail, chunk_sizes):
    stream = b"".join(garbage + protocol.encode_frame(message, i) for i, (garbage, message) in enumerate(parts)) + tail
    decoder = protocol.FrameDecoder()
    events, pos, k = [], 0, 0
    while pos < len(stream):  # arbitrary chunking must not matter
        size = chunk_sizes[k % len(chunk_sizes)]
        events += decoder.feed(stream[pos : pos + size])
        pos, k = pos + size, k + 1
    frames = [e for e in events if isinstance(e, protocol.Frame)]
    assert [(f.seq, f.message) for f in frames] == [(i, m) for i, (_, m) in enumerate(parts)]


@given(MESSAGES, st.integers(0, 255), st.data())
def test_any_single_byte_corruption_is_dropped_not_misread(message, seq, data):
    wire = bytearray(protocol.encode_frame(message, seq))
    raw = bytearray(protocol.cobs_decode(bytes(wire[1:-1])))
    index = data.draw(st.integers(0, len(raw) - 1))
    raw[index] ^= data.draw(st.integers(1, 255))
    events = protocol.FrameDecoder().feed(b"\0" + protocol.cobs_encode(bytes(raw)) + b"\0")
    assert len(events) == 1
    assert isinstance(events[0], protocol.Dropped)


def test_header_layout_is_little_endian_hash_seq_id():
    raw = protocol.cobs_decode(protocol.encode_frame(protocol.GetStatus(), 0x42)[1:-1])
    assert struct.unpack_from("<IBB", raw) == (protocol.SCHEMA_HASH, 0x42, protocol.GetStatus.MSG_ID)
