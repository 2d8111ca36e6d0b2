"""Faults on the serial line between the host and the firmware: garbage, a cut wire, a pulled
USB cable, and a glove flashed from another protocol spec."""

from __future__ import annotations

import logging
import time

import pytest

from swarmtouch import protocol
from swarmtouch.links.glove.link import GloveConnectError, GloveProtocolMismatch, LinkState
from swarmtouch.links.glove.commands import Outcome
from swarmtouch_sim.glove.line_proxy import foreign_glove_rewrites

from tests.glove_link.glove_helpers import FAST_LINK, GARBAGE, expected_timeline, run_fed, serial_settings, timeline, wait_until

def test_garbage_on_the_line_is_counted_by_the_glove_and_the_next_frame_plays(stepped_glove, make_proxy, make_link):
    proxy = make_proxy(stepped_glove)
    link = make_link(serial_settings(proxy.port))
    before = link.status()
    proxy.inject_to_glove(GARBAGE)
    mark, t0 = stepped_glove.mark(), stepped_glove.now_ms()
    assert link.play("EI").wait(5.0).ok
    run_fed(link, stepped_glove, 2800)
    assert timeline(stepped_glove.motor_events(mark)) == expected_timeline(protocol.BUILTIN_PATTERNS["EI"].steps, t0)
    after = link.status()
    assert (after.oversize - before.oversize, after.bad_cobs - before.bad_cobs, after.bad_crc - before.bad_crc) == (1, 1, 1)


def test_garbage_towards_the_host_is_dropped_and_counted(stepped_glove, make_proxy, make_link):
    noise = {"sent": False}

    def garble_first_pong(encoded: bytes) -> bytes:
        if not noise["sent"] and isinstance(protocol.decode_frame(encoded).message, protocol.Pong):
            noise["sent"] = True
            return encoded[:-1] + bytes([encoded[-1] ^ 0x40])  # a flipped bit in the CRC
        return encoded

    proxy = make_proxy(stepped_glove, to_host=garble_first_pong)
    link = make_link(serial_settings(proxy.port, reply_timeout_ms=100))
    assert link.ping() > 0  # the first Pong is lost to the CRC; the retry's gets through
    counters = link.counters()
    assert counters.drops["bad_crc"] == 1 and counters.retries >= 1


def test_cut_line_trips_the_glove_watchdog_and_the_link_recovers(real_glove, make_proxy, make_link):
    lost, restored = [], []
    proxy = make_proxy(real_glove)
    link = make_link(serial_settings(proxy.port, **FAST_LINK), on_link_lost=lost.append,
                     on_link_restored=restored.append)
    assert link.play("EC", repeat=0).wait(5.0).ok
    real_glove.wait_for(lambda ev: any(e.duty for e in ev), timeout_s=5.0)
    cut_s = time.monotonic()
    proxy.cut()
    wait_until(lambda: lost, what="on_link_lost")
    assert "nothing from the glove" in lost[0] and link.state is LinkState.DOWN
    assert link.play("EI").wait(0.5).outcome is Outcome.LINK_DOWN
    wait_until(lambda: real_glove.counters()["watchdog_stops"] == 1, what="the glove's watchdog")
    tripped_after_ms = (time.monotonic() - cut_s) * 1000
    assert real_glove.duties() == (0,) * protocol.MOTOR_COUNT
    # The last frame reached the glove at most a heartbeat period before the cut.
    assert protocol.WATCHDOG_TIMEOUT_MS - 2 * protocol.HEARTBEAT_PERIOD_MS <= tripped_after_ms <= 3000
    proxy.restore()
    wait_until(lambda: restored, what="on_link_restored")
    assert link.state is LinkState.UP and restored[0].schema_hash == protocol.SCHEMA_HASH
    status = link.status()
    assert status.watchdog_stops == 1 and status.pattern == protocol.PatternId.NONE
    assert link.play("CD").wait(5.0).ok
    counters = link.counters()
    assert (counters.link_losses, counters.reconnects) == (1, 1)


def test_pulled_usb_cable_is_reported_and_the_link_reopens_the_port(stepped_glove, make_proxy, make_link, tmp_path):
    lost, restored = [], []
    proxy = make_proxy(stepped_glove, link_path=tmp_path / "ttyGLOVE")
    link = make_link(serial_settings(proxy.port, **FAST_LINK), on_link_lost=lost.append,
                     on_link_restored=restored.append)
    proxy.unplug()
    wait_until(lambda: lost, what="on_link_lost")
    assert str(tmp_path / "ttyGLOVE") in lost[0]
    time.sleep(0.3)  # a few reconnect attempts find no port
    proxy.replug()
    wait_until(lambda: restored, what="on_link_restored")
    assert link.ping() > 0 and link.counters().reconnects == 1


def test_glove_with_another_protocol_gives_the_make_flash_error(stepped_glove, make_proxy, make_link):
    to_glove, to_host = foreign_glove_rewrites(0xDEADBEEF)
    proxy = make_proxy(stepped_glove, to_glove=to_glove, to_host=to_host)
    link = make_link(serial_settings(proxy.port), connect=False)
    with pytest.raises(GloveProtocolMismatch) as caught:
        link.connect()
    message = str(caught.value)
    assert "speaks protocol 0xDEADBEEF" in message and f"this host 0x{protocol.SCHEMA_HASH:08X}" in message
    assert "run `make flash`" in message
    assert link.state is LinkState.CLOSED


def test_glove_reflashed_with_another_protocol_while_connected_loses_the_link(stepped_glove, make_proxy, make_link):
    lost = []
    rewrites = {"to_glove": None, "to_host": None}
    proxy = make_proxy(stepped_glove, to_glove=lambda f: rewrites["to_glove"](f) if rewrites["to_glove"] else f,
                       to_host=lambda f: rewrites["to_host"](f) if rewrites["to_host"] else f)
    link = make_link(serial_settings(proxy.port, **FAST_LINK), on_link_lost=lost.append)
    rewrites["to_glove"], rewrites["to_host"] = foreign_glove_rewrites(0x0BADF00D)
    link.play("EI")
    wait_until(lambda: lost, what="on_link_lost")
    assert "0x0BADF00D" in lost[0] and "make flash" in lost[0]


def test_other_firmware_release_of_the_same_protocol_connects_with_a_warning(stepped_glove, make_proxy, make_link,
                                                                          caplog):
    to_glove, to_host = foreign_glove_rewrites(protocol.SCHEMA_HASH, firmware=(1, 2, 3))
    proxy = make_proxy(stepped_glove, to_glove=to_glove, to_host=to_host)
    with caplog.at_level(logging.WARNING, logger="swarmtouch.links.glove"):
        link = make_link(serial_settings(proxy.port))
    assert (link.identity.fw_major, link.identity.fw_minor, link.identity.fw_patch) == (1, 2, 3)
    assert "glove firmware 1.2.3" in caplog.text and "make flash" in caplog.text
    assert link.play("EI").wait(5.0).ok


def test_silent_port_fails_to_connect_with_what_to_check(stepped_glove, make_proxy, make_link):
    proxy = make_proxy(stepped_glove)
    proxy.cut()
    link = make_link(serial_settings(proxy.port), connect=False)
    with pytest.raises(GloveConnectError, match="no answer from the glove .*is the glove powered and flashed"):
        link.connect(timeout_s=0.5)


def test_missing_port_fails_to_connect_naming_the_port(make_link, tmp_path):
    link = make_link(serial_settings(str(tmp_path / "ttyACM9")), connect=False)
    with pytest.raises(GloveConnectError, match="ttyACM9.*Check the cable"):
        link.connect()


def test_a_glove_that_restarts_while_the_link_is_up_is_reported(stepped_glove, make_proxy, make_link):
    restarts = []
    announced = {"done": False}

    def announce_a_restart_before_the_first_pong(encoded: bytes) -> bytes:
        if not announced["done"] and isinstance(protocol.decode_frame(encoded).message, protocol.Pong):
            announced["done"] = True
            return protocol.encode_frame(protocol.Boot(), 0)[1:-1] + b"\x00" + encoded
        return encoded

    proxy = make_proxy(stepped_glove, to_host=announce_a_restart_before_the_first_pong)
    link = make_link(serial_settings(proxy.port), on_link_restored=restarts.append)
    link.ping()
    wait_until(lambda: restarts, what="on_link_restored after the restart")
    assert link.counters().glove_restarts == 1
    assert link.is_up
