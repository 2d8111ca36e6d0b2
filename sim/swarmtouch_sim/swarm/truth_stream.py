"""The simulated swarm's true state as compact UDP datagrams, for tools in other processes.

A simulated motion-capture server in the same process reads :meth:`SimulatedSwarm.states` or
registers :meth:`SimulatedSwarm.add_state_listener`; one in another process (the swarm started
with ``swarmtouch sim swarm --truth-udp HOST:PORT``) receives these datagrams instead.

Datagram layout, little-endian: header ``<4sHHd`` (magic ``b"STTS"``, format version 1,
number of drones, simulated time in s), then per drone ``<3f4fH``: position (m, world frame),
attitude quaternion ``x, y, z, w``, and a flag word (see :data:`FLAG_BITS`).
"""

from __future__ import annotations

import socket
import struct
from dataclasses import dataclass

import numpy as np

from swarmtouch_sim.swarm.state import SwarmState

MAGIC = b"STTS"
VERSION = 1
_HEADER = struct.Struct("<4sHHd")
_DRONE = struct.Struct("<3f4fH")
#: Flag word bit of each boolean field of :class:`~swarmtouch_sim.swarm.state.SwarmState`.
FLAG_BITS = {"flying": 0, "on_ground": 1, "motors_on": 2, "crashed": 3, "locked": 4,
             "in_collision": 5, "responding": 6, "tumbled": 7}


@dataclass(frozen=True)
class TruthSample:
    """One decoded datagram: time, positions ``(n, 3)``, quaternions ``(n, 4)``, flags."""

    t_s: float
    pos_m: np.ndarray
    quat_xyzw: np.ndarray
    flags: dict[str, np.ndarray]


def encode_truth(state: SwarmState) -> bytes:
    """One datagram for a swarm state."""
    parts = [_HEADER.pack(MAGIC, VERSION, state.n_drones, state.t_s)]
    for i in range(state.n_drones):
        word = sum(1 << bit for name, bit in FLAG_BITS.items() if getattr(state, name)[i])
        parts.append(_DRONE.pack(*state.pos_m[i], *state.quat_xyzw[i], word))
    return b"".join(parts)


def decode_truth(datagram: bytes) -> TruthSample:
    """Decode one datagram.

    Raises
    ------
    ValueError
        When it is not a truth datagram of this version, or is truncated.
    """
    if len(datagram) < _HEADER.size:
        raise ValueError(f"truth datagram too short ({len(datagram)} bytes)")
    magic, version, n, t_s = _HEADER.unpack_from(datagram)
    if magic != MAGIC or version != VERSION:
        raise ValueError(f"not a version-{VERSION} swarm truth datagram (magic {magic!r}, "
                         f"version {version})")
    if len(datagram) != _HEADER.size + n * _DRONE.size:
        raise ValueError(f"truth datagram for {n} drones has {len(datagram)} bytes")
    rows = np.array([_DRONE.unpack_from(datagram, _HEADER.size + i * _DRONE.size)
                     for i in range(n)]).reshape(n, 8)
    words = rows[:, 7].astype(np.int64)
    flags = {name: (words >> bit & 1).astype(bool) for name, bit in FLAG_BITS.items()}
    return TruthSample(t_s=t_s, pos_m=rows[:, :3], quat_xyzw=rows[:, 3:7], flags=flags)


class TruthSender:
    """Sends each state it is given to one UDP address (use as a state listener)."""

    def __init__(self, host: str, port: int) -> None:
        self._addr = (host, port)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sent = 0
        self.errors = 0

    def __call__(self, state: SwarmState) -> None:
        try:
            self._sock.sendto(encode_truth(state), self._addr)
            self.sent += 1
        except OSError:
            # Nobody listening yet (ICMP unreachable): the stream is best effort, like mocap.
            self.errors += 1

    def close(self) -> None:
        """Close the socket."""
        self._sock.close()
