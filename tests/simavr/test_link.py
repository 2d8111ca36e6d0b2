"""The real binary's link handling in simavr: garbage, broken frames, and the status reply."""

from __future__ import annotations

import random

import pytest

from swarmtouch import protocol

from tests.simavr.frames import raw_frame
from swarmtouch_sim import simavr_glove
from swarmtouch_sim.glove_scenarios import BOOT_MS, PlayedPattern, pattern_edge_errors
from swarmtouch_sim.pattern_timeline import pattern_duration_ms
from tests.simavr.timing import EDGE_TOLERANCE_MS, assert_edges_within_tolerance

REPLY_WITHIN_MS = 5.0


@pytest.fixture(scope="module")
def garbage_session(artifacts):
    """400 random bytes (zeros included), then a valid Play of EI right behind them."""
    rng = random.Random(20181120)
    script = simavr_glove.GloveScript()
    garbage = script.send_raw(BOOT_MS, bytes(rng.randrange(256) for _ in range(400)), "garbage")
    pattern = protocol.BUILTIN_PATTERNS["EI"]
    play = script.send(BOOT_MS, protocol.Play(pattern=pattern.id, repeat=1, priority=1))  # goes out right after
    end_ms = BOOT_MS + 80.0 + pattern_duration_ms(pattern.steps)
    script.heartbeats(BOOT_MS + protocol.HEARTBEAT_PERIOD_MS, end_ms)
    status = script.send(end_ms, protocol.GetStatus())
    run = simavr_glove.run_glove(script, end_ms + 20.0, artifacts=artifacts)
    return run, garbage, PlayedPattern(pattern, play, end_ms), status


def test_garbage_burst_then_valid_play_still_plays_it(garbage_session):
    run, garbage, played, _ = garbage_session
    assert run.arrival(played.play).first_us > run.arrival(garbage).last_us
    assert_edges_within_tolerance(pattern_edge_errors(run, played), "EI after garbage")


def test_garbage_is_counted_and_the_play_is_acked(garbage_session):
    run, _, played, status_request = garbage_session
    window = (played.play.due_ms, played.window_end_ms)
    assert [m for _, m in run.messages(protocol.Ack, *window)] == [protocol.Ack(seq=played.play.seq, msg_id=protocol.Play.MSG_ID)]
    (_, status), = run.messages(protocol.Status, status_request.due_ms)
    drops = status.bad_cobs + status.bad_length + status.oversize + status.bad_crc + status.bad_schema + status.unknown_id
    assert drops > 0
    status_arrived_us = run.arrival(status_request).last_us
    good_before = [a for a in run.arrivals if a.transmission.message is not None and a.last_us < status_arrived_us]
    assert status.frames_ok == len(good_before)  # the GetStatus itself is counted after its reply
    assert status.pattern == protocol.PatternId.NONE and status.watchdog_stops == 0


@pytest.fixture(scope="module")
def status_session(artifacts):
    """One good frame, one of each kind of broken frame, then GetStatus."""
    script = simavr_glove.GloveScript()
    sent = {
        "good": script.send(BOOT_MS, protocol.Heartbeat()),
        "bad_crc": script.send_raw(BOOT_MS + 10, raw_frame(protocol.Heartbeat.MSG_ID, seq=1, crc_xor=0x0101), "bad crc"),
        "foreign": script.send_raw(BOOT_MS + 20, raw_frame(protocol.Heartbeat.MSG_ID, seq=2, schema=0x12345678), "foreign schema"),
        "unknown": script.send_raw(BOOT_MS + 30, raw_frame(0x7E, seq=3), "unknown id"),
        "short": script.send_raw(BOOT_MS + 40, b"\x00\x02\x01\x00", "short frame"),
    }
    sent["status"] = script.send(BOOT_MS + 50, protocol.GetStatus())
    run = simavr_glove.run_glove(script, BOOT_MS + 80, artifacts=artifacts)
    return run, sent


def _reply_to(run, transmission, cls):
    arrived_ms = run.arrival(transmission).last_ms
    replies = run.messages(cls, arrived_ms, arrived_ms + REPLY_WITHIN_MS)
    assert len(replies) == 1, f"expected one {cls.__name__} within {REPLY_WITHIN_MS} ms of {transmission.label}, got {replies}"
    return replies[0][1]


def test_status_request_is_answered_with_schema_hash_and_counters(status_session):
    run, sent = status_session
    status = _reply_to(run, sent["status"], protocol.Status)
    assert status.schema_hash == protocol.SCHEMA_HASH
    assert (status.fw_major, status.fw_minor, status.fw_patch) == protocol.FIRMWARE_VERSION
    assert abs(status.uptime_ms - run.arrival(sent["status"]).last_ms) <= EDGE_TOLERANCE_MS
    counters = {name: getattr(status, name) for name in (
        "frames_ok", "bad_cobs", "bad_length", "oversize", "bad_crc", "bad_schema", "unknown_id", "nacks", "watchdog_stops")}
    assert counters == {
        "frames_ok": 1, "bad_cobs": 0, "bad_length": 1, "oversize": 0, "bad_crc": 1, "bad_schema": 1,
        "unknown_id": 1, "nacks": 1, "watchdog_stops": 0,
    }
    assert status.pattern == protocol.PatternId.NONE
    assert status.calibration_source == protocol.CalibrationSource.DEFAULTS  # simavr's EEPROM is blank


def test_foreign_schema_frame_is_answered_with_identity(status_session):
    run, sent = status_session
    identity = _reply_to(run, sent["foreign"], protocol.Identity)
    assert identity.schema_hash == protocol.SCHEMA_HASH
    assert identity.protocol_version == protocol.PROTOCOL_VERSION


def test_unknown_message_is_nacked_with_its_seq(status_session):
    run, sent = status_session
    nack = _reply_to(run, sent["unknown"], protocol.Nack)
    assert nack == protocol.Nack(seq=3, msg_id=0x7E, reason=protocol.NackReason.UNKNOWN_MESSAGE)


def test_broken_frames_get_no_other_reply(status_session):
    run, sent = status_session
    for name in ("good", "bad_crc", "short"):
        arrived_ms = run.arrival(sent[name]).last_ms
        assert run.messages(object, arrived_ms, arrived_ms + REPLY_WITHIN_MS) == [], f"{name} got a reply"


def test_power_up_is_announced_with_boot_and_no_identity(status_session):
    run, sent = status_session
    before_first_frame_ms = run.arrival(sent["good"]).first_us / 1000.0
    assert [m for _, m in run.messages(object, 0.0, before_first_frame_ms)] == [protocol.Boot()]
    assert len(run.messages(protocol.Boot)) == 1  # the foreign-schema frame got an Identity, never a Boot


@pytest.mark.parametrize("avcc_mv", [4750, 3600])
def test_status_reports_the_supply_the_adc_measures(artifacts, avcc_mv):
    """The harness feeds AVcc to simavr's ADC; the firmware reads the 1.1 V bandgap against it."""
    script = simavr_glove.GloveScript()
    request = script.send(BOOT_MS + 20, protocol.GetStatus())
    run = simavr_glove.run_glove(script, BOOT_MS + 50, artifacts=artifacts, extra_args=["--avcc-mv", str(avcc_mv)])
    status = _reply_to(run, request, protocol.Status)
    # ADC = 1100 * 1023 / AVcc (simavr scales by 1023), truncated: the firmware's 1126400 / ADC is
    # then within one count of the right answer, one count being about AVcc / ADC millivolts.
    count = 1100 * 1023 // avcc_mv
    one_count_mv = avcc_mv / count
    assert abs(status.supply_mv - avcc_mv) <= 1.5 * one_count_mv, (status.supply_mv, avcc_mv)
