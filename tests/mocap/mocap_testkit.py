"""Helpers shared by the motion-capture tests (a uniquely named module: tests are not a package)."""

from __future__ import annotations

import socket
import time
from typing import Callable

from swarmtouch.mocap import MocapSource
from swarmtouch_sim.mocap import FakeMotiveServer

RATE_HZ = 120.0
DRONES = {"cf1": ((0.5, 0.5, 0.8), (0.0, 0.0, 0.0, 1.0)), "cf2": ((-0.5, 0.5, 0.8), (0.0, 0.0, 0.3826834, 0.9238795))}


def wait_until(condition: Callable[[], bool], timeout_s: float = 5.0) -> bool:
    """Poll ``condition`` until it holds or ``timeout_s`` passes (real sockets need real time)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.005)
    return condition()


def step_and_receive(server: FakeMotiveServer, source: MocapSource, count: int = 1):
    """Step the server ``count`` frames and wait until the source has the last one."""
    last = server.step(count)
    assert wait_until(lambda: (r := source.latest()) is not None and r.frame.frame_number >= last), (
        f"frame {last} never reached the source; stats {source.stats()}"
    )
    return source.latest()


def free_udp_ports(count: int) -> list[int]:
    """``count`` distinct UDP ports free on loopback now (held together while chosen, so distinct)."""
    probes = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(count)]
    try:
        for probe in probes:
            probe.bind(("127.0.0.1", 0))
        return [probe.getsockname()[1] for probe in probes]
    finally:
        for probe in probes:
            probe.close()
