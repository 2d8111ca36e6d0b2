#!/usr/bin/env python3
"""CPU the simulated world's process spends per simulated second, by part, at 4/50/100 drones.

The demo's simulator process (``swarmtouch_sim.world``) does four things per simulated second:
500 physics steps with a control tick every fifth (and a telemetry log packet per drone every
100 ms, as the runtime asks for one); 80 setpoints and 80 external positions per drone arriving
over CRTP; 80 fake-Motive frames of every drone's pose (rigid bodies, no markers, NatNet 4.1, as
the demo streams); and a truth snapshot every 20 ms. This bench runs the same code in lockstep,
without the runtime, and times each part in CPU seconds per simulated second (100 % = the part
alone needs a whole core to keep up with real time). The machine is shared: compare the sizes'
ratios within one run; each figure is the best of ``--repeats``.

    python bench/bench_sim_process.py [--drones 4 50 100] [--sim-seconds 2] [--repeats 3]
"""

from __future__ import annotations

import argparse
import socket
import struct
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "host"), str(ROOT / "sim")]

from swarmtouch_sim.mocap.scene import MocapScene  # noqa: E402
from swarmtouch_sim.mocap.server import FakeMotiveConfig, FakeMotiveServer  # noqa: E402
from swarmtouch_sim.swarm import crtp  # noqa: E402
from swarmtouch_sim.swarm.config import SwarmConfig  # noqa: E402
from swarmtouch_sim.swarm.simulator import SimulatedSwarm  # noqa: E402
from swarmtouch_sim.swarm.toc import LOG_TOC  # noqa: E402

TELEMETRY = ("stateEstimate.x", "stateEstimate.y", "stateEstimate.z", "pm.vbat", "supervisor.info", "pm.state")
_TYPE = {"stateEstimate.x": 7, "stateEstimate.y": 7, "stateEstimate.z": 7, "pm.vbat": 7,
         "supervisor.info": 2, "pm.state": 4}
STREAM_HZ, MOCAP_HZ, TRUTH_S, LOG_PERIOD_10MS = 80, 80, 0.02, 10


def _log_block_packets() -> list[bytes]:
    ids = {v.name: k for k, v in enumerate(LOG_TOC)}
    spec = b"".join(bytes([_TYPE[name]]) + struct.pack("<H", ids[name]) for name in TELEMETRY)
    return [crtp.encode(crtp.PORT_LOG, 1, bytes([6, 1]) + spec),          # CREATE_V2 block 1
            crtp.encode(crtp.PORT_LOG, 1, bytes([3, 1, LOG_PERIOD_10MS]))]  # START


class World:
    """A lockstep swarm whose drones each have a UDP peer and a telemetry block, plus fake Motive."""

    def __init__(self, n: int) -> None:
        grid = SwarmConfig(n_drones=n, grid_spacing_m=0.5).start_positions_m()
        self.swarm = SimulatedSwarm(SwarmConfig(n_drones=n, base_port=0,
                                                initial_positions_m=tuple(map(tuple, grid.tolist()))),
                                    clock="lockstep").start()
        self.names = tuple(f"cf{i + 1}" for i in range(n))
        self.peers = []
        for port in range(self.swarm.base_port, self.swarm.base_port + n):
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.setblocking(False)
            for packet in _log_block_packets():
                sock.sendto(packet, ("127.0.0.1", port))
            self.peers.append(sock)
        deadline = time.monotonic() + 10.0
        while any(self.swarm.counters(i).replies_sent < 2 for i in range(n)):
            if time.monotonic() > deadline:
                raise RuntimeError("the simulated drones did not answer the log-block setup")
            time.sleep(0.01)
        # Take off by streamed position setpoints 1 m above the grid, so the swarm flies.
        self.goal = grid + [0.0, 0.0, 1.0]
        self.scene = MocapScene(None, extra_bodies=lambda: self.swarm.body_poses(self.names))
        self.server = FakeMotiveServer(self.scene, FakeMotiveConfig(realtime=False, stream_markers=False))
        self.truth = []
        self.swarm.add_state_listener(lambda st: self.truth.append(st.pos_m[0, 2]), TRUTH_S)
        self._k = 0

    def stream_packets(self) -> list[tuple[bytes, bytes]]:
        """Per drone: a position setpoint at its goal and an extpos of its true position."""
        true = self.swarm.states().pos_m
        return [(crtp.encode(crtp.PORT_GENERIC_SETPOINT, 0, bytes([7]) + struct.pack("<ffff", *goal, 0.0)),
                 crtp.encode(crtp.PORT_LOCALIZATION, 0, struct.pack("<fff", *pos)))
                for goal, pos in zip(self.goal, true)]

    def run(self, sim_seconds: float) -> dict[str, float]:
        """CPU seconds per simulated second of each part over ``sim_seconds``."""
        cpu = {"physics": 0.0, "crtp_in": 0.0, "mocap": 0.0}
        steps_per_stream = int(round(1.0 / (STREAM_HZ * self.swarm.physics_dt_s)))
        n_steps = int(round(sim_seconds / self.swarm.physics_dt_s))
        for _ in range(n_steps):
            if self._k % steps_per_stream == 0:
                packets = self.stream_packets()
                t0 = time.process_time()
                for i, (setpoint, extpos) in enumerate(packets):
                    self.swarm.inject(i, setpoint)
                    self.swarm.inject(i, extpos)
                t1 = time.process_time()
                self.server.step()
                t2 = time.process_time()
                cpu["crtp_in"] += t1 - t0
                cpu["mocap"] += t2 - t1
            t0 = time.process_time()
            self.swarm.step()
            cpu["physics"] += time.process_time() - t0
            self._k += 1
            for sock in self.peers:  # keep the peers' buffers from filling (not timed)
                try:
                    while sock.recv(64):
                        pass
                except BlockingIOError:
                    pass
        return {k: v / sim_seconds for k, v in cpu.items()}

    def close(self) -> None:
        for sock in self.peers:
            sock.close()
        self.server.close()
        self.swarm.close()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--drones", type=int, nargs="+", default=[4, 50, 100])
    parser.add_argument("--sim-seconds", type=float, default=2.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print("CPU per simulated second, % of one core (best of repeats): physics = step incl. control tick, "
          "log packets and truth listener; crtp_in = setpoints + extpos at 80 Hz; mocap = 80 frames")
    print(f"{'drones':>6} {'physics %':>10} {'crtp_in %':>10} {'mocap %':>8} {'total %':>8} {'per drone %':>11} "
          f"{'height m':>8}")
    for n in args.drones:
        world = World(n)
        try:
            world.run(1.0)  # take off and warm up
            best = None
            for _ in range(args.repeats):
                parts = world.run(args.sim_seconds)
                best = parts if best is None else {k: min(best[k], parts[k]) for k in parts}
            height = float(np.median(world.swarm.states().pos_m[:, 2]))
        finally:
            world.close()
        total = sum(best.values())
        print(f"{n:6d} {best['physics'] * 100:10.1f} {best['crtp_in'] * 100:10.1f} {best['mocap'] * 100:8.1f} "
              f"{total * 100:8.1f} {total * 100 / n:11.3f} {height:8.2f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
