"""Telling a glove restart from the glove's answers to garbage (issue 11).

The firmware answers every frame with a foreign schema hash with its Identity; only its Boot
message announces a restart. Garbage and foreign frames must give no restart warning; a real
restart (a new firmware process behind the same host port) exactly one.
"""

from __future__ import annotations

import logging
import random

from swarmtouch_sim.glove.line_noise import foreign_frame

from tests.glove_link.glove_helpers import run_fed, serial_settings, wait_until

RESTART_WARNING = "the glove restarted"


def restart_warnings(caplog) -> list[str]:
    return [r.getMessage() for r in caplog.records if RESTART_WARNING in r.getMessage()]


def test_one_deadbeef_frame_is_no_restart(stepped_glove, make_proxy, make_link, caplog):
    proxy = make_proxy(stepped_glove)
    restored = []
    link = make_link(serial_settings(proxy.port), on_link_restored=restored.append)
    with caplog.at_level(logging.WARNING, logger="swarmtouch.links.glove"):
        proxy.inject_to_glove(foreign_frame(0xDEADBEEF))
        wait_until(lambda: link.counters().identity_replies == 1, what="the glove's Identity answer")
        link.ping()
    assert stepped_glove.counters()["bad_schema"] == 1
    assert link.counters().glove_restarts == 0 and restored == [] and restart_warnings(caplog) == []
    assert link.is_up


def test_twenty_seconds_of_garbage_give_no_restart_warning(stepped_glove, make_proxy, make_link, caplog):
    """20 s of glove time (stepped clock) with random bytes and foreign-schema frames in between."""
    proxy = make_proxy(stepped_glove)
    link = make_link(serial_settings(proxy.port))
    rng = random.Random(11)
    foreign_sent = 0
    with caplog.at_level(logging.WARNING, logger="swarmtouch.links.glove"):
        for chunk in range(100):  # 100 x 200 ms
            noise = bytes(rng.randrange(256) for _ in range(60))
            if chunk % 10 == 0:
                noise += foreign_frame(rng.getrandbits(32) | 1, seq=chunk & 0xFF)
                foreign_sent += 1
            proxy.inject_to_glove(noise)
            run_fed(link, stepped_glove, 200)
        wait_until(lambda: link.counters().identity_replies >= foreign_sent, what="every Identity answer")
    assert stepped_glove.counters()["bad_schema"] >= foreign_sent
    assert link.counters().glove_restarts == 0 and restart_warnings(caplog) == []
    assert link.is_up and link.play("EI").wait(5.0).ok


def test_a_real_restart_gives_exactly_one_warning(restarting_glove, make_proxy, make_link, caplog):
    """The firmware starts again behind the same host port (as a glove behind its XBee reboots)."""
    proxy = make_proxy(restarting_glove.current)
    restored = []
    link = make_link(serial_settings(proxy.port), on_link_restored=restored.append)
    assert link.play("EI").wait(5.0).ok
    with caplog.at_level(logging.WARNING, logger="swarmtouch.links.glove"):
        restarting_glove.restart(proxy)
        wait_until(lambda: restored, what="on_link_restored after the restart")
        for _ in range(5):
            link.ping()
    assert link.counters().glove_restarts == 1 and len(restored) == 1
    assert len(restart_warnings(caplog)) == 1
    assert link.is_up and link.play("CD").wait(5.0).ok
