"""``swarmtouch plot RUN_DIR...``: the paper's figures from a run directory, or several runs overlaid."""

from __future__ import annotations

import argparse
from pathlib import Path

from swarmtouch.figures import add_figure_options

HELP = """\
Writes Fig. 3-7 of the paper and a pattern timeline (without "Fig. N" titles; the file names
keep the numbers). Time is seconds since guidance started; by default guidance only, without
the still tail after the hand's last move.

  swarmtouch plot runs/<run>                                   # PNG, 300 dpi, into runs/<run>/plots
  swarmtouch plot runs/<run> --format pdf,svg --style paper    # IEEE column sizes, vector
  swarmtouch plot runs/<run> --from -3 --to 12                 # a window, takeoff included
  swarmtouch plot runs/<glove> runs/<no-glove> --compare --labels glove,"no glove"
"""


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("plot", help="draw the paper's figures (PNG, PDF, SVG) from run directories",
                                   description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dirs", type=Path, nargs="+", metavar="RUN_DIR")
    parser.add_argument("--axis", choices=("x", "y", "z"), help="axis to plot (default: the one the hand moved along most)")
    parser.add_argument("--out", type=Path, help="directory for the figures (default RUN_DIR/plots, with --compare "
                                                 "RUN_DIR/plots/compare of the first run)")
    parser.add_argument("--from", dest="from_s", type=float, metavar="S", help="start [s since guidance started]")
    parser.add_argument("--to", dest="to_s", type=float, metavar="S", help="end [s since guidance started]")
    parser.add_argument("--compare", action="store_true", help="overlay the runs in one set of figures")
    parser.add_argument("--labels", help="with --compare: comma-separated names of the runs, in order")
    add_figure_options(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from swarmtouch.figures import FigureOptionError, options_from_args
    from swarmtouch.runlog.reader import RunLogError
    from swarmtouch.runtime.compare_plots import plot_compare
    from swarmtouch.runtime.plots import PlotError, plot_run

    try:
        options = options_from_args(args)
        if args.compare:
            labels = [s.strip() for s in args.labels.split(",")] if args.labels else None
            paths = plot_compare(args.run_dirs, args.out, args.axis, options, args.from_s, args.to_s, labels)
        else:
            if args.labels:
                raise PlotError("--labels names the runs of --compare: add --compare or drop --labels")
            if len(args.run_dirs) > 1 and args.out is not None:
                raise PlotError("--out with several runs would overwrite one run's figures with the next: "
                                "plot them one at a time, or add --compare")
            paths = [p for d in args.run_dirs for p in plot_run(d, args.out, args.axis, options, args.from_s, args.to_s)]
    except (RunLogError, PlotError, FigureOptionError) as exc:
        print(f"cannot plot: {exc}")
        return 2
    for path in paths:
        print(path)
    return 0
