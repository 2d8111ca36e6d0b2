"""``swarmtouch demo``: the whole system in simulation (the project's main job).

Starts the simulated swarm (4 drones, rhombus), the fake Motive server with the paper's
right-to-left sweep, and the glove emulator behind the XBee emulator, then runs the real runtime
against them through cflib, natnet and digi-xbee: preflight, takeoff, guidance, landing. At the
end: the run directory with the paper's figures, and a summary.

Every option is checked before anything starts: a wrong value is one line on stderr and exit
code 2 (usage), an unreadable hand file or run directory one line and exit code 1.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("demo", help="run the whole system in simulation")
    parser.add_argument("--guidance", type=float, default=20.0, help="seconds of guidance (default 20)")
    parser.add_argument("--takeoff", type=float, help="seconds of the takeoff (flight.takeoff_s, default 2)")
    parser.add_argument("--approach", type=float,
                        help="seconds from takeoff to the formation (flight.approach_s, default 2.5)")
    parser.add_argument("--hand", default="sweep",
                        help="sweep (paper, back and forth), figure8, hold, or a recorded hand: "
                             "a hand CSV, a flight folder, or a ROS bag")
    parser.add_argument("--hand-topic", help="the hand's topic in a --hand ROS bag (default /vicon/glove/glove)")
    parser.add_argument("--peak-speed", type=float, default=1.5, help="peak speed of synthetic hands [m/s]")
    parser.add_argument("--no-glove", action="store_true", help="fly without the glove emulator")
    parser.add_argument("--formation", default="rhombus",
                        help="rhombus (the paper's four drones), triangle, line:N or grid:RxC")
    parser.add_argument("--obstacles", type=Path, help="obstacle CSV (name,x_m,y_m[,radius_m,height_m]) to fly round")
    parser.add_argument("--runs", type=Path, default=Path("runs"), help="where run directories go")
    parser.add_argument("--no-plots", action="store_true", help="do not draw the figures at the end")
    from swarmtouch.foxglove.cli_options import add_options

    add_options(parser)
    add_console_options(parser)
    parser.set_defaults(func=run)


def add_console_options(parser: argparse.ArgumentParser) -> None:
    """``--console [PORT]`` and ``--console-host`` (shared with ``swarmtouch run``)."""
    parser.add_argument("--console", nargs="?", type=int, const=8080, default=None, metavar="PORT",
                        help="serve the operator console on http://127.0.0.1:PORT/ (default port 8080)")
    parser.add_argument("--console-host", default="127.0.0.1",
                        help="address the console listens on (not loopback: a token is printed and required)")


def usage_problem(args: argparse.Namespace) -> str | None:
    """What is wrong with the command line (the message to print), or None."""
    from swarmtouch.mocap.replay_source import SyntheticConfig
    from swarmtouch.mocap.trajectory import HAND_PROFILES
    from swarmtouch.paramsets import field_range
    from swarmtouch.runtime.config import FlightParams, LoopParams

    # The same rules as the config keys these options become.
    problem = console_problem(args)
    if problem:
        return problem
    checks = (("--guidance", args.guidance, field_range(LoopParams, "guidance_s")),
              ("--peak-speed", args.peak_speed, field_range(SyntheticConfig, "peak_speed_mps")),
              ("--takeoff", args.takeoff, field_range(FlightParams, "takeoff_s")),
              ("--approach", args.approach, field_range(FlightParams, "approach_s")))
    for option, value, rule in checks:
        if value is not None and not rule.contains(value):
            return rule.message(option, value)
    from swarmtouch_sim.world import formation_table

    try:
        formation_table(getattr(args, "formation", "rhombus"))
    except ValueError as exc:
        return f"--formation: {exc}"
    if args.hand not in HAND_PROFILES and not Path(args.hand).exists():
        return (f"--hand {args.hand!r}: neither a hand profile ({', '.join(HAND_PROFILES)}) nor an existing file; "
                "give one of those or the path of a recorded hand CSV, flight folder or ROS bag")
    return None


def console_problem(args: argparse.Namespace) -> str | None:
    """What is wrong with ``--console``/``--console-host`` (the message), or None."""
    if args.console is not None and not 0 <= args.console <= 65535:
        return f"--console {args.console}: a TCP port is 0..65535 (0 picks a free one); e.g. --console 8080"
    import ipaddress

    if args.console_host != "localhost":
        try:
            ipaddress.ip_address(args.console_host)
        except ValueError:
            return f"--console-host {args.console_host!r}: give an IP address (127.0.0.1, 0.0.0.0, ::1)"
    return None


def check_inputs(args: argparse.Namespace) -> None:
    """Refuse an unreadable hand recording or run directory (ConfigError) before anything starts."""
    from swarmtouch.paramsets import check_output_dir

    check_hand(args.hand, args.hand_topic)
    check_output_dir(args.runs, "--runs")


def check_hand(hand: str, topic: str | None) -> None:
    """Refuse a ``--hand`` that is neither a profile nor a readable recording (ConfigError)."""
    from swarmtouch.mocap.trajectory import HAND_PROFILES, load_hand_recording
    from swarmtouch.paramsets import ConfigError

    if hand not in HAND_PROFILES:
        try:  # a hand CSV, a flight folder, or a ROS bag (with --hand-topic)
            load_hand_recording(f"{hand}#{topic}" if topic else hand)
        except ValueError as exc:  # RecordingError is one
            raise ConfigError(f"--hand: {exc}") from None


def run(args: argparse.Namespace) -> int:
    """Run the demo; returns an :class:`~swarmtouch.runtime.outcome.ExitCode` (README: "Exit codes")."""
    from swarmtouch.runtime.outcome import ExitCode

    problem = usage_problem(args)
    if problem:
        print(f"swarmtouch demo: {problem}", file=sys.stderr)
        return ExitCode.USAGE
    check_inputs(args)  # a ConfigError becomes one line and exit 1 (swarmtouch.cli)

    from swarmtouch.foxglove.cli_options import live_address
    from swarmtouch_sim.demo import run_demo
    from swarmtouch.runtime.plots import plot_run
    from swarmtouch.runtime.summary import describe

    print("swarmtouch demo: simulated swarm + fake Motive + glove emulator, flown through cflib, natnet "
          "and digi-xbee\n")
    hand = f"{args.hand}#{args.hand_topic}" if args.hand_topic else args.hand
    from swarmtouch.console.session import open_console

    with open_console(args.console, args.console_host) as console_server:
        result, _ = run_demo(guidance_s=args.guidance, hand=hand, peak_speed_mps=args.peak_speed,
                             glove=not args.no_glove, run_root=args.runs, obstacles=args.obstacles,
                             formation=args.formation, keys=True, flight=flight_overrides(args),
                             foxglove=live_address(args), console_server=console_server)
    print()
    print(describe(result.summary))
    if result.exit_code in (ExitCode.INTERRUPTED, ExitCode.EMERGENCY_STOP):
        # Ctrl-C means "stop now": the figures would keep the user waiting seconds longer.
        print(f"figures: not drawn after Ctrl-C (swarmtouch plot {result.run_dir})")
    elif not args.no_plots and result.summary.get("guidance_s"):
        plots = plot_run(result.run_dir)
        print(f"figures: {plots[0].parent}")
    print(f"run directory: {result.run_dir}")
    collisions = _obstacle_collisions(result.run_dir / "world_truth.csv") if args.obstacles else 0
    if args.obstacles:
        print(f"obstacle collisions (the world's flags): {collisions}")
    # A drone inside an obstacle is a fault of the flight, even if it landed on command.
    return ExitCode.FAULT if collisions and result.exit_code == ExitCode.COMPLETED else result.exit_code


def flight_overrides(args: argparse.Namespace) -> dict:
    """The ``[flight]`` keys ``--takeoff`` and ``--approach`` set (a quicker start, e.g. for tests)."""
    options = {"takeoff_s": args.takeoff, "approach_s": args.approach}
    return {key: value for key, value in options.items() if value is not None}


def _obstacle_collisions(truth_csv: Path) -> int:
    """Samples of the world's record with a drone inside an obstacle's cylinder."""
    import csv

    if not truth_csv.exists():
        return 0  # the world died without its record
    with open(truth_csv, newline="") as handle:
        rows = csv.DictReader(handle)
        return sum(1 for row in rows for key, value in row.items() if key.endswith("_collision")
                   and not key.endswith("_drone_collision") and float(value))
