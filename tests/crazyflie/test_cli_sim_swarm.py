"""``swarmtouch sim swarm`` as a separate process, flown by the swarm link."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from swarmtouch.cli import build_parser
from swarmtouch.links.crazyflie import CrazyflieSwarmLink, SwarmLinkConfig

ROOT = Path(__file__).resolve().parents[2]


def test_sim_swarm_command_is_registered_under_sim():
    args = build_parser().parse_args(["sim", "swarm", "--drones", "3", "--base-port", "0"])
    assert args.drones == 3 and args.base_port == 0 and args.host == "127.0.0.1"


def test_standalone_simulator_prints_uris_and_flies_with_the_link():
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "host"), str(ROOT / "sim")]))
    proc = subprocess.Popen([sys.executable, "-m", "swarmtouch", "sim", "swarm", "--drones", "2",
                             "--base-port", "0"], stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert "simulating 2 Crazyflies" in proc.stdout.readline()
        uris = [proc.stdout.readline().strip() for _ in range(2)]
        assert all(u.startswith("udp://127.0.0.1:") for u in uris)
        with CrazyflieSwarmLink(uris, SwarmLinkConfig(connect_timeout_s=10.0)) as link:
            link.takeoff(0.3, 1.0)
            time.sleep(0.5)
            telemetry = link.telemetry()
            assert all(t.pos_m[2] > 0.2 for t in telemetry.values()), telemetry
    finally:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=10)
    assert proc.returncode == 0
    assert "simulated swarm stopped" in out


def test_standalone_simulator_streams_its_truth_to_another_process():
    import socket

    from swarmtouch_sim.swarm import decode_truth

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx:
        rx.bind(("127.0.0.1", 0))
        rx.settimeout(5.0)
        port = rx.getsockname()[1]
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "host"), str(ROOT / "sim")]))
        proc = subprocess.Popen([sys.executable, "-m", "swarmtouch", "sim", "swarm", "--drones", "3",
                                 "--base-port", "0", "--truth-udp", f"127.0.0.1:{port}",
                                 "--truth-rate", "50"], stdout=subprocess.PIPE, text=True, env=env)
        try:
            samples = [decode_truth(rx.recv(65536)) for _ in range(10)]
        finally:
            proc.send_signal(signal.SIGINT)
            proc.communicate(timeout=10)
    steps = np.diff([s.t_s for s in samples])
    assert np.allclose(steps, 0.02, atol=1e-9)
    assert samples[-1].pos_m.shape == (3, 3) and samples[-1].flags["on_ground"].all()


def test_taken_ports_give_an_actionable_error():
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "host"), str(ROOT / "sim")]))
        done = subprocess.run([sys.executable, "-m", "swarmtouch", "sim", "swarm", "--drones", "1",
                               "--base-port", str(port)], capture_output=True, text=True, env=env,
                              timeout=30)
    assert done.returncode == 1
    assert "choose another --base-port" in done.stderr
