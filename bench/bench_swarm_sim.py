"""Cost of the simulated swarm's physics: one step and one simulated second, per swarm size.

Prints the mean cost of a physics step (500 Hz, control tick included every fifth step) for
hovering swarms of 1..50 drones, how much faster than real time lockstep runs, and the CPU
share real-time simulation needs.

Each size runs three configurations, all hovering on position setpoints streamed at 20 Hz:
without any latency model, the defaults (30 ms tracking latency), and the configuration
calibrated against the real flights (Mellinger, tracking at 60 Hz, 10 ms setpoint latency), so
the cost of the latency model shows as a ratio within one run. Each cost is the best of
``--repeats`` runs (the machine is shared; the minimum is the least disturbed).

Run: .venv/bin/python bench/bench_swarm_sim.py [--sim-seconds 5]
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "sim")]

from swarmtouch_sim.swarm.commander import MODE_ABS, MODE_DISABLE, Setpoint  # noqa: E402
from swarmtouch_sim.swarm.config import SwarmConfig  # noqa: E402
from swarmtouch_sim.swarm.flight_replay import crazyflie_ros_vicon_config  # noqa: E402
from swarmtouch_sim.swarm.model import SwarmModel  # noqa: E402

HOVER = (MODE_ABS, MODE_ABS, MODE_ABS, MODE_DISABLE, MODE_DISABLE, MODE_ABS)


def step_cost_s(config: SwarmConfig, sim_seconds: float) -> float:
    """CPU seconds per physics step of a swarm hovering on streamed setpoints (20 Hz)."""
    model = SwarmModel(config)
    start = model.body.pos_m.copy()
    steps = int(sim_seconds * 500)
    cpu = 0.0
    for k in range(1000 + steps):
        if k == 1000:
            cpu = time.process_time()
        if k % 25 == 0:
            for i in range(model.n):
                model.apply_setpoint(i, Setpoint(modes=HOVER, pos_m=tuple(start[i])))
        model.step()
    return (time.process_time() - cpu) / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--sim-seconds", type=float, default=5.0)
    parser.add_argument("--drones", type=int, nargs="+", default=[1, 4, 16, 50])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print("drones  config      step (us)  lockstep speed  real-time CPU  vs no latency")
    for n in args.drones:
        grid = SwarmConfig(n_drones=n, grid_spacing_m=0.5).start_positions_m()
        grid[:, 2] = 1.0
        start = tuple(map(tuple, grid.tolist()))
        default = SwarmConfig(n_drones=n, initial_positions_m=start)
        no_latency = replace(default, estimator=replace(default.estimator, measurement_latency_s=0.0))
        base = None
        for name, config in (("no latency", no_latency), ("default", default),
                             ("calibrated", crazyflie_ros_vicon_config(n, start))):
            cost = min(step_cost_s(config, args.sim_seconds) for _ in range(args.repeats))
            base = base or cost
            print(f"{n:6d}  {name:10s}  {cost * 1e6:9.0f}  {1 / (500 * cost):13.1f}x  "
                  f"{100 * 500 * cost:12.1f}%  {cost / base:9.2f}x")

if __name__ == "__main__":
    main()
