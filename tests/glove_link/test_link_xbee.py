"""The glove through digi-xbee and the XBee module emulator: escaping, fragmentation, delivery
failures, a radio out of range, a pulled USB cable, and misconfigured modules."""

from __future__ import annotations

import logging
import time

import pytest

from swarmtouch import protocol
from swarmtouch.links.glove.link import GloveConnectError, LinkState
from swarmtouch.links.glove.commands import Outcome
from swarmtouch.links.glove.patterns import custom_pattern_id
from swarmtouch_sim.glove.xbee_api import NEEDS_ESCAPE

from tests.glove_link.glove_helpers import FAST_LINK, GARBAGE, expected_timeline, run_fed, serial_settings, timeline, wait_until, xbee_settings

SPECIAL = sorted(NEEDS_ESCAPE)  # 0x11 0x13 0x7D 0x7E


def test_escaping_heavy_payloads_cross_api_mode_2_intact(stepped_glove, make_xbee, make_link):
    xbee = make_xbee(stepped_glove, api_mode=2)
    link = make_link(xbee_settings(xbee))
    duty = tuple(SPECIAL[i % 4] for i in range(15))
    assert link.set_calibration(duty, kick_ms=0x11).wait(5.0).ok
    assert link.get_calibration().duty == duty  # the reply escapes them again on the way back
    for nonce in (0x7E7D1113, 0x13117D7E, 0x7E7E7E7E):
        assert link.ping(nonce=nonce) > 0
    # Enough frames that the frame id and the length and checksum bytes take the special values too.
    for _ in range(140):
        link.ping(timeout_s=5.0)
    steps = (protocol.Step((3, 0, 2, 0, 1), 0x7D, 0x11), protocol.Step((0, 3, 0, 3, 0), 0x7E, 0x13))
    assert link.define_pattern(0, steps).wait(5.0).ok
    mark, t0 = stepped_glove.mark(), stepped_glove.now_ms()
    assert link.play("custom0").wait(5.0).ok
    run_fed(link, stepped_glove, 400)
    # kick_ms = 0x11: each pulse starts at full duty, then drops to its calibrated duty
    expected = []
    start = t0
    for step in steps:
        for motor, level in enumerate(step.levels):
            if level:
                expected += [(start, motor, 255), (start + 0x11, motor, duty[motor * 3 + level - 1]),
                             (start + step.duration_ms, motor, 0)]
        start += step.duration_ms + step.gap_ms
    assert timeline(stepped_glove.motor_events(mark)) == sorted(expected, key=lambda e: (e[0], e[1]))
    counters = xbee.counters()
    assert counters["escaped_bytes_from_host"] > 50 and counters["escaped_bytes_to_host"] > 50
    assert counters["bad_checksums"] == 0


def test_frame_longer_than_the_radio_payload_is_split_and_arrives_whole(stepped_glove, make_xbee, make_link):
    xbee = make_xbee(stepped_glove)
    link = make_link(xbee_settings(xbee))
    steps = tuple(protocol.Step((k % 4, 0, 0, 0, 3 - k % 4), 20 + k, 5) for k in range(protocol.MAX_STEPS))
    assert len(protocol.encode_frame(protocol.DefinePattern(3, steps), 0)) > xbee.max_payload_bytes
    assert link.define_pattern(3, steps).wait(5.0).ok
    mark, t0 = stepped_glove.mark(), stepped_glove.now_ms()
    assert link.play(custom_pattern_id(3)).wait(5.0).ok
    run_fed(link, stepped_glove, 400)
    assert timeline(stepped_glove.motor_events(mark)) == expected_timeline(steps, t0)
    assert link.counters().transport["frames_split"] == 1 and xbee.counters().get("payload_too_large", 0) == 0


def test_payload_larger_than_the_module_takes_is_reported_with_digis_status(stepped_glove, make_xbee, make_link):
    xbee = make_xbee(stepped_glove)
    link = make_link(xbee_settings(xbee, max_payload_bytes=120, delivery_retries=0))
    steps = (protocol.Step((3, 3, 3, 3, 3), 100, 100),) * protocol.MAX_STEPS
    result = link.define_pattern(0, steps).wait(5.0)
    assert result.outcome is Outcome.DELIVERY_FAILED and "Data payload too large" in result.detail


def test_delivery_failures_are_retried_and_counted(stepped_glove, make_xbee, make_link):
    xbee = make_xbee(stepped_glove)
    link = make_link(xbee_settings(xbee, delivery_retries=2))
    xbee.fail_next_transmits(2)
    assert link.play("ED").wait(5.0).ok
    transport = link.counters().transport
    assert transport["retries"] == 2 and transport["delivery_failures.Network ACK Failure"] == 2
    assert link.counters().delivery_failures == 0


def test_delivery_failure_beyond_the_retries_is_reported_and_the_next_command_goes_through(
        stepped_glove, make_xbee, make_link):
    xbee = make_xbee(stepped_glove)
    link = make_link(xbee_settings(xbee, delivery_retries=1))
    xbee.fail_next_transmits(2, status=0x25)  # route not found
    result = link.play("ED").wait(5.0)
    assert result.outcome is Outcome.DELIVERY_FAILED and "Route not found" in result.detail
    assert link.counters().delivery_failures == 1 and link.state is LinkState.UP
    assert link.play("ED").wait(5.0).ok
    assert link.status().pattern == protocol.PatternId.ED


def test_lossy_radio_still_delivers_every_command(stepped_glove, make_xbee, make_link):
    xbee = make_xbee(stepped_glove, seed=7)
    link = make_link(xbee_settings(xbee, reply_timeout_ms=100, command_retries=4))
    xbee.set_loss(0.05)
    results = [link.play(name).wait(10.0) for name in list(protocol.BUILTIN_PATTERNS) * 5]
    assert [r.outcome for r in results] == [Outcome.ACKED] * len(results)
    assert xbee.counters()["delivery_failures"] + xbee.counters().get("packets_lost_from_glove", 0) > 0


def test_radio_out_of_range_is_reported_the_glove_stops_and_the_link_comes_back(real_glove, make_xbee, make_link):
    lost, restored = [], []
    xbee = make_xbee(real_glove)
    link = make_link(xbee_settings(xbee, **FAST_LINK), on_link_lost=lost.append, on_link_restored=restored.append)
    assert link.play("CC", repeat=0).wait(5.0).ok
    xbee.set_link_down(True)
    wait_until(lambda: lost, what="on_link_lost")
    assert link.state is LinkState.DOWN
    wait_until(lambda: real_glove.counters()["watchdog_stops"] == 1, what="the glove's watchdog")
    assert real_glove.duties() == (0,) * protocol.MOTOR_COUNT
    xbee.set_link_down(False)
    wait_until(lambda: restored, what="on_link_restored")
    assert link.status().watchdog_stops == 1
    assert link.play("EC").wait(5.0).ok


def test_unplugged_host_xbee_is_reopened_through_digi_xbee(stepped_glove, make_xbee, make_link, tmp_path):
    lost, restored = [], []
    xbee = make_xbee(stepped_glove, link_path=tmp_path / "ttyXBEE")
    link = make_link(xbee_settings(xbee, **FAST_LINK), on_link_lost=lost.append, on_link_restored=restored.append)
    xbee.unplug()
    wait_until(lambda: lost, what="on_link_lost")
    xbee.replug()
    wait_until(lambda: restored, timeout_s=10.0, what="on_link_restored")
    assert link.ping() > 0
    assert xbee.counters()["at.AP"] == 2  # digi-xbee's open() ran again on the new port


def test_garbage_over_the_radio_is_counted_by_the_glove_and_the_next_frame_plays(stepped_glove, make_xbee, make_link):
    xbee = make_xbee(stepped_glove)
    link = make_link(xbee_settings(xbee))
    before = link.status()
    xbee.inject_to_glove(GARBAGE)
    assert link.play("CI").wait(5.0).ok
    after = link.status()
    assert (after.oversize - before.oversize, after.bad_cobs - before.bad_cobs, after.bad_crc - before.bad_crc) == (1, 1, 1)
    assert after.pattern == protocol.PatternId.CI


def test_wrong_remote_address_fails_to_connect_with_the_xbee_status(stepped_glove, make_xbee, make_link):
    xbee = make_xbee(stepped_glove)
    settings = xbee_settings(xbee, connect_timeout_ms=800)
    settings["remote"] = "0013A200DEADBEEF"
    link = make_link(settings, connect=False)
    with pytest.raises(GloveConnectError, match="Address not found.*DH/DL"):
        link.connect()


def test_port_without_an_xbee_in_api_mode_fails_with_what_to_set(stepped_glove, make_link):
    settings = {"transport": "xbee", "port": stepped_glove.port, "remote": "0013A20041E2F301"}
    link = make_link(settings, connect=False)
    with pytest.raises(GloveConnectError, match=r"API mode \(AP=1 or 2\).*transport = \"serial\""):
        link.connect()


def test_api_mode_differing_from_the_config_warns_and_uses_the_modules(stepped_glove, make_xbee, make_link, caplog):
    xbee = make_xbee(stepped_glove, api_mode=1)
    settings = xbee_settings(xbee)
    settings["api_mode"] = 2
    with caplog.at_level(logging.WARNING, logger="swarmtouch.links.glove.xbee"):
        link = make_link(settings)
    assert "AP=1" in caplog.text and "api_mode = 2" in caplog.text
    assert link.play("EI").wait(5.0).ok


def test_transparent_xbee_pair_is_just_a_serial_line(stepped_glove, make_link):
    # An XBee in transparent mode (AP=0) passes bytes through: transport "serial" on its port.
    link = make_link(serial_settings(stepped_glove.port))
    assert link.play("EI").wait(5.0).ok


def _motors_of_first_step(name: str) -> set[int]:
    return {motor for motor, level in enumerate(protocol.BUILTIN_PATTERNS[name].steps[0].levels) if level}


@pytest.mark.parametrize("fault", ["status lost", "status slower than the timeout"])
def test_a_late_retransmission_never_overrides_a_newer_command(stepped_glove, make_xbee, make_link, fault):
    """Issue 11: CD's Transmit Status is lost (or comes after 500 ms), CD and then EI are acked by
    the glove; the XBee layer must not send CD again, or the glove switches back to it."""
    xbee = make_xbee(stepped_glove)
    link = make_link(xbee_settings(xbee, status_timeout_ms=500, delivery_retries=2))
    assert _motors_of_first_step("CD").isdisjoint(_motors_of_first_step("EI"))
    if fault == "status lost":
        xbee.lose_next_statuses(1)
    else:
        xbee.set_status_delay(0.8)
    assert link.play("CD", repeat=0).wait(5.0).ok  # the glove's Ack comes back on the radio at once
    mark = stepped_glove.mark()
    assert link.play("EI", repeat=0).wait(5.0).ok
    stepped_glove.wait_for(lambda events: any(e.motor == 2 and e.duty for e in events), 5.0, since=mark)
    requests_after_ei = xbee.counters()["transmit_requests"]
    deadline = time.monotonic() + 2.5  # several status timeouts: the old code resent CD after 0.5 s
    while time.monotonic() < deadline:
        link.ping(timeout_s=5.0)
        time.sleep(0.1)
    assert stepped_glove.counters()["pattern"] == protocol.PatternId.EI
    cd_motors = _motors_of_first_step("CD")
    assert [e for e in stepped_glove.motor_events(mark) if e.motor in cd_motors and e.duty] == [], "CD came back"
    assert xbee.counters()["transmit_requests"] > requests_after_ei  # pings and heartbeats kept going
    assert link.is_up and link.counters().delivery_failures == 0
