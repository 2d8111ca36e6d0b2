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


def test_the_links_stream_carries_each_drones_row_as_cflib_would_encode_it(udp_drone):
    """send_setpoints / send_extpos (rows to Python floats once per call) against cflib's own calls."""
    import numpy as np

    from swarmtouch.links.crazyflie import CrazyflieSwarmLink
    from swarmtouch.links.crazyflie.link_rules import _yaw_quaternion

    d, rx = udp_drone
    link = CrazyflieSwarmLink([d.uri, "udp://127.0.0.1:1"])
    link._drones[1] = d  # the second row's drone; the first is not connected and is skipped
    link._workers["udp"] = d.sender._worker
    pos = np.array([[9.0, 9.0, 9.0], [0.5, -0.25, 1.125]])
    vel, acc = np.array([[0.0] * 3, [0.1, 0.2, -0.3]]), np.array([[0.0] * 3, [0.0, 0.5, 1.0]])
    quat = np.array([[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.38268343, 0.92387953]])
    expected = []
    for stream, cflib_send in [
            (lambda: link.send_setpoints(pos, yaw_deg=np.array([0.0, 45.0])),
             lambda: d.cf.commander.send_position_setpoint(0.5, -0.25, 1.125, 45.0)),
            (lambda: link.send_setpoints(pos, yaw_deg=30.0, velocities_mps=vel, accelerations_mps2=acc),
             lambda: d.cf.commander.send_full_state_setpoint([0.5, -0.25, 1.125], [0.1, 0.2, -0.3], [0.0, 0.5, 1.0],
                                                             _yaw_quaternion(30.0), 0.0, 0.0, 0.0)),
            (lambda: link.send_extpos(pos), lambda: d.cf.extpos.send_extpos(0.5, -0.25, 1.125)),
            (lambda: link.send_extpos(pos, quaternions_xyzw=quat),
             lambda: d.cf.extpos.send_extpose(0.5, -0.25, 1.125, 0.0, 0.0, 0.38268343, 0.92387953))]:
        assert stream() == 1
        assert d.sender.flush(2.0)
        cflib_send()
        expected.append((rx.recv(64), rx.recv(64)))
    for ours, theirs in expected:
        assert ours == theirs


def test_send_tick_sends_the_setpoint_then_the_extpos_as_the_two_calls_would(udp_drone):
    import numpy as np

    from swarmtouch.links.crazyflie import CrazyflieSwarmLink

    d, rx = udp_drone
    link = CrazyflieSwarmLink([d.uri])
    link._drones[0] = d
    link._workers["udp"] = d.sender._worker
    pos = np.array([[0.5, -0.25, 1.125]])
    assert link.send_tick({"positions_m": pos, "yaw_deg": 10.0}, {"positions_m": pos + 0.5}) == (1, 1)
    assert d.sender.flush(2.0)
    got = rx.recv(64), rx.recv(64)
    d.cf.commander.send_position_setpoint(0.5, -0.25, 1.125, 10.0)
    d.cf.extpos.send_extpos(1.0, 0.25, 1.625)
    assert got == (rx.recv(64), rx.recv(64))
    assert link.send_tick(None, None) == (0, 0)
