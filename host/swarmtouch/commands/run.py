"""``swarmtouch run --config FILE``: the runtime on real hardware (or anything the config names)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from swarmtouch.foxglove.cli_options import add_options as add_foxglove_options
from swarmtouch.foxglove.cli_options import live_address
from swarmtouch.paramsets import ConfigError, check_output_dir


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("run", help="fly the swarm with the hand and the glove (config file)")
    parser.add_argument("--config", type=Path, required=True, help="runtime config (see swarmtouch/configs/paper_lab.toml)")
    parser.add_argument("--dry-run", action="store_true", help="connect and run the preflight, but do not take off")
    parser.add_argument("--no-plots", action="store_true", help="do not draw the figures at the end")
    parser.add_argument("--crazyflies", type=Path, metavar="FILE",
                        help="Crazyswarm2's crazyflies.yaml: its enabled robots are the drones (replaces [[drones]])")
    parser.add_argument("--sim", action="store_true",
                        help="rehearse this config in simulation: simulated swarm, fake Motive and glove emulator "
                             "for exactly its drones, bodies and glove")
    parser.add_argument("--hand", default="sweep",
                        help="with --sim: the hand (sweep, figure8, hold, or a recorded hand CSV, flight folder, ROS bag)")
    parser.add_argument("--guidance", type=float, default=None,
                        help="with --sim: seconds of guidance (default: the config's, or 20 if it guides until Ctrl-C)")
    from swarmtouch.commands.demo import add_console_options

    add_foxglove_options(parser)
    add_console_options(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Fly; returns an :class:`~swarmtouch.runtime.outcome.ExitCode` (README: "Exit codes")."""
    # Imported here, not at the CLI's start: the runtime package pulls in cflib and the
    # controller (numpy, scipy), about 1 s of every `swarmtouch` process's start.
    from swarmtouch.runtime.outcome import ExitCode
    from swarmtouch.runtime.config import load_runtime_config
    from swarmtouch.runtime.runner import Runtime
    from swarmtouch.runtime.summary import describe
    from swarmtouch.commands.demo import console_problem
    from swarmtouch.console import session

    problem = console_problem(args)
    if problem:
        print(f"swarmtouch run: {problem}", file=sys.stderr)
        return ExitCode.USAGE
    if not args.sim and (args.hand != "sweep" or args.guidance is not None):
        print("swarmtouch run: --hand and --guidance go with --sim (a real flight has a real hand and runs "
              "until Ctrl-C or loop.guidance_s); add --sim or leave them out", file=sys.stderr)
        return ExitCode.USAGE
    try:
        config = load_runtime_config(args.config, crazyflies=args.crazyflies)
        check_output_dir(config.log_dir, "run.log_dir")
        if args.sim:
            from swarmtouch.commands.demo import check_hand

            check_hand(args.hand, None)
    except ConfigError as exc:
        print(f"config error: {exc}", file=sys.stderr)
        return ExitCode.REFUSED
    with session.open_console(args.console, args.console_host) as console_server:
        if args.sim:
            from swarmtouch_sim.rehearsal import rehearse

            print(f"swarmtouch run --sim: rehearsing {args.config} with a simulated swarm of its "
                  f"{len(config.drones)} drones, a fake Motive and the glove emulator\n")
            result = rehearse(config, hand=args.hand, guidance_s=args.guidance, dry_run=args.dry_run,
                              foxglove=live_address(args), console_server=console_server, keys=True)
        else:
            runtime = Runtime(config, dry_run=args.dry_run, foxglove=live_address(args),
                              publishers=session.publishers(console_server), keys=True)
            session.attach(console_server, runtime)
            result = runtime.run()
    print(describe(result.summary))
    if result.exit_code in (ExitCode.INTERRUPTED, ExitCode.EMERGENCY_STOP):
        print(f"figures: not drawn after Ctrl-C (swarmtouch plot {result.run_dir})")
    elif not args.no_plots and result.summary.get("guidance_s"):
        from swarmtouch.runtime.plots import plot_run

        plot_run(result.run_dir)
    print(f"run directory: {result.run_dir}")
    return result.exit_code
