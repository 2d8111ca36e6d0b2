"""Cost of the simulated swarm's physics: one step and one simulated second, per swarm size.

Prints the mean cost of a physics step (500 Hz, control tick included every fifth step) for
hovering swarms of 1..50 drones, how much faster than real time lockstep runs, and the CPU
share real-time simulation needs.

Run: /work/venv/bin/python bench/bench_swarm_sim.py [--sim-seconds 5]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "sim")]

from swarmtouch_sim.swarm.config import SwarmConfig  # noqa: E402
from swarmtouch_sim.swarm.model import SwarmModel  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--sim-seconds", type=float, default=5.0)
    parser.add_argument("--drones", type=int, nargs="+", default=[1, 4, 16, 50])
    args = parser.parse_args()
    print("drones  step (us)  lockstep speed  real-time CPU")
    for n in args.drones:
        model = SwarmModel(SwarmConfig(n_drones=n, grid_spacing_m=0.5))
        for i in range(n):
            model.hl_takeoff(i, 0.5, None, 1.0)
        for _ in range(1000):  # airborne before timing
            model.step()
        steps = int(args.sim_seconds * 500)
        cpu0 = time.process_time()
        for _ in range(steps):
            model.step()
        cpu = time.process_time() - cpu0
        print(f"{n:6d}  {cpu / steps * 1e6:9.0f}  {args.sim_seconds / cpu:13.1f}x  "
              f"{100 * cpu / args.sim_seconds:12.1f}%")


if __name__ == "__main__":
    main()
