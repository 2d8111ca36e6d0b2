"""GloveLink's commands, queries, counters and events against the firmware (serial, stepped clock)."""

from __future__ import annotations

import time

import pytest

from swarmtouch import protocol
from swarmtouch.links.glove.link import GloveLink, GloveQueryError, LinkState
from swarmtouch.links.glove.commands import Outcome
from swarmtouch.links.glove.config import parse_glove_config
from swarmtouch.links.glove.patterns import custom_pattern_id

from tests.glove_link.glove_helpers import expected_timeline, run_fed, serial_settings, timeline, wait_until


@pytest.fixture
def link(stepped_glove, make_link):
    return make_link(serial_settings(stepped_glove.port))


def test_connect_reports_the_gloves_identity(stepped_glove, make_link):
    link = make_link(serial_settings(stepped_glove.port), connect=False)
    identity = link.connect()
    assert (identity.schema_hash, identity.protocol_version) == (protocol.SCHEMA_HASH, protocol.PROTOCOL_VERSION)
    assert (identity.fw_major, identity.fw_minor, identity.fw_patch) == protocol.FIRMWARE_VERSION
    assert link.state is LinkState.UP


def test_unknown_pattern_is_nacked_and_counted_by_reason(link):
    result = link.play(99).wait(5.0)
    assert result.outcome is Outcome.NACKED and result.nack_reason is protocol.NackReason.UNKNOWN_PATTERN
    assert link.play("custom2").wait(5.0).nack_reason is protocol.NackReason.EMPTY_SLOT
    assert dict(link.counters().nacks) == {"UNKNOWN_PATTERN": 1, "EMPTY_SLOT": 1}


def test_lower_priority_pattern_is_refused_while_higher_one_plays(link):
    assert link.play("ED", repeat=0, priority=200).wait(5.0).ok
    refused = link.play("CC", priority=100).wait(5.0)
    assert refused.nack_reason is protocol.NackReason.LOWER_PRIORITY
    assert link.play("CC", priority=200).wait(5.0).ok  # equal priority preempts
    status = link.status()
    assert (status.pattern, status.priority) == (protocol.PatternId.CC, 200)


def test_events_reach_the_callback_in_order(stepped_glove, make_link):
    events = []
    link = make_link(serial_settings(stepped_glove.port), on_event=events.append)
    link.play("CD", repeat=0).wait(5.0)
    link.play("EI", repeat=0).wait(5.0)
    link.stop().wait(5.0)
    wait_until(lambda: len(events) == 4, what="four events")
    assert [(e.kind, e.pattern) for e in events] == [
        (protocol.EventKind.STARTED, protocol.PatternId.CD), (protocol.EventKind.PREEMPTED, protocol.PatternId.CD),
        (protocol.EventKind.STARTED, protocol.PatternId.EI), (protocol.EventKind.STOPPED, protocol.PatternId.EI)]
    assert dict(link.counters().events) == {"STARTED": 2, "PREEMPTED": 1, "STOPPED": 1}


def test_custom_pattern_defined_then_played_follows_its_steps(link, stepped_glove):
    steps = (protocol.Step((0, 0, 3, 0, 0), 150, 50), protocol.Step((1, 1, 0, 1, 1), 120, 0))
    assert link.define_pattern(1, steps).wait(5.0).ok
    mark, t0 = stepped_glove.mark(), stepped_glove.now_ms()
    assert link.play(custom_pattern_id(1)).wait(5.0).ok
    run_fed(link, stepped_glove, 400)
    assert timeline(stepped_glove.motor_events(mark)) == expected_timeline(steps, t0)


def test_calibration_set_on_the_glove_reads_back_and_drives_the_motors(link, stepped_glove):
    duty = tuple(40 + i for i in range(15))
    assert link.set_calibration(duty).wait(5.0).ok
    calibration = link.get_calibration()
    assert calibration.duty == duty and calibration.source == protocol.CalibrationSource.HOST
    mark, t0 = stepped_glove.mark(), stepped_glove.now_ms()
    link.play("CD").wait(5.0)
    run_fed(link, stepped_glove, 100)
    # CD starts with thumb and little at "low": motor-major duty[motor * 3 + level - 1]
    assert timeline(stepped_glove.motor_events(mark)) == [(t0, 0, duty[0]), (t0, 4, duty[12])]


def test_test_motor_drives_one_motor_for_its_duration(link, stepped_glove):
    mark, t0 = stepped_glove.mark(), stepped_glove.now_ms()
    assert link.test_motor(3, 99, 250).wait(5.0).ok
    run_fed(link, stepped_glove, 300)
    assert timeline(stepped_glove.motor_events(mark)) == [(t0, 3, 99), (t0 + 250, 3, 0)]


def test_arguments_out_of_range_raise_in_the_caller_before_anything_is_sent(link):
    sent_before = link.counters().frames_sent_total
    with pytest.raises(ValueError, match="repeat"):
        link.play("EI", repeat=300)
    with pytest.raises(ValueError, match="unknown pattern"):
        link.play("XX")
    with pytest.raises(ValueError, match="custom slot"):
        link.define_pattern(9, ())
    with pytest.raises(ValueError, match="duty"):
        link.set_calibration((1, 2, 3))
    assert link.counters().frames_sent_total == sent_before


def test_ping_and_status_report_round_trip_and_glove_counters(link):
    rtt_s = link.ping()
    assert 0 < rtt_s < 5.0
    status = link.status()
    assert status.schema_hash == protocol.SCHEMA_HASH and status.frames_ok >= 2
    counters = link.counters()
    assert counters.frames_received["Pong"] >= 1 and counters.frames_received["Status"] == 1


def test_close_stops_the_motors_first(stepped_glove, make_link):
    link = make_link(serial_settings(stepped_glove.port))
    link.play("EC", repeat=0).wait(5.0)
    assert stepped_glove.duties() != (0,) * protocol.MOTOR_COUNT
    link.close()
    assert stepped_glove.duties() == (0,) * protocol.MOTOR_COUNT
    assert link.state is LinkState.CLOSED
    assert link.play("EC").wait(0).outcome is Outcome.CLOSED


def test_commands_before_connect_fail_at_once_with_a_hint(stepped_glove):
    link = GloveLink(parse_glove_config(serial_settings(stepped_glove.port)))
    result = link.play("EI").wait(0)
    assert result.outcome is Outcome.CLOSED and "connect()" in result.detail


def test_play_returns_immediately_while_the_glove_does_not_answer(stepped_glove, make_proxy, make_link):
    proxy = make_proxy(stepped_glove)
    link = make_link(serial_settings(proxy.port, reply_timeout_ms=1900, command_retries=0))
    proxy.cut()
    handles = []
    worst_s = 0.0
    for _ in range(50):
        start = time.perf_counter()
        handles.append(link.play("EI"))
        worst_s = max(worst_s, time.perf_counter() - start)
    assert worst_s < 0.05, f"play() blocked for {worst_s * 1000:.1f} ms"
    assert not handles[0].done()  # waiting for an Ack that cannot come
    proxy.restore()  # so closing gets its Stop acked instead of waiting a second for it


def test_commands_beyond_the_queue_limit_fail_at_once(stepped_glove, make_proxy, make_link):
    proxy = make_proxy(stepped_glove)
    link = make_link(serial_settings(proxy.port, reply_timeout_ms=1900, command_retries=0,
                                             max_queued_commands=4))
    proxy.cut()
    handles = [link.play("EI") for _ in range(8)]  # one in flight, four queued, three refused
    wait_until(lambda: sum(h.done() for h in handles) == 3, what="three refusals")
    assert [h.result.outcome for h in handles if h.done()] == [Outcome.QUEUE_FULL] * 3
    assert link.counters().drops["queue_full"] == 3


def test_query_without_answer_raises_with_the_reason(stepped_glove, make_proxy, make_link):
    proxy = make_proxy(stepped_glove)
    link = make_link(serial_settings(proxy.port, reply_timeout_ms=100, command_retries=1))
    proxy.cut()
    with pytest.raises(GloveQueryError, match="no reply after 2 attempts"):
        link.status()
    assert link.counters().retries >= 1 and link.counters().reply_timeouts == 1


def test_a_callback_that_raises_is_counted_and_the_link_goes_on(stepped_glove, make_link):
    def broken(event):
        raise RuntimeError("user code bug")

    link = make_link(serial_settings(stepped_glove.port), on_event=broken)
    link.play("CD").wait(5.0)
    wait_until(lambda: link.counters().callback_errors == 1, what="the callback error to be counted")
    assert link.play("EI").wait(5.0).ok
