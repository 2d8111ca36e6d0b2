"""``swarmtouch sim replay-flight FOLDER|BAG``: the simulator against a recorded real flight.

Replays the flight's position setpoints into the simulated Crazyflies (lockstep, in seconds),
prints the sim-versus-real RMS per drone and axis next to the best two-parameter lag model,
and writes a plot of real versus simulated paths (x-y, and each axis over time).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

GROUP = "sim"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "replay-flight", help="replay a recorded real flight in the simulator and compare paths",
        description="Replay a flight folder (cfN_setpoint.csv + cfN_vicon.csv) or a ROS bag "
                    "(/cfN_sp + /vicon/cfN/cfN) into the simulated swarm.")
    parser.add_argument("flight", type=Path, help="flight folder or ROS bag")
    parser.add_argument("--drone", action="append", help="only this drone (repeatable; default all)")
    parser.add_argument("--controller", choices=("mellinger", "pid"), default="mellinger",
                        help="firmware controller to simulate (default mellinger, as these flights)")
    parser.add_argument("--plot", type=Path, help="plot file (default FLIGHT_NAME-replay.png here)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from swarmtouch_sim.swarm.flight_replay import (crazyflie_ros_vicon_config, fit_lag_model,
                                                    load_flight, replay_flight)

    if not args.flight.exists():
        print(f"swarmtouch sim replay-flight: {args.flight}: no such file or folder; "
              "give a flight folder or a ROS bag", file=sys.stderr)
        return 2
    try:
        flight = load_flight(args.flight)
        drones = args.drone or flight.drones
        config = crazyflie_ros_vicon_config(len(drones), ((0.0, 0.0, 1.0),) * len(drones))
        config = replace(config, controller=replace(config.controller, kind=args.controller))
        result = replay_flight(flight, drones, config)
    except ValueError as exc:
        print(f"swarmtouch sim replay-flight: {exc}", file=sys.stderr)
        return 2
    print(f"{flight.name}: {len(drones)} drone(s), {args.controller} controller, "
          f"{max(result.times_s[d][-1] for d in drones):.1f} s")
    print("drone   rms x [cm]  rms y [cm]  rms z [cm]  rms xy [cm]  lag model xy [cm] (dead, lag s)")
    for d in drones:
        x, y, z, xy, _ = result.rms_m(d)
        lag_rms, dead_s, lag_s = fit_lag_model(flight, d)
        print(f"{d:6s}  {100 * x:10.2f}  {100 * y:10.2f}  {100 * z:10.2f}  {100 * xy:11.2f}  "
              f"{100 * lag_rms:17.2f} ({dead_s:.3f}, {lag_s:.3f})")
    out = args.plot or Path(f"{flight.name}-replay.png")
    plot_replay(result, drones, out)
    print(f"plot: {out}")
    return 0


def plot_replay(result, drones: list[str], out: Path) -> None:
    """Real versus simulated paths: x-y per drone, and x, y, z over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(13, 8), constrained_layout=True)
    grid = fig.add_gridspec(3, 2, width_ratios=(1, 1.6))
    top = fig.add_subplot(grid[:, 0])
    axes = [fig.add_subplot(grid[k, 1]) for k in range(3)]
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for n, d in enumerate(drones):
        c = colours[n % len(colours)]
        real, sim, t = result.real_m[d], result.sim_m[d], result.times_s[d]
        sp = result.flight.setpoints[d]
        top.plot(real[:, 0], real[:, 1], color=c, label=f"{d} real")
        top.plot(sim[:, 0], sim[:, 1], color=c, ls="--", label=f"{d} sim")
        for k, axis in enumerate("xyz"):
            axes[k].plot(t, real[:, k], color=c, label=f"{d} real")
            axes[k].plot(t, sim[:, k], color=c, ls="--", label=f"{d} sim")
            axes[k].plot(sp.t_s, sp.pos_m[:, k], color=c, ls="none", marker=".", ms=2, alpha=0.5,
                         label=f"{d} setpoint")
            axes[k].set_ylabel(f"{axis} [m]")
    top.set_xlabel("x [m]")
    top.set_ylabel("y [m]")
    top.set_aspect("equal", adjustable="datalim")
    fig.suptitle(f"{result.flight.name}: real (solid) vs simulated (dashed)")
    top.legend(fontsize=7)
    axes[-1].set_xlabel("time [s]")
    axes[0].legend(fontsize=7, ncol=3)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)
