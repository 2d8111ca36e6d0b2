"""``swarmtouch demo``: the whole system in simulation (the project's main job).

Starts the simulated swarm (4 drones, rhombus), the fake Motive server with the paper's
right-to-left sweep, and the glove emulator behind the XBee emulator, then runs the real runtime
against them through cflib, natnet and digi-xbee: preflight, takeoff, guidance, landing. At the
end: the run directory with the paper's figures, and a summary.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("demo", help="run the whole system in simulation")
    parser.add_argument("--guidance", type=float, default=20.0, help="seconds of guidance (default 20)")
    parser.add_argument("--hand", default="sweep",
                        help="sweep (paper, back and forth), figure8, hold, or a recorded hand CSV")
    parser.add_argument("--peak-speed", type=float, default=1.5, help="peak speed of synthetic hands [m/s]")
    parser.add_argument("--no-glove", action="store_true", help="fly without the glove emulator")
    parser.add_argument("--runs", type=Path, default=Path("runs"), help="where run directories go")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the demo; returns an :class:`~swarmtouch.runtime.outcome.ExitCode` (README: "Exit codes")."""
    from swarmtouch.runtime.demo import run_demo
    from swarmtouch.runtime.outcome import ExitCode
    from swarmtouch.runtime.plots import plot_run
    from swarmtouch.runtime.summary import describe

    print("swarmtouch demo: simulated swarm + fake Motive + glove emulator, flown through cflib, natnet "
          "and digi-xbee\n")
    result, _ = run_demo(guidance_s=args.guidance, hand=args.hand, peak_speed_mps=args.peak_speed,
                         glove=not args.no_glove, run_root=args.runs)
    print()
    print(describe(result.summary))
    if result.exit_code in (ExitCode.INTERRUPTED, ExitCode.EMERGENCY_STOP):
        # Ctrl-C means "stop now": the figures would keep the user waiting seconds longer.
        print(f"figures: not drawn after Ctrl-C (swarmtouch plot {result.run_dir})")
    elif result.summary.get("guidance_s"):
        plots = plot_run(result.run_dir)
        print(f"figures: {plots[0].parent}")
    print(f"run directory: {result.run_dir}")
    return result.exit_code
