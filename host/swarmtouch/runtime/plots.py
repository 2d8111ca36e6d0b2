"""The paper's figures from a run directory (``swarmtouch plot RUN_DIR``).

- ``fig3_velocity_vs_impedance``: hand velocity [m/s, left axis] and the hand->drone-1
  impedance term [m, right axis] (Fig. 3);
- ``fig4_hand_goal_actual``: hand, drone 1 goal and drone 1 actual position (Fig. 4);
- ``fig5_formation_snapshots``: the formation at three instants of the fastest sweep, on shared
  axes with equal aspect: drones, their links as edges, goals, the hand and its velocity arrow,
  obstacles when the run has any (Fig. 5);
- ``fig6_distance_vs_velocity``: hand velocity [m/s, left] and the drone 1 - last drone distance
  [m, right] (Fig. 6);
- ``fig7_positions``: positions of drone 1, the last drone and the hand (Fig. 7);
- ``patterns``: the patterns sent to the glove over time, with the glove's own events;
- ``fig5_obstacles`` (runs with obstacles): Fig. 5 seen from above at the instants the obstacles
  pushed the formation most, with every obstacle's cylinder (filled) and keep-out circle (dashed),
  the drones' tracks, goals and the hand.

Several runs overlaid: :mod:`swarmtouch.runtime.compare_plots`.

Each is written in every format of :class:`~swarmtouch.figures.FigureOptions` (PNG, PDF, SVG),
without a "Fig. N" title: the caption is the paper's; the file name keeps the number.

Time is seconds since guidance started (so overlaid runs line up). By default
the figures show guidance only, without the still tail after the hand's last move
(:func:`default_window`); ``--from/--to`` choose any window on that clock (negative times show
takeoff). The paper plots the Y axis; by default the axis along which the hand moved most is used.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import matplotlib

matplotlib.use("Agg")  # files only: no display needed (CI, SSH)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from swarmtouch.figures import FigureOptions  # noqa: E402
from swarmtouch.runlog import RunData, load_run  # noqa: E402

AXES = "xyz"
PATTERN_COLOURS = {"CD": "#1f77b4", "CI": "#aec7e8", "CC": "#9edae5", "ED": "#d62728", "EI": "#ff9896", "EC": "#ffbb78",
                   "CL": "#2ca02c", "CR": "#98df8a", "EL": "#9467bd", "ER": "#c5b0d5", "NONE": "#cccccc"}
HAND_STILL_MPS = 0.05
"""The hand counts as still below this speed (the estimator's noise at rest is ~0.01 m/s)."""
SETTLE_S = 3.0
"""Shown after the hand's last move: the formation contracts back within ~2 s (K/M = 11 s^-2)."""
VELOCITY_ARROW_S = 0.5
"""Fig. 5's hand arrow is the distance the hand covers in this time at its current velocity."""
FIGURE_STEMS = ("fig3_velocity_vs_impedance", "fig4_hand_goal_actual", "fig5_formation_snapshots",
                "fig6_distance_vs_velocity", "fig7_positions", "patterns")
_VELOCITY_COLOUR, _SECOND_COLOUR = "C0", "C3"


class PlotError(ValueError):
    """The run cannot be plotted (e.g. it never reached guidance); the message says why."""


@dataclass(frozen=True)
class Window:
    """The part of a run a figure shows.

    Attributes
    ----------
    mask : ndarray of bool
        Ticks inside the window.
    t0_s : float
        Run time at which guidance started: the figures' time zero [s].
    """

    mask: np.ndarray
    t0_s: float


def drone_names(run: RunData) -> list[str]:
    return [c[len("goal_"):-len("_x_m")] for c in run.ticks if c.startswith("goal_") and c.endswith("_x_m")]


def _guidance_mask(run: RunData) -> np.ndarray:
    mask = run.column("phase") == "guidance"
    if not mask.any():
        raise PlotError(f"{run.path}: the run has no guidance ticks to plot (phases: "
                        f"{' -> '.join(e['name'] for e in run.events_of('phase'))})")
    return mask


def _hand_speed(run: RunData) -> np.ndarray:
    return np.sqrt(sum(np.nan_to_num(run.column(f"hand_v{a}_mps")) ** 2 for a in AXES))


def default_window(run: RunData) -> Window:
    """Guidance only, ending :data:`SETTLE_S` after the hand's last move (not on a long still tail)."""
    mask = _guidance_mask(run)
    t = run.column("t_s")
    t0 = float(t[mask][0])
    moving = mask & (_hand_speed(run) > HAND_STILL_MPS)
    if moving.any():
        end = float(t[moving][-1]) + SETTLE_S
        mask = mask & (t <= end)
    return Window(mask, t0)


def time_window(run: RunData, from_s: float | None = None, to_s: float | None = None) -> Window:
    """The ticks from ``from_s`` to ``to_s`` [s since guidance started]; :func:`default_window` where not given.

    Raises
    ------
    PlotError
        When the window is empty or reversed.
    """
    window = default_window(run)
    if from_s is None and to_s is None:
        return window
    if from_s is not None and to_s is not None and to_s <= from_s:
        raise PlotError(f"--from {from_s:g} --to {to_s:g}: the window must end after it starts")
    t = run.column("t_s") - window.t0_s
    start = from_s if from_s is not None else float(t[window.mask][0])
    end = to_s if to_s is not None else float(t[window.mask][-1])
    shown = (t >= start) & (t <= end)
    if not shown.any():
        raise PlotError(f"{run.path}: no ticks from {start:g} s to {end:g} s after guidance started (the run "
                        f"spans {t[0]:.1f} to {t[-1]:.1f} s on that clock)")
    return Window(shown, window.t0_s)


def main_axis(run: RunData) -> str:
    """The axis along which the hand moved most during guidance."""
    mask = _guidance_mask(run)
    spans = [np.nanmax(run.column(f"hand_{a}_m")[mask]) - np.nanmin(run.column(f"hand_{a}_m")[mask]) for a in AXES]
    return AXES[int(np.nanargmax(spans))]


def times(run: RunData, w: Window) -> np.ndarray:
    return run.column("t_s")[w.mask] - w.t0_s


def root_link(run: RunData, first: str) -> str:
    prefix = f"imp_{first}_hand_"
    if not any(c.startswith(prefix) for c in run.ticks):
        raise PlotError(f"{run.path}: no impedance link from the hand to {first}")
    return prefix


def links(run: RunData) -> list[tuple[str, str]]:
    """The formation's links ``(child, parent)`` (parent a drone or ``"hand"``), from the tick columns."""
    names = [*drone_names(run), "hand"]
    pattern = re.compile(rf"^imp_({'|'.join(map(re.escape, names))})_({'|'.join(map(re.escape, names))})_x_m$")
    return [(m.group(1), m.group(2)) for c in run.ticks if (m := pattern.match(c))]


# ---------------------------------------------------------------------------------- time series


def _twin(ax, left_label: str, right_label: str):
    """A right-hand y axis; each axis's label and ticks in its line's colour, so it is clear which is which."""
    right = ax.twinx()
    ax.set_ylabel(left_label, color=_VELOCITY_COLOUR)
    ax.tick_params(axis="y", colors=_VELOCITY_COLOUR)
    right.set_ylabel(right_label, color=_SECOND_COLOUR)
    right.tick_params(axis="y", colors=_SECOND_COLOUR)
    return right


def _joint_legend(ax, *others) -> None:
    handles, labels = ax.get_legend_handles_labels()
    for other in others:
        h, lab = other.get_legend_handles_labels()
        handles, labels = handles + h, labels + lab
    ax.legend(handles, labels, loc="best")


def fig3(run: RunData, axis: str, ax, w: Window) -> None:
    t = times(run, w)
    first = drone_names(run)[0]
    ax.plot(t, run.column(f"hand_v{axis}_mps")[w.mask], color=_VELOCITY_COLOUR, label=f"hand velocity {axis}")
    right = _twin(ax, f"hand velocity {axis} [m/s]", f"impedance term {axis} [m]")
    right.plot(t, run.column(f"{root_link(run, first)}{axis}_m")[w.mask], color=_SECOND_COLOUR,
               label=f"impedance term hand-{first}")
    _joint_legend(ax, right)


def fig4(run: RunData, axis: str, ax, w: Window) -> None:
    t = times(run, w)
    first = drone_names(run)[0]
    ax.plot(t, run.column(f"hand_{axis}_m")[w.mask], label="hand")
    ax.plot(t, run.column(f"goal_{first}_{axis}_m")[w.mask], "--", label=f"{first} goal")
    ax.plot(t, run.column(f"pos_{first}_{axis}_m")[w.mask], color="gray", label=f"{first} actual")
    ax.set_ylabel(f"position {axis} [m]")
    ax.legend(loc="best")


def distance(run: RunData, axis: str, mask: np.ndarray) -> np.ndarray:
    drones = drone_names(run)
    return np.abs(run.column(f"pos_{drones[0]}_{axis}_m")[mask] - run.column(f"pos_{drones[-1]}_{axis}_m")[mask])


def fig6(run: RunData, axis: str, ax, w: Window) -> None:
    t = times(run, w)
    drones = drone_names(run)
    ax.plot(t, run.column(f"hand_v{axis}_mps")[w.mask], color=_VELOCITY_COLOUR, label=f"hand velocity {axis}")
    right = _twin(ax, f"hand velocity {axis} [m/s]", f"distance {drones[0]}-{drones[-1]} along {axis} [m]")
    right.plot(t, distance(run, axis, w.mask), color=_SECOND_COLOUR, label=f"distance {drones[0]}-{drones[-1]}")
    _joint_legend(ax, right)


def fig7(run: RunData, axis: str, ax, w: Window) -> None:
    t = times(run, w)
    drones = drone_names(run)
    for d in (drones[0], drones[-1]):
        ax.plot(t, run.column(f"pos_{d}_{axis}_m")[w.mask], label=d)
    ax.plot(t, run.column(f"hand_{axis}_m")[w.mask], color="gray", label="hand")
    ax.set_ylabel(f"position {axis} [m]")
    ax.legend(loc="best")


# ---------------------------------------------------------------------------------- Fig. 5


def snapshot_times(run: RunData, axis: str, w: Window) -> list[float]:
    """Run times of the start, peak and end of the fastest hand move inside the window."""
    t = run.column("t_s")[w.mask]
    speed = np.abs(run.column(f"hand_v{axis}_mps")[w.mask])
    if not np.isfinite(speed).any():
        return [float(t[0]), float(t[len(t) // 2]), float(t[-1])]
    peak = int(np.nanargmax(speed))
    moving = speed > 0.15 * speed[peak]
    start = peak
    while start > 0 and moving[start - 1]:
        start -= 1
    end = peak
    while end < len(t) - 1 and moving[end + 1]:
        end += 1
    return [float(t[start]), float(t[peak]), float(t[min(end + int(0.3 * (end - start)), len(t) - 1)])]


def run_obstacles(run: RunData) -> list[dict]:
    """The run's obstacle cylinders (name, radius_m, margin_m, center_m; tracked ones where first seen).

    Read from the run's ``obstacles`` and ``obstacle_positions`` events, else from its config's
    ``[[obstacles]]`` with ``center_m``. A run without obstacles gives ``[]``. The one place that
    knows where obstacles are stored.
    """
    listed = run.events_of("obstacles")
    if listed:
        placed = run.events_of("obstacle_positions")
        centres = placed[0]["centers_m"] if placed else [o.get("center_m") for o in listed[0]["obstacles"]]
        margin = float(listed[0].get("margin_m", 0.0))
        return [{**o, "center_m": c, "margin_m": margin} for o, c in zip(listed[0]["obstacles"], centres)
                if c is not None]
    found = run.config.get("obstacles", [])
    return [o for o in found if isinstance(o, Mapping) and "center_m" in o and "radius_m" in o] \
        if isinstance(found, list) else []


obstacles_of = run_obstacles


def draw_obstacles(ax, obstacles: Sequence[Mapping[str, Any]], plane: tuple[str, str]) -> int:
    """Draw obstacle cylinders seen along the formation's plane ``plane`` (two of x, y, z).

    Vertical cylinders are circles in the x-y plane, bands seen from the side. Draws nothing
    (and returns 0) when there are none; returns how many were drawn.
    """
    from matplotlib.patches import Circle

    drawn = 0
    for k, obstacle in enumerate(obstacles):
        centre = dict(zip("xy", map(float, obstacle["center_m"][:2])))
        radius = float(obstacle["radius_m"])
        label = "obstacle" if k == 0 else None
        if "z" not in plane:
            xy = (centre[plane[0]], centre[plane[1]])
            ax.add_patch(Circle(xy, radius, color="tab:brown", alpha=0.35, label=label, zorder=1))
            margin = float(obstacle.get("margin_m", 0.0))
            if margin > 0:
                ax.add_patch(Circle(xy, radius + margin, fill=False, ls="--", color="0.35", lw=0.8, zorder=1,
                                    label="keep-out" if k == 0 else None))
        else:
            across = plane[0] if plane[0] != "z" else plane[1]
            ax.axvspan(centre[across] - radius, centre[across] + radius, color="tab:brown", alpha=0.25, label=label)
        drawn += 1
    return drawn


def _plane(axis: str) -> tuple[str, str]:
    """Fig. 5's plane: the hand's main axis up the page, the other horizontal axis across."""
    return ("x", axis) if axis != "x" else ("y", "x")


def _point(run: RunData, body: str, i: int, plane: tuple[str, str], kind: str = "pos") -> np.ndarray:
    prefix = "hand" if body == "hand" else f"{kind}_{body}"
    return np.array([run.column(f"{prefix}_{a}_m")[i] for a in plane])


def fig5(run: RunData, axis: str, axes, w: Window) -> None:
    drones = drone_names(run)
    plane = _plane(axis)
    t_all = run.column("t_s")
    edges = links(run)
    obstacles = run_obstacles(run)
    shown = []
    size = plt.rcParams["lines.markersize"] ** 2  # scatter sizes follow the style's marker size
    for ax, t in zip(axes, snapshot_times(run, axis, w)):
        i = int(np.argmin(np.abs(t_all - t)))
        pos = {d: _point(run, d, i, plane) for d in drones}
        pos["hand"] = _point(run, "hand", i, plane)
        goals = np.array([_point(run, d, i, plane, "goal") for d in drones])
        labelled = set()
        for child, parent in edges:
            kind = "link to the hand" if parent == "hand" else "link"
            ax.plot(*np.array([pos[child], pos[parent]]).T, ":" if parent == "hand" else "-", color="0.55", lw=1.0,
                    zorder=2, label=None if kind in labelled else kind)
            labelled.add(kind)
        drone_xy = np.array([pos[d] for d in drones])
        for (gx, gy), (px, py) in zip(goals, drone_xy):
            ax.annotate("", xy=(gx, gy), xytext=(px, py), arrowprops={"arrowstyle": "->", "color": "red", "lw": 0.8})
        ax.scatter(*drone_xy.T, s=0.9 * size, color="black", zorder=4, label="drone")
        ax.scatter(*goals.T, s=0.8 * size, marker="x", color="red", zorder=4, label="goal")
        ax.scatter(*pos["hand"], marker="*", s=3.5 * size, color="gold", edgecolor="k", linewidths=0.5, zorder=5, label="hand")
        velocity = np.array([run.column(f"hand_v{a}_mps")[i] for a in plane]) * VELOCITY_ARROW_S
        if np.all(np.isfinite(velocity)):
            ax.quiver(*pos["hand"], *velocity, angles="xy", scale_units="xy", scale=1.0, color="darkorange",
                      width=0.012, zorder=5, label=f"hand velocity x {VELOCITY_ARROW_S:g} s")
        draw_obstacles(ax, obstacles, plane)
        ax.set_title(f"t = {t - w.t0_s:.2f} s")
        ax.set_xlabel(f"{plane[0]} [m]")
        shown += [*drone_xy, *goals, pos["hand"], pos["hand"] + np.nan_to_num(velocity)]
    points = np.array(shown)
    points = points[np.all(np.isfinite(points), axis=1)]
    low, high = points.min(axis=0), points.max(axis=0)
    centre, half = (low + high) / 2, (high - low).max() / 2 + 0.12
    for ax in axes:  # the same square window in every snapshot: shared axes, equal aspect
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_aspect("equal", adjustable="box")
    axes[0].set_ylabel(f"{plane[1]} [m]")
    handles, labels = axes[0].get_legend_handles_labels()
    axes[-1].figure.legend(handles, labels, loc="outside lower center", ncol=len(labels))


def fig5_obstacles(run: RunData, axes, w: Window) -> None:
    """Fig. 5 from above with the obstacles, at the three instants of the largest push."""
    drones = drone_names(run)
    mask = w.mask
    t_all = run.column("t_s")
    push = sum(np.nan_to_num(run.column(f"obstacle_push_{d}_m").astype(float)) for d in drones)
    push = np.where(mask, push, -1.0)
    peak = int(np.argmax(push))
    rows = np.flatnonzero(mask)
    span = max(1, len(rows) // 12)
    picks = [max(rows[0], peak - 2 * span), peak, min(rows[-1], peak + 2 * span)]
    tracks = {d: (run.column(f"pos_{d}_x_m")[mask], run.column(f"pos_{d}_y_m")[mask]) for d in drones}
    obstacles = run_obstacles(run)
    size = plt.rcParams["lines.markersize"] ** 2
    for ax, i in zip(axes, picks):
        draw_obstacles(ax, obstacles, ("x", "y"))
        for d in drones:
            ax.plot(*tracks[d], lw=0.6, alpha=0.5)
        goals = np.array([_point(run, d, i, ("x", "y"), "goal") for d in drones])
        pos = np.array([_point(run, d, i, ("x", "y")) for d in drones])
        for (gx, gy), (px, py) in zip(goals, pos):
            ax.annotate("", xy=(gx, gy), xytext=(px, py), arrowprops={"arrowstyle": "->", "color": "red", "lw": 0.8})
        ax.scatter(*pos.T, s=0.9 * size, color="black", zorder=4, label="drone")
        ax.scatter(*goals.T, s=0.8 * size, marker="x", color="red", zorder=4, label="goal")
        ax.scatter(*_point(run, "hand", i, ("x", "y")), marker="*", s=3.5 * size, color="gold", edgecolor="k",
                   linewidths=0.5, zorder=5, label="hand")
        side = run.column("side")[i] if "side" in run.ticks else ""
        ax.set_title(f"t = {t_all[i] - w.t0_s:.2f} s, push {push[i]:.2f} m"
                     + (f", {side}" if side and side != "none" else ""))
        ax.set_xlabel("x [m]")
        ax.set_aspect("equal", adjustable="datalim")
    axes[0].set_ylabel("y [m]")
    handles, labels = axes[0].get_legend_handles_labels()
    axes[-1].figure.legend(handles, labels, loc="outside lower center", ncol=len(labels))


# ---------------------------------------------------------------------------------- patterns


def pattern_timeline(run: RunData, ax, w: Window) -> None:
    sent = run.events_of("pattern")
    t = run.column("t_s")
    start, end = float(t[w.mask][0]), float(t[w.mask][-1])
    seen: dict[str, str] = {}
    for k, e in enumerate(sent):
        stop = min(sent[k + 1]["t_s"] if k + 1 < len(sent) else end, end)
        begin = max(e["t_s"], start)
        if stop <= begin:
            continue
        colour = PATTERN_COLOURS.get(e["pattern"].upper(), "#888888")
        seen.setdefault(e["pattern"], colour)
        ax.barh(1, stop - begin, left=begin - w.t0_s, color=colour, edgecolor="k", linewidth=0.4)
    glove = [e for e in run.events_of("glove_event") if start <= e["t_s"] <= end]
    starts = [e["t_s"] - w.t0_s for e in glove if e["event"] == "STARTED"]
    others = [e["t_s"] - w.t0_s for e in glove if e["event"] != "STARTED"]
    ax.plot(starts, [0] * len(starts), "^", color="k", markersize=5, linestyle="none")
    ax.plot(others, [0] * len(others), "|", color="k", markersize=9, linestyle="none")
    phases = [e for e in run.events_of("phase") if start <= e["t_s"] <= end]
    for e in phases:
        ax.axvline(e["t_s"] - w.t0_s, color="gray", lw=0.6, ls="--")
        ax.text(e["t_s"] - w.t0_s, 1.5, f" {e['name']}", fontsize="small", va="bottom")
    handles = [Patch(facecolor=c, edgecolor="k", linewidth=0.4, label=f"sent: {name}") for name, c in seen.items()]
    handles += [Line2D([], [], marker="^", color="k", linestyle="none", label="glove: pattern started"),
                Line2D([], [], marker="|", color="k", markersize=9, linestyle="none",
                       label="glove: pattern ended (finished, preempted, stopped)")]
    if phases:
        handles.append(Line2D([], [], color="gray", lw=0.6, ls="--", label="phase change"))
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.3), ncol=4)
    ax.set_yticks([0, 1], ["glove events", "patterns sent"])
    ax.set_ylim(-0.6, 1.9)
    ax.set_xlim(start - w.t0_s, end - w.t0_s)
    ax.set_xlabel("time since guidance started [s]")


# ---------------------------------------------------------------------------------- files


def finish(fig, out_dir: Path, stem: str, options: FigureOptions, written: list[Path]) -> None:
    for ax in fig.axes:
        if ax.get_label() != "<colorbar>":
            ax.grid(True, alpha=0.3)
    written += options.save(fig, out_dir, stem)
    plt.close(fig)


def check_axis(axis: str) -> str:
    if axis not in AXES:
        raise PlotError(f"axis must be x, y or z, not {axis!r}")
    return axis


def plot_run(run_dir: Path, out_dir: Path | None = None, axis: str | None = None,
             options: FigureOptions = FigureOptions(), from_s: float | None = None,
             to_s: float | None = None) -> list[Path]:
    """Draw every figure of a run; returns the files (in ``RUN_DIR/plots`` by default).

    Parameters
    ----------
    run_dir : Path
    out_dir : Path, optional
    axis : {"x", "y", "z"}, optional
        Default: the axis the hand moved along most.
    options : FigureOptions
        Formats, PNG resolution, screen or paper sizes.
    from_s, to_s : float, optional
        The time window [s since guidance started]; default :func:`default_window`.
    """
    run = load_run(run_dir)
    axis = check_axis(axis or main_axis(run))
    w = time_window(run, from_s, to_s)
    out_dir = Path(out_dir) if out_dir is not None else Path(run_dir) / "plots"
    written: list[Path] = []
    with options.context():
        for stem, draw in zip((FIGURE_STEMS[0], FIGURE_STEMS[1], FIGURE_STEMS[3], FIGURE_STEMS[4]),
                              (fig3, fig4, fig6, fig7)):
            fig, ax = plt.subplots(figsize=options.size_in(1, 0.62 if options.paper else 0.5), layout="constrained")
            draw(run, axis, ax, w)
            ax.set_xlabel("time since guidance started [s]")
            finish(fig, out_dir, stem, options, written)
        fig, axes = plt.subplots(1, 3, figsize=options.size_in(2, 0.42), sharey=True, layout="constrained")
        fig5(run, axis, axes, w)
        finish(fig, out_dir, FIGURE_STEMS[2], options, written)
        fig, ax = plt.subplots(figsize=options.size_in(2, 0.36), layout="constrained")
        pattern_timeline(run, ax, w)
        finish(fig, out_dir, FIGURE_STEMS[5], options, written)
        if run_obstacles(run) and any(f"obstacle_push_{d}_m" in run.ticks for d in drone_names(run)):
            fig, axes = plt.subplots(1, 3, figsize=options.size_in(2, 0.42), layout="constrained")
            fig5_obstacles(run, axes, w)
            finish(fig, out_dir, "fig5_obstacles", options, written)
    return written


__all__ = ["PlotError", "Window", "check_axis", "default_window", "distance", "draw_obstacles", "drone_names",
           "fig5_obstacles", "finish", "links", "main_axis", "obstacles_of", "plot_run", "root_link", "run_obstacles",
           "snapshot_times", "time_window", "times"]
