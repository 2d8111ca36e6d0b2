"""``swarmtouch plot RUN_DIR``: the paper's figures from a run directory."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("plot", help="draw the paper's figures (PNG) from a run directory")
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--axis", choices=("x", "y", "z"), help="axis to plot (default: the one the hand moved along most)")
    parser.add_argument("--out", type=Path, help="directory for the PNGs (default RUN_DIR/plots)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from swarmtouch.runlog.reader import RunLogError
    from swarmtouch.runtime.plots import PlotError, plot_run

    try:
        paths = plot_run(args.run_dir, args.out, args.axis)
    except (RunLogError, PlotError) as exc:
        print(f"cannot plot: {exc}")
        return 2
    for path in paths:
        print(path)
    return 0
