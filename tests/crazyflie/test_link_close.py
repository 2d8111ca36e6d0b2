"""Closing cflib UDP links: milliseconds, not cflib's 1 s read timeouts, and nothing left behind.

cflib's ``close_link`` joins its UDP receive thread and its packet handler, each blocked in a
read with a 1 s timeout; right after a reply both timers have just restarted, so a plain
``close_link`` then takes about 1.9 s (measured: 1.8-2.0 s per link here). ``close_quietly``
wakes both reads first (``connect._wake_udp_readers``).
"""

from __future__ import annotations

import logging
import threading
import time

import pytest
from swarmtouch.links.crazyflie.connect import close_quietly

# A plain close_link takes >= 1.8 s here (see above); the woken close takes ~1 ms. The bound
# leaves a loaded machine room and still fails if either 1 s timeout comes back.
CLOSE_BOUND_S = 0.6


def _cflib_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate()
            if t.name == "UdpReceiveThread" or type(t).__name__ == "_IncomingPacketHandler"]


@pytest.fixture
def thread_errors(monkeypatch):
    """Exceptions that escape any thread during the test."""
    seen: list[threading.ExceptHookArgs] = []
    monkeypatch.setattr(threading, "excepthook", seen.append)
    return seen


@pytest.mark.parametrize("silent", [False, True], ids=["answering", "silent"])
def test_closing_links_right_after_a_reply_takes_milliseconds_and_leaves_no_thread(
        silent, make_swarm, connect_cf, caplog, thread_errors):
    swarm = make_swarm(3)
    before = set(_cflib_threads())
    cfs = [connect_cf(uri) for uri in swarm.uris]
    if silent:
        swarm.set_responding(1, False)  # a drone that stopped answering: its reads time out
    errors: list[str] = []
    for cf in cfs:
        cf.connection_lost.add_callback(lambda _uri, msg: errors.append(msg))
    # A parameter read: every link has just had a reply, so cflib's 1 s read timers restarted.
    for cf in cfs:
        cf.param.request_param_update("stabilizer.estimator")
    time.sleep(0.05)
    caplog.set_level(logging.WARNING, logger="cflib")

    start = time.monotonic()
    close_quietly(cfs, timeout_s=5.0)
    took_s = time.monotonic() - start

    assert took_s < CLOSE_BOUND_S, f"closing 3 links took {took_s:.2f} s"
    assert all(cf.link is None for cf in cfs)
    assert not [t for t in _cflib_threads() if t not in before and t.is_alive()]
    assert not errors and not thread_errors
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]


def test_the_zero_setpoint_close_link_sends_still_reaches_the_drone(make_swarm, connect_cf):
    """The read side is shut before ``close_link``; its last packet (a zero setpoint) goes out."""
    swarm = make_swarm(1)
    cf = connect_cf(swarm.uris[0])
    before = swarm.counters(0).rx_by_port.get("commander", 0)
    close_quietly([cf])
    deadline = time.monotonic() + 2.0
    while swarm.counters(0).rx_by_port.get("commander", 0) == before and time.monotonic() < deadline:
        time.sleep(0.01)
    assert swarm.counters(0).rx_by_port.get("commander", 0) == before + 1

