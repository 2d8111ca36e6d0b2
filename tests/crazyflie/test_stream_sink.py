"""The per-tick stream skips Crazyflie.send_packet (its lock and callbacks) but uses cflib's own
encoders and link driver: the datagrams must be byte-identical to cflib's own path."""

from __future__ import annotations

import socket

import pytest
from cflib.crazyflie import Crazyflie
from cflib.crtp.udpdriver import UdpDriver

from swarmtouch.links.crazyflie.drone import DroneLink
from swarmtouch.links.crazyflie.sender import DroneSender, SendWorker


@pytest.fixture
def udp_drone():
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(2.0)
    uri = f"udp://127.0.0.1:{rx.getsockname()[1]}"
    driver = UdpDriver()
    driver.connect(uri, None, lambda *_: None)
    cf = Crazyflie()
    cf.link = driver  # what open_link leaves behind, without the connect handshake
    worker = SendWorker("udp")
    try:
        yield DroneLink(0, uri, cf, DroneSender(worker)), rx
    finally:
        worker.close()
        cf.link = None
        driver.close()
        rx.close()


def both(rx, cflib_send, fast_send):
    cflib_send()
    fast_send()
    return rx.recv(64), rx.recv(64)


def test_stream_packets_are_byte_identical_to_cflibs_own_path(udp_drone):
    d, rx = udp_drone
    cases = [
        (lambda: d.cf.commander.send_position_setpoint(0.25, -1.5, 0.75, 33.0),
         lambda: d.stream_commander.send_position_setpoint(0.25, -1.5, 0.75, 33.0)),
        (lambda: d.cf.commander.send_full_state_setpoint([1, 2, 3], [0.1, 0.2, 0.3], [0, 0, -0.5],
                                                         [0, 0, 0.38268343, 0.92387953], 0.0, 0.0, 0.0),
         lambda: d.stream_commander.send_full_state_setpoint([1, 2, 3], [0.1, 0.2, 0.3], [0, 0, -0.5],
                                                             [0, 0, 0.38268343, 0.92387953], 0.0, 0.0, 0.0)),
        (lambda: d.cf.extpos.send_extpos(0.5, 0.25, 1.0),
         lambda: d.stream_localization.send_extpos([0.5, 0.25, 1.0])),
        (lambda: d.cf.extpos.send_extpose(0.5, 0.25, 1.0, 0.0, 0.0, 0.38268343, 0.92387953),
         lambda: d.stream_localization.send_extpose([0.5, 0.25, 1.0], [0.0, 0.0, 0.38268343, 0.92387953])),
    ]
    for cflib_send, fast_send in cases:
        ours, theirs = both(rx, cflib_send, fast_send)
        assert ours == theirs and len(ours) > 1
    assert d.counters().packets_sent == 2 * len(cases)  # counted on both paths


def test_a_closed_link_drops_stream_packets_quietly(udp_drone):
    d, _ = udp_drone
    d.cf.link = None
    d.stream_commander.send_position_setpoint(0.0, 0.0, 0.5, 0.0)
    assert d.counters().packets_sent == 0
