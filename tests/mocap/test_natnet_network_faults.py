"""NatNet against network faults, over real loopback sockets and the fake Motive server:
definitions that come late, keep-alive pacing, packets from a host that is not the server,
and a multicast join on an address this machine does not have.

127.0.0.2 is loopback too (all of 127/8 is), so it plays "another host on the network".
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from swarmtouch.mocap import MocapConnectError, create_source, parse_source_config
from swarmtouch.mocap.natnet_client import KEEPALIVE_PERIOD_S
from swarmtouch.mocap.trajectory import HoldTrajectory
from swarmtouch_sim.mocap import MocapScene
from swarmtouch_sim.mocap import natnet_wire as wire

from tests.mocap.mocap_testkit import DRONES, step_and_receive, wait_until

REPO = Path(__file__).resolve().parents[2]
OTHER_HOST = "127.0.0.2"
NOT_HERE = "192.0.2.1"  # TEST-NET-1 (RFC 5737): never an address of this machine


def forged_frame(frame_number: int) -> bytes:
    """A well-formed NatNet 4.1 frame in which the hand is at (9, 9, 9)."""
    body = wire.WireBody(1, "hand", (9.0, 9.0, 9.0), (0.0, 0.0, 0.0, 1.0), True)
    return wire.encode_frame(frame_number, [body], wire.FrameStamps(0.0, 0, 0, 0, 0, 0), natnet_version=(4, 1))


@pytest.mark.parametrize("multicast", [False, True], ids=["unicast", "multicast"])
def test_frames_before_the_model_definitions_are_held_not_published_as_missing(multicast, make_server):
    server = make_server(MocapScene(HoldTrajectory(), extra_bodies=lambda: DRONES), rate_hz=240.0,
                         multicast=multicast, modeldef_delay_s=0.4)
    source = create_source(parse_source_config({**server.natnet_source_settings(), "connect_timeout_s": 5.0}))
    seen: list = []
    source.add_listener(lambda frame, arrival_s: seen.append(frame))  # from the very first frame
    try:
        source.start()
        assert wait_until(lambda: len(seen) >= 20)
        assert server.stats().frames_sent > 40  # frames did stream while the definitions waited
        missing = [f.frame_number for f in seen if f.untracked(["hand", "cf1", "cf2"])]
        assert missing == [], f"frames published with bodies missing: {missing[:10]}"
        assert source.stats().tracking_lost_frames == {"hand": 0, "cf1": 0, "cf2": 0}
    finally:
        source.close()


def test_unicast_keepalives_go_out_at_a_fixed_low_rate_and_keep_the_stream(make_server, make_natnet_source):
    # The server drops clients silent for 2.5 s: the stream goes on only if keep-alives do.
    server = make_server(MocapScene(HoldTrajectory()), rate_hz=240.0, client_timeout_s=2.5)
    source = make_natnet_source(server)
    start_keepalives = server.stats().requests.get("keepalive", 0)
    start = time.monotonic()
    time.sleep(4.0)
    elapsed_s = time.monotonic() - start
    keepalives = server.stats().requests.get("keepalive", 0) - start_keepalives
    assert 1 <= keepalives <= elapsed_s / KEEPALIVE_PERIOD_S + 2, keepalives  # was ~230 a second
    assert source.stats().frames_received > 240 * elapsed_s * 0.5  # 240 Hz frames all along
    assert source.wait_for_frame(1.0) is not None, "the server dropped the client"
    assert source.keepalives_sent >= keepalives


def test_unicast_sockets_are_bound_to_local_ip(make_server, make_natnet_source):
    source = make_natnet_source(make_server(MocapScene(HoldTrajectory()), realtime=False))
    assert [s.getsockname()[0] for s in source._sockets] == ["127.0.0.1", "127.0.0.1"]


def test_unicast_frames_from_another_host_are_dropped_and_counted(make_server, make_natnet_source, caplog):
    server = make_server(MocapScene(HoldTrajectory()), realtime=False)
    source = make_natnet_source(server)
    step_and_receive(server, source)
    client_address = next(iter(server._clients))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rogue:
        rogue.bind((OTHER_HOST, 0))
        for k in range(3):
            rogue.sendto(forged_frame(10_000 + k), client_address)
    assert wait_until(lambda: source.stats().foreign_packets == 3)
    received = step_and_receive(server, source)
    assert received.frame.frame_number < 10_000
    assert received.frame.tracked("hand").pos_m == pytest.approx((0.0, 0.0, 1.0))
    warnings = [r.getMessage() for r in caplog.records if OTHER_HOST in r.getMessage()]
    assert len(warnings) == 1 and "not server_ip 127.0.0.1" in warnings[0]


def test_multicast_frames_from_another_host_are_dropped_and_counted(make_server, make_natnet_source):
    server = make_server(MocapScene(HoldTrajectory()), realtime=False, multicast=True)
    source = make_natnet_source(server)
    step_and_receive(server, source)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rogue:
        rogue.bind((OTHER_HOST, 0))
        rogue.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton("127.0.0.1"))
        rogue.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
        rogue.sendto(forged_frame(10_000), (server.config.multicast_address, server.data_port))
    assert wait_until(lambda: source.stats().foreign_packets == 1)
    assert step_and_receive(server, source).frame.frame_number < 10_000


def test_multicast_join_on_an_address_this_machine_lacks_names_local_ip():
    source = create_source(parse_source_config({"type": "natnet", "multicast": True, "local_ip": NOT_HERE,
                                                "connect_timeout_s": 0.5}))
    with pytest.raises(MocapConnectError) as err:
        source.start()
    source.close()
    text = str(err.value)
    assert f"local_ip = '{NOT_HERE}'" in text and "set mocap.local_ip" in text
    assert "Errno" not in text


def _is_local_address(address: str) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.bind((address, 0))
        except OSError:
            return False
    return True


def test_shipped_lab_config_off_the_lab_network_says_which_local_ip_to_fix(tmp_path):
    config = REPO / "host" / "swarmtouch" / "configs" / "paper_lab.toml"
    if _is_local_address("192.168.1.20"):
        pytest.skip("this machine is on the paper lab's network (it has 192.168.1.20)")
    run = subprocess.run(
        [sys.executable, "-m", "swarmtouch", "run", "--config", str(config), "--dry-run", "--no-plots"],
        capture_output=True, text=True, cwd=tmp_path, timeout=120,
        env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)},
    )
    out = run.stdout + run.stderr
    assert run.returncode != 0, out
    assert "cannot join multicast group 239.255.42.99 on local_ip = '192.168.1.20'" in out, out
    assert "set mocap.local_ip" in out and "No such device" not in out and "Traceback" not in out, out


@pytest.mark.parametrize("multicast", [False, True], ids=["unicast", "multicast"])
def test_lost_connect_requests_are_sent_again(multicast, make_server, make_natnet_source):
    server = make_server(MocapScene(HoldTrajectory()), realtime=False, multicast=multicast, lose_connects=2)
    source = make_natnet_source(server)  # connect_timeout_s = 3
    assert server.stats().requests["connect"] >= 3  # two lost, then answered
    assert step_and_receive(server, source).frame.tracked("hand") is not None
