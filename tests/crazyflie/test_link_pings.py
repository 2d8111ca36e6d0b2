"""The swarm link pings each drone itself (cflib's 10 Hz ping thread per drone is stopped after
connect): once a second while telemetry keeps the drone heard, after a third of the loss timeout
when it is silent; loss detection and the latency figure stay as they were."""

from __future__ import annotations

import threading
import time

from swarmtouch.links.crazyflie import CrazyflieSwarmLink, SwarmLinkConfig


def _cflib_ping_threads() -> int:
    return sum(t.name == "ping_thread" and t.is_alive() for t in threading.enumerate())


def test_a_drone_heard_through_telemetry_is_pinged_once_a_second_and_reports_its_latency(make_swarm):
    swarm = make_swarm(2)
    before = _cflib_ping_threads()
    with CrazyflieSwarmLink(swarm.uris, SwarmLinkConfig(connect_timeout_s=10.0)) as link:
        time.sleep(0.3)
        assert _cflib_ping_threads() == before  # cflib's were stopped at connect
        start = [d.sender.sent["ping"] for d in link.drones]
        time.sleep(2.5)
        pings = [d.sender.sent["ping"] - s for d, s in zip(link.drones, start)]
        counters = link.counters()
    # cflib alone would have sent 25 each; 2-3 here (a loaded machine may add one after a late reply).
    assert all(1 <= p <= 5 for p in pings), pings
    assert all(c.latency_ms > 0 and c.commands_sent == 0 for c in counters), counters
    assert all(c.phase == "grounded" for c in counters), counters


def test_a_drone_without_telemetry_is_pinged_often_enough_to_stay_connected(make_swarm):
    swarm = make_swarm(1)
    config = SwarmLinkConfig(connect_timeout_s=10.0, telemetry_period_ms=0, lost_link_timeout_s=0.5)
    lost = []
    with CrazyflieSwarmLink(swarm.uris, config, on_link_lost=lost.append) as link:
        start = link.drones[0].sender.sent["ping"]
        time.sleep(2.0)
        pings = link.drones[0].sender.sent["ping"] - start
        phase = link.drones[0].phase
    assert not lost and phase != "lost"
    assert pings >= 6, pings  # one per 0.17 s of silence, against cflib's one per 0.1 s


def test_a_silent_drone_is_still_declared_lost_without_telemetry(make_swarm):
    swarm = make_swarm(2)
    config = SwarmLinkConfig(connect_timeout_s=10.0, telemetry_period_ms=0, lost_link_timeout_s=0.4,
                             on_link_lost="continue")
    lost = []
    with CrazyflieSwarmLink(swarm.uris, config, on_link_lost=lost.append) as link:
        swarm.set_responding(1, False)
        silenced = time.monotonic()
        deadline = silenced + 3.0
        while not lost and time.monotonic() < deadline:
            time.sleep(0.02)
        detected_after_s = time.monotonic() - silenced
        phases = [d.phase for d in link.drones]
    assert [e.index for e in lost] == [1] and "nothing received" in lost[0].reason
    assert detected_after_s < 0.4 + 0.5
    assert phases == ["grounded", "lost"]
