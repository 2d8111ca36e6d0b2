"""The ``motioncapture`` source through IMRCLab's libmotioncapture: its mock backend, and its
OptiTrack backend against the fake Motive server (an independent C++ NatNet client).

libmotioncapture is an optional extra whose wheels exist only for x86-64 Linux and Windows;
where it is not installed these tests skip, saying so. The unavailable path itself is tested
everywhere.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest
from tests.mocap.mocap_testkit import free_udp_ports, wait_until

from swarmtouch.mocap import MocapConnectError, MocapUnavailableError, create_source, parse_source_config
from swarmtouch.mocap import motioncapture_source

needs_libmotioncapture = pytest.mark.skipif(
    not motioncapture_source.motioncapture_available(), reason=motioncapture_source.EXTRA_HINT
)


def make(table: dict):
    return create_source(parse_source_config({"type": "motioncapture", **table}))


@needs_libmotioncapture
def test_mock_backend_streams_its_bodies_as_tracked_frames():
    source = make({"backend": "mock", "options": {"rigid_bodies": "hand(0.1,0.2,1.0,1,0,0,0);cf1(1,0,0.5,0.7071068,0,0,0.7071068)"}})
    with source:
        assert wait_until(lambda: source.stats().frames_received >= 5)
        frame = source.latest().frame
        assert frame.tracked("hand").pos_m == pytest.approx((0.1, 0.2, 1.0))
        assert frame.tracked("cf1").quat_xyzw == pytest.approx((0.0, 0.0, 0.7071068, 0.7071068), abs=1e-6)
        numbers = [frame.frame_number]
        assert source.wait_for_frame(2.0).frame.frame_number > numbers[0]
        assert source.stats().frames_dropped == 0


@needs_libmotioncapture
def test_unknown_backend_error_from_the_library_reaches_the_user():
    source = create_source(parse_source_config({"type": "motioncapture", "backend": "nokov", "connect_timeout_s": 1.0}))
    with pytest.raises(MocapConnectError, match="libmotioncapture nokov at localhost"):
        source.start()
    source.close()


@needs_libmotioncapture
def test_optitrack_backend_reads_the_fake_motive_server_multicast():
    # The fake server runs in its own process: libmotioncapture's connect holds the GIL.
    command_port, data_port = free_udp_ports(2)
    server = subprocess.Popen(
        [sys.executable, "-m", "swarmtouch", "sim", "mocap", "--hand", "hold", "--multicast", "--natnet", "4.1",
         "--command-port", str(command_port), "--data-port", str(data_port), "--duration", "20"],
        stdout=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)},
    )
    try:
        assert re.search(r"command port \d+", server.stdout.readline())
        source = make({
            "backend": "optitrack", "hostname": "127.0.0.1", "connect_timeout_s": 5.0,
            "options": {"interface_ip": "127.0.0.1", "port_command": str(command_port)},
        })
        with source:
            assert wait_until(lambda: source.stats().frames_received >= 10)
            assert source.latest().frame.tracked("hand").pos_m == pytest.approx((0.0, 0.0, 1.0))
    finally:
        server.terminate()
        server.wait(5)


def test_without_the_wheel_the_source_names_the_extra_to_install(monkeypatch):
    monkeypatch.setattr(motioncapture_source, "motioncapture_available", lambda: False)
    source = make({"backend": "vicon", "hostname": "192.168.1.2"})
    with pytest.raises(MocapUnavailableError, match=r"pip install 'swarmtouch\[motioncapture\]'"):
        source.start()
