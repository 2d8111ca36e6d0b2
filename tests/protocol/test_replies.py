"""The generated reply rules (spec: `reply` per request, `echo` on reply fields)."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from swarmtouch import protocol
from swarmtouch.protocol import (Ack, Calibration, GetCalibration, GetStatus, Heartbeat, Identify, Identity, Nack,
                                 Ping, Play, Pong, Status, Stop, is_reply)


def frame(message, seq: int = 0) -> protocol.Frame:
    return protocol.decode_frame(protocol.encode_frame(message, seq)[1:-1])


@given(seq=st.integers(0, 255), other=st.integers(0, 255))
def test_an_ack_answers_the_command_whose_seq_and_id_it_names(seq, other):
    assert is_reply(Play(1, 1, 0), seq, frame(Ack(seq, Play.MSG_ID), other))
    assert is_reply(Play(1, 1, 0), seq, frame(Nack(seq, Play.MSG_ID, 1)))
    assert is_reply(Play(1, 1, 0), seq, frame(Ack(other, Play.MSG_ID))) == (other == seq)
    assert not is_reply(Play(1, 1, 0), seq, frame(Ack(seq, Stop.MSG_ID)))  # an answer to another command


@given(nonce=st.integers(0, 2**32 - 1), other=st.integers(0, 2**32 - 1))
def test_a_pong_answers_the_ping_with_its_nonce(nonce, other):
    assert is_reply(Ping(nonce), 3, frame(Pong(other), 9)) == (nonce == other)


def test_queries_are_answered_by_their_reply_and_heartbeats_by_nothing():
    status = Status(*protocol.FIRMWARE_VERSION, protocol.SCHEMA_HASH)
    assert is_reply(GetStatus(), 0, frame(status))
    assert not is_reply(GetStatus(), 0, frame(Calibration()))
    assert is_reply(GetCalibration(), 0, frame(Calibration()))
    assert is_reply(Identify(), 0, frame(Identity(1, 1, 1, 0, 0)))
    assert not is_reply(Stop(), 0, frame(status))
    assert not any(is_reply(Heartbeat(), 0, frame(reply)) for reply in (Ack(0, 1), status, Pong(0)))
