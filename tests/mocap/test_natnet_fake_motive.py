"""NatNet through the real ``natnet`` client and real UDP sockets against the fake Motive server.

Every NatNet version the fake server speaks (3.0, 3.1, 4.0, 4.1), unicast and multicast. The
server is stepped, so frame ``k`` shows the scene at ``k / rate`` and the poses the source
reports can be compared exactly (to float32) with the trajectory.
"""

from __future__ import annotations

import math
import socket
import struct

import pytest

from swarmtouch.mocap import MocapConnectError, create_source, parse_source_config
from swarmtouch.mocap.trajectory import HoldTrajectory
from swarmtouch_sim.mocap import SUPPORTED_VERSIONS, Dropout, MocapScene, SceneConfig
from swarmtouch_sim.mocap import natnet_wire as wire

from tests.mocap.mocap_testkit import DRONES, RATE_HZ, step_and_receive, wait_until

VERSIONS = [pytest.param(v, id=f"natnet{v[0]}.{v[1]}") for v in SUPPORTED_VERSIONS]
MODES = [pytest.param(False, id="unicast"), pytest.param(True, id="multicast")]
FLOAT32_M = 1e-6


@pytest.mark.parametrize("multicast", MODES)
@pytest.mark.parametrize("version", VERSIONS)
def test_source_receives_hand_and_drones_with_names_and_poses(version, multicast, sweep, make_server, make_natnet_source):
    scene = MocapScene(sweep, extra_bodies=lambda: DRONES)
    server = make_server(scene, natnet_version=version, multicast=multicast, realtime=False)
    source = make_natnet_source(server)
    assert f"NatNet {version[0]}.{version[1]}" in source.describe()
    for _ in range(3):  # several frames across the sweep, each compared with the trajectory
        received = step_and_receive(server, source, count=20)
        frame = received.frame
        t_s = frame.frame_number / RATE_HZ
        assert frame.timestamp_s == pytest.approx(t_s)
        assert set(frame.bodies) == {"hand", "cf1", "cf2"}
        expected = sweep.pose(t_s)
        assert frame.tracked("hand").pos_m == pytest.approx(expected.pos_m, abs=FLOAT32_M)
        for name, (pos, quat) in DRONES.items():
            assert frame.tracked(name).pos_m == pytest.approx(pos, abs=FLOAT32_M)
            assert frame.tracked(name).quat_xyzw == pytest.approx(quat, abs=FLOAT32_M)
    stats = source.stats()
    assert stats.decode_errors == 0 and stats.frames_out_of_order == 0
    assert stats.tracking_lost_events == {"hand": 0, "cf1": 0, "cf2": 0}


@pytest.mark.parametrize("multicast", MODES)
def test_every_streamed_frame_arrives_in_order_in_real_time(multicast, sweep, make_server, make_natnet_source):
    server = make_server(MocapScene(sweep, extra_bodies=lambda: DRONES), multicast=multicast, rate_hz=240.0)
    source = make_natnet_source(server)
    numbers: list[int] = []
    source.add_listener(lambda frame, arrival_s: numbers.append(frame.frame_number))
    assert wait_until(lambda: len(numbers) >= 120), f"only {len(numbers)} frames in 5 s at 240 Hz"
    assert numbers == sorted(numbers)
    # Loopback loses nothing; the only gaps are frames the server skipped when this shared
    # machine stalled it for more than two periods, as a real system would lose them.
    assert source.stats().frames_dropped <= server.stats().frames_skipped, server.stats()
    assert source.latest().arrival_s <= source._clock()


def test_hand_dropout_is_reported_untracked_and_counted(make_server, make_natnet_source):
    scene = MocapScene(
        HoldTrajectory((0.0, 0.0, 1.0)),
        config=SceneConfig(dropouts=(Dropout("hand", 10 / RATE_HZ, 20 / RATE_HZ),)),
    )
    server = make_server(scene, realtime=False)
    source = make_natnet_source(server)
    assert step_and_receive(server, source, 5).frame.tracked("hand") is not None
    lost = step_and_receive(server, source, 10).frame  # frame 14: inside the window
    assert lost.tracked("hand") is None and lost.bodies["hand"].tracking_valid is False
    assert lost.untracked(["hand"]) == ["hand"]
    back = step_and_receive(server, source, 10).frame  # frame 24: after it
    assert back.tracked("hand").pos_m == pytest.approx((0.0, 0.0, 1.0))
    stats = source.stats()
    assert stats.tracking_lost_events["hand"] == 1
    assert stats.tracking_lost_frames["hand"] == 10


def test_test_can_switch_tracking_off_and_on_while_streaming(make_server, make_natnet_source):
    scene = MocapScene(HoldTrajectory(), extra_bodies=lambda: DRONES)
    server = make_server(scene, realtime=False)
    source = make_natnet_source(server)
    scene.set_tracking_lost("cf2")
    frame = step_and_receive(server, source).frame
    assert frame.untracked(["hand", "cf1", "cf2"]) == ["cf2"]
    scene.set_tracking_lost("cf2", False)
    assert step_and_receive(server, source).frame.untracked(["hand", "cf1", "cf2"]) == []


def test_body_appearing_mid_stream_gets_its_name_from_new_model_definitions(make_server, make_natnet_source):
    drones: dict = {}
    server = make_server(MocapScene(HoldTrajectory(), extra_bodies=lambda: dict(drones)), realtime=False)
    source = make_natnet_source(server, modeldef_retry_s=0.05)
    assert set(step_and_receive(server, source).frame.bodies) == {"hand"}
    drones["cf7"] = ((1.0, 2.0, 0.5), (0.0, 0.0, 0.0, 1.0))

    def cf7_named() -> bool:
        frame = step_and_receive(server, source).frame
        return frame.tracked("cf7") is not None

    assert wait_until(cf7_named, timeout_s=3.0)
    assert source.body_names == {1: "hand", 2: "cf7"}


def test_y_up_stream_is_converted_to_z_up(make_server, make_natnet_source):
    quat = (0.0, 0.0, math.sin(0.4), math.cos(0.4))  # yaw 0.8 rad about world z
    scene = MocapScene(
        HoldTrajectory((0.3, -0.7, 1.2), quat), config=SceneConfig(up_axis="y")
    )
    server = make_server(scene, realtime=False)
    source = make_natnet_source(server, up_axis="y")
    pose = step_and_receive(server, source).frame.tracked("hand")
    assert pose.pos_m == pytest.approx((0.3, -0.7, 1.2), abs=FLOAT32_M)
    assert pose.quat_xyzw == pytest.approx(quat, abs=FLOAT32_M)


def test_noise_is_seeded_and_small(make_server, make_natnet_source):
    scene = MocapScene(HoldTrajectory((0.0, 0.0, 1.0)), config=SceneConfig(position_noise_m=0.001, seed=7))
    server = make_server(scene, realtime=False)
    source = make_natnet_source(server)
    xs = []
    source.add_listener(lambda frame, _: xs.append(frame.bodies["hand"].pos_m[0]))
    for _ in range(10):  # in bursts a socket buffer holds
        step_and_receive(server, source, 20)
    assert len(xs) == 200
    mean = sum(xs) / len(xs)
    std = math.sqrt(sum((x - mean) ** 2 for x in xs) / len(xs))
    assert abs(mean) < 0.0003 and 0.0007 < std < 0.0013


def test_undecodable_packet_is_counted_and_reception_goes_on(make_server, make_natnet_source, caplog):
    server = make_server(MocapScene(HoldTrajectory()), realtime=False)
    source = make_natnet_source(server)
    step_and_receive(server, source)
    client_address = next(iter(server._clients))
    truncated_frame = wire.packet(wire.NAT_FRAMEOFDATA, struct.pack("<ii", 99, 5))  # 5 marker sets, no data
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rogue:
        for _ in range(20):
            rogue.sendto(truncated_frame, client_address)
    assert wait_until(lambda: source.stats().decode_errors == 20)
    logged = [r for r in caplog.records if "could not decode" in r.getMessage()]
    assert len(logged) == 3 and "only counted" in logged[-1].getMessage()  # no log flood
    assert step_and_receive(server, source).frame.tracked("hand") is not None
    assert source.running and source.error is None


def test_connect_to_absent_server_fails_fast_with_what_to_check():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as silent:  # bound, never answers
        silent.bind(("127.0.0.1", 0))
        port = silent.getsockname()[1]
        source = create_source(
            parse_source_config({"type": "natnet", "multicast": False, "command_port": port, "connect_timeout_s": 0.3})
        )
        with pytest.raises(MocapConnectError, match=r"no answer from Motive at 127\.0\.0\.1:\d+ within 0\.3 s.*streaming"):
            source.start()
        source.close()


def test_latest_is_none_before_the_first_frame_and_close_stops_the_thread(make_server, make_natnet_source):
    server = make_server(MocapScene(HoldTrajectory()), realtime=False)
    source = make_natnet_source(server)
    assert source.latest() is None
    assert source.wait_for_frame(0.05) is None
    thread = source._thread
    source.close()
    source.close()
    assert not thread.is_alive() and not source.running


class _FlyAwayHand:
    """The hand at ``x = 1e300`` (beyond float32) while ``away`` is set, else at (0, 0, 1)."""

    def __init__(self) -> None:
        self.away = False

    def pose(self, t_s: float):
        from swarmtouch.mocap.trajectory import Pose

        return Pose((1e300 if self.away else 0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0))


def test_fake_motive_streams_on_through_a_pose_beyond_float32(make_server, make_natnet_source, caplog):
    hand = _FlyAwayHand()
    server = make_server(MocapScene(hand, extra_bodies=lambda: DRONES), rate_hz=240.0)
    source = make_natnet_source(server)
    assert wait_until(lambda: (r := source.latest()) is not None and r.frame.tracked("hand") is not None)
    hand.away = True
    assert wait_until(lambda: source.latest().frame.tracked("hand") is None), "the hand never went untracked"
    away_frame = source.latest().frame
    assert away_frame.tracked("cf1") is not None  # the other bodies stream on
    sent_away = server.stats().frames_sent
    assert wait_until(lambda: server.stats().frames_sent > sent_away + 20), "streaming stopped"
    hand.away = False
    assert wait_until(lambda: source.latest().frame.tracked("hand") is not None), "the hand never came back"
    assert source.latest().frame.tracked("hand").pos_m == pytest.approx((0.0, 0.0, 1.0))
    warnings = [r for r in caplog.records if "float32" in r.getMessage()]
    assert len(warnings) == 1 and "hand" in warnings[0].getMessage()  # said once, not per frame


def test_fake_motive_skips_a_frame_it_cannot_build_and_streams_on(make_server, make_natnet_source, monkeypatch):
    server = make_server(MocapScene(HoldTrajectory((0.0, 0.0, 1.0))), rate_hz=240.0)
    source = make_natnet_source(server)
    real_build, failures = server._build_frame, []

    def flaky(index, t_s):
        if not failures:
            failures.append(index)
            raise struct.error("an encoder bug")
        return real_build(index, t_s)

    monkeypatch.setattr(server, "_build_frame", flaky)
    assert wait_until(lambda: failures and source.latest().frame.frame_number > failures[0] + 10)
    assert server.stats().frames_failed == 1
