"""``swarmtouch plot RUN... --compare``: several runs overlaid (e.g. with and without the glove).

Each run gets one colour; each quantity its own panel on a shared time axis (seconds since
guidance started), since twin axes would double with every run.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Sequence

import numpy as np

from swarmtouch.figures import FigureOptions
from swarmtouch.runlog import load_run
from swarmtouch.runtime.plots import (PlotError, check_axis, distance, drone_names, finish, main_axis, plt,
                                      root_link, time_window, times)

COMPARE_STEMS = ("compare_fig3_velocity_vs_impedance", "compare_fig4_hand_goal_actual",
                 "compare_fig6_distance_vs_velocity", "compare_fig7_positions")


def run_label(path: Path) -> str:
    """A run's name without the UTC stamp of its directory (``20261215-072704-demo`` -> ``demo``)."""
    return re.sub(r"^\d{8}-\d{6}-", "", Path(path).name) or Path(path).name


def _labels(paths: Sequence[Path], labels: Sequence[str] | None) -> list[str]:
    if labels:
        if len(labels) != len(paths):
            raise PlotError(f"--labels gives {len(labels)} names for {len(paths)} runs: give one per run")
        return list(labels)
    short = [run_label(p) for p in paths]
    return short if len(set(short)) == len(short) else [Path(p).name for p in paths]


def _compare_panels(runs, windows, names, axis, panels, options, out_dir, stem, written) -> None:
    fig, axes = plt.subplots(len(panels), 1, figsize=options.size_in(1, 0.45 * len(panels) + 0.2), sharex=True,
                             layout="constrained", squeeze=False)
    for ax, (ylabel, series) in zip(axes[:, 0], panels):
        for k, (run, w, name) in enumerate(zip(runs, windows, names)):
            for style, (what, values) in zip(("-", "--", ":"), series(run, w)):
                ax.plot(times(run, w), values, style, color=f"C{k}", label=f"{name}: {what}" if what else name)
        ax.set_ylabel(ylabel)
        ax.legend(loc="best")
    axes[-1, 0].set_xlabel("time since guidance started [s]")
    finish(fig, out_dir, stem, options, written)


def plot_compare(run_dirs: Sequence[Path], out_dir: Path | None = None, axis: str | None = None,
                 options: FigureOptions = FigureOptions(), from_s: float | None = None, to_s: float | None = None,
                 labels: Sequence[str] | None = None) -> list[Path]:
    """Overlay several runs (e.g. with and without the glove): Fig. 3, 4, 6 and 7 with one colour per run.

    Twin axes would double with every run, so each quantity gets its own panel on a shared time
    axis instead. Written to ``out_dir`` (default ``FIRST_RUN/plots/compare``).
    """
    if len(run_dirs) < 2:
        raise PlotError("--compare needs at least two run directories")
    runs = [load_run(p) for p in run_dirs]
    names = _labels(run_dirs, labels)
    axis = check_axis(axis or main_axis(runs[0]))
    windows = [time_window(r, from_s, to_s) for r in runs]
    out_dir = Path(out_dir) if out_dir is not None else Path(run_dirs[0]) / "plots" / "compare"
    written: list[Path] = []

    def hand_v(run, w):
        return [("", run.column(f"hand_v{axis}_mps")[w.mask])]

    def root_imp(run, w):
        return [("", run.column(f"{root_link(run, drone_names(run)[0])}{axis}_m")[w.mask])]

    def first_track(run, w):
        first = drone_names(run)[0]
        return [("hand", run.column(f"hand_{axis}_m")[w.mask]),
                (f"{first} actual", run.column(f"pos_{first}_{axis}_m")[w.mask])]

    def tracking_error(run, w):
        first = drone_names(run)[0]
        goal, actual = run.column(f"goal_{first}_{axis}_m"), run.column(f"pos_{first}_{axis}_m")
        return [("", np.abs(goal[w.mask] - actual[w.mask]))]

    def first_last(run, w):
        return [("", distance(run, axis, w.mask))]

    def ends(run, w):
        drones = drone_names(run)
        return [(d, run.column(f"pos_{d}_{axis}_m")[w.mask]) for d in (drones[0], drones[-1])]

    with options.context():
        _compare_panels(runs, windows, names, axis, [(f"hand velocity {axis} [m/s]", hand_v),
                                                     (f"impedance term {axis} [m]", root_imp)],
                        options, out_dir, COMPARE_STEMS[0], written)
        _compare_panels(runs, windows, names, axis, [(f"position {axis} [m]", first_track),
                                                     (f"|goal - actual| {axis} [m]", tracking_error)],
                        options, out_dir, COMPARE_STEMS[1], written)
        _compare_panels(runs, windows, names, axis, [(f"hand velocity {axis} [m/s]", hand_v),
                                                     (f"first-last distance {axis} [m]", first_last)],
                        options, out_dir, COMPARE_STEMS[2], written)
        _compare_panels(runs, windows, names, axis, [(f"position {axis} [m]", ends)],
                        options, out_dir, COMPARE_STEMS[3], written)
    return written
