"""``swarmtouch sim mocap`` runs the fake Motive server standalone and says how to connect."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tomllib

import pytest

from swarmtouch.mocap import open_source
from swarmtouch_sim.mocap.server import free_udp_port

from tests.mocap.mocap_testkit import wait_until


def _start_server(port: int, *options: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "swarmtouch", "sim", "mocap", *options, "--command-port", str(port),
         "--data-port", "0", "--duration", "20"],
        stdout=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)},
    )


def _banner(process: subprocess.Popen) -> str:
    """What the server prints up to its "Ctrl-C stops." line."""
    lines = []
    while not (lines and lines[-1].startswith("Ctrl-C")):
        line = process.stdout.readline()
        assert line, f"the server exited before printing its settings:\n{''.join(lines)}"
        lines.append(line)
    return "".join(lines)


def test_standalone_server_prints_settings_that_a_natnet_source_can_use():
    port = free_udp_port()
    process = _start_server(port, "--hand", "sweep", "--rate", "120", "--natnet", "3.1")
    try:
        text = _banner(process)
        assert re.search(rf"NatNet 3\.1, unicast\) on 127\.0\.0\.1: command port {port}", text)
        settings = tomllib.loads(text[text.index("[mocap]") : text.index("Ctrl-C")])["mocap"]
        source = open_source(settings)
        try:
            # Frames may arrive before the model definitions that name their bodies (a loaded
            # machine): the hand must show up once they do.
            assert wait_until(lambda: source.stats().frames_received >= 20)
            assert wait_until(lambda: source.latest().frame.tracked("hand") is not None)
        finally:
            source.close()
    finally:
        process.terminate()
        process.wait(5)


def test_obstacles_of_a_shared_flight_stream_as_rigid_bodies():
    from swarmtouch_sim.data import flight_obstacle_paths

    path = next(iter(flight_obstacle_paths().values()))
    process = _start_server(free_udp_port(), "--obstacles", str(path))
    try:
        text = _banner(process)
        source = open_source(tomllib.loads(text[text.index("[mocap]") : text.index("Ctrl-C")])["mocap"])
        try:
            assert wait_until(lambda: source.latest() is not None and source.latest().frame.tracked("obstacle3") is not None)
            pose = source.latest().frame.tracked("obstacle3")
            row = next(line for line in path.read_text().splitlines() if line.startswith("obstacle3,"))
            x, y, z = (float(v) for v in row.split(",")[1:4])
            assert pose.pos_m == pytest.approx((x, y, z), abs=1e-4)
        finally:
            source.close()
    finally:
        process.terminate()
        process.wait(5)


def test_unknown_hand_is_refused_with_the_choices():
    result = subprocess.run(
        [sys.executable, "-m", "swarmtouch", "sim", "mocap", "--hand", "zigzag"],
        capture_output=True, text=True, env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}, timeout=30,
    )
    assert result.returncode == 2
    assert "neither a profile (sweep, figure8, hold) nor an existing file" in result.stdout
