"""The runtime's view of the link hosts: each remote drone's mirrored phase and telemetry, each
host's state, and starting and stopping the hosts this machine runs."""

from __future__ import annotations

import dataclasses
import itertools
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

from swarmtouch.links.crazyflie.config import SwarmLinkConfig
from swarmtouch.links.crazyflie.drone import CLOSED, GROUNDED, LOST, DroneCounters, PhaseRules, Telemetry


class RemoteDrone(PhaseRules):
    """A drone whose link runs in a link host, as the runtime sees it (phase mirrored from the host)."""

    cf = None  # no cflib object here; provenance comes from the host's connect reply

    def __init__(self, index: int, uri: str, host: str) -> None:
        self.index, self.uri, self.host = index, uri, host
        self.phase = GROUNDED
        self.streaming = False
        self.local_seq = 0  # the host's state counts only once it has seen this message
        # (the host's latest telemetry, when it came): one attribute, so a reader sees a matching pair
        self._telemetry_in: tuple[dict[str, Any] | None, float] = (None, time.monotonic())
        self._telemetry: tuple[dict[str, Any] | None, Telemetry] = (None, Telemetry((math.nan,) * 3, math.nan, None,
                                                                                   math.inf))  # (made from, made)
        self._counters: dict[str, Any] | None = None

    def set_phase(self, phase: str, seq: int) -> None:
        if self.phase not in (LOST, CLOSED):
            self.phase, self.local_seq = phase, seq

    def update(self, state: dict[str, Any], acked: int, now_s: float) -> None:
        if acked >= self.local_seq and self.phase not in (LOST, CLOSED):
            self.phase, self.streaming = state["phase"], bool(state["streaming"])
        # Kept raw: states come at 20 Hz per drone, the runtime reads telemetry at 10 Hz.
        self._telemetry_in = (state["telemetry"], now_s)
        self._counters = state["counters"]

    def telemetry(self) -> Telemetry:
        """The latest telemetry the host sent (its age includes the trip)."""
        raw, at_s = self._telemetry_in
        made = self._telemetry
        if raw is not None and raw is not made[0]:
            fields = {k: v for k, v in raw.items() if k in Telemetry.__dataclass_fields__}
            fields["pos_m"] = tuple(fields.get("pos_m", (math.nan,) * 3))
            made = self._telemetry = (raw, Telemetry(**fields))
        t = made[1]  # replace(): fields added to Telemetry (flightday's pm.state ...) pass through
        return dataclasses.replace(t, age_s=t.age_s + time.monotonic() - at_s)

    def counters(self) -> DroneCounters:
        """The host's latest counters of this drone."""
        c = dict(self._counters or {})
        if not c:
            return DroneCounters(self.index, self.uri, self.phase, 0, 0, 0, 0, 0, 0, 0, math.inf, None, 0.0)
        c["phase"] = self.phase
        return DroneCounters(**{k: c[k] for k in DroneCounters.__dataclass_fields__})



class _Host:
    """One link host as the runtime sees it."""

    def __init__(self, name: str, remote: bool, indices: list[int]) -> None:
        self.name, self.remote, self.indices = name, remote, indices
        self.pub: Any = None
        self.process: subprocess.Popen | None = None
        self.joined = threading.Event()
        self.last_heard_s = -math.inf
        self.last_sent_s = -math.inf
        self.connected = False
        self.lost = False
        self.released = False  # it lost us, landed its drones and left this run
        self.seq = itertools.count(1)


def _why_not_joined(h: _Host, config: SwarmLinkConfig) -> str:
    if h.process is None:
        return (f"link host '{h.name}' did not join within {config.host_start_timeout_s:.0f} s; start "
                f"`swarmtouch link-host --connect tcp/THIS-MACHINE:{config.listen.rsplit(':', 1)[-1]} --name {h.name}` "
                "on its machine")
    code = h.process.poll()
    if code is not None:
        return f"link host '{h.name}' (started here) exited with code {code} before joining; see its messages above"
    return (f"link host '{h.name}' (started here) did not join within {config.host_start_timeout_s:.0f} s; "
            "raise swarm_link.host_start_timeout_s on a loaded machine")


def _spawn_host(name: str, endpoint: str) -> subprocess.Popen:
    """``swarmtouch link-host`` on this machine, with this process's swarmtouch on its path."""
    import swarmtouch

    root = str(Path(swarmtouch.__file__).resolve().parents[1])
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([root, *filter(None, [os.environ.get("PYTHONPATH")])]))
    return subprocess.Popen([sys.executable, "-m", "swarmtouch.commands.link_host", "--connect", endpoint,
                             "--name", name, "--once"], env=env, stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL)  # its one "waiting" line is not the caller's output; errors go to stderr


def _stop_process(process: subprocess.Popen) -> None:
    try:
        process.wait(timeout=5.0)  # it exits by itself after close
    except subprocess.TimeoutExpired:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
