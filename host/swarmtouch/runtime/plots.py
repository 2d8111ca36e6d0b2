"""The paper's figures from a run directory, as PNG (``swarmtouch plot RUN_DIR``).

- ``fig3_velocity_vs_impedance.png``: hand velocity and the hand->drone-1 impedance term (Fig. 3);
- ``fig4_hand_goal_actual.png``: hand, drone 1 goal and drone 1 actual position (Fig. 4);
- ``fig5_formation_snapshots.png``: the formation and its goals at three instants of the fastest
  sweep (Fig. 5);
- ``fig6_distance_vs_velocity.png``: hand velocity and the drone 1 - last drone distance (Fig. 6);
- ``fig7_positions.png``: positions of drone 1, the last drone and the hand (Fig. 7);
- ``patterns.png``: the patterns sent to the glove over time, with the glove's own events;
- ``fig5_obstacles.png`` (runs with obstacles): Fig. 5 seen from above at the instants the
  obstacles pushed the formation most, with every obstacle's cylinder (filled) and keep-out
  circle (dashed), the drones' tracks, goals and the hand.

The paper plots the Y axis; by default the axis along which the hand moved most is used.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display needed (CI, SSH)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from swarmtouch.runlog import RunData, load_run  # noqa: E402

AXES = "xyz"
PATTERN_COLOURS = {"CD": "#1f77b4", "CI": "#aec7e8", "CC": "#9edae5", "ED": "#d62728", "EI": "#ff9896", "EC": "#ffbb78",
                   "CL": "#2ca02c", "CR": "#98df8a", "EL": "#9467bd", "ER": "#c5b0d5", "NONE": "#cccccc"}


class PlotError(ValueError):
    """The run cannot be plotted (e.g. it never reached guidance); the message says why."""


def _drones(run: RunData) -> list[str]:
    return [c[len("goal_"):-len("_x_m")] for c in run.ticks if c.startswith("goal_") and c.endswith("_x_m")]


def _guidance(run: RunData) -> np.ndarray:
    mask = run.column("phase") == "guidance"
    if not mask.any():
        raise PlotError(f"{run.path}: the run has no guidance ticks to plot (phases: "
                        f"{' -> '.join(e['name'] for e in run.events_of('phase'))})")
    return mask


def main_axis(run: RunData) -> str:
    """The axis along which the hand moved most during guidance."""
    mask = _guidance(run)
    spans = [np.nanmax(run.column(f"hand_{a}_m")[mask]) - np.nanmin(run.column(f"hand_{a}_m")[mask]) for a in AXES]
    return AXES[int(np.nanargmax(spans))]


def _series(run: RunData, column: str, mask: np.ndarray) -> np.ndarray:
    return run.column(column)[mask]


def _root_link(run: RunData, first: str) -> str:
    prefix = f"imp_{first}_hand_"
    if not any(c.startswith(prefix) for c in run.ticks):
        raise PlotError(f"{run.path}: no impedance link from the hand to {first}")
    return prefix


def fig3(run: RunData, axis: str, ax) -> None:
    mask = _guidance(run)
    t = _series(run, "t_s", mask)
    first = _drones(run)[0]
    ax.plot(t, _series(run, f"hand_v{axis}_mps", mask), label=f"hand velocity {axis} [m/s]")
    ax.plot(t, _series(run, f"{_root_link(run, first)}{axis}_m", mask), label=f"impedance term hand-{first} {axis} [m]")
    ax.set_title("Fig. 3: hand velocity and impedance correction")


def fig4(run: RunData, axis: str, ax) -> None:
    mask = _guidance(run)
    t = _series(run, "t_s", mask)
    first = _drones(run)[0]
    ax.plot(t, _series(run, f"hand_{axis}_m", mask), label=f"hand {axis}")
    ax.plot(t, _series(run, f"goal_{first}_{axis}_m", mask), label=f"{first} goal {axis}")
    ax.plot(t, _series(run, f"pos_{first}_{axis}_m", mask), color="gray", label=f"{first} actual {axis}")
    ax.set_ylabel("position [m]")
    ax.set_title("Fig. 4: hand, drone goal and drone position")


def _snapshot_times(run: RunData, axis: str) -> list[float]:
    """Start, peak and end of the fastest hand move."""
    mask = _guidance(run)
    t = _series(run, "t_s", mask)
    speed = np.abs(_series(run, f"hand_v{axis}_mps", mask))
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


def fig5(run: RunData, axis: str, axes) -> None:
    drones = _drones(run)
    t_all = run.column("t_s")
    other = "x" if axis != "x" else "y"
    for ax, t in zip(axes, _snapshot_times(run, axis)):
        i = int(np.argmin(np.abs(t_all - t)))
        hand = [run.column(f"hand_{a}_m")[i] for a in (other, axis)]
        goals = np.array([[run.column(f"goal_{d}_{a}_m")[i] for a in (other, axis)] for d in drones])
        pos = np.array([[run.column(f"pos_{d}_{a}_m")[i] for a in (other, axis)] for d in drones])
        ax.scatter(*pos.T, s=60, color="black", label="drones")
        for (gx, gy), (px, py) in zip(goals, pos):
            ax.annotate("", xy=(gx, gy), xytext=(px, py), arrowprops={"arrowstyle": "->", "color": "red"})
        ax.scatter(*goals.T, s=20, color="red", label="goals")
        ax.scatter([hand[0]], [hand[1]], marker="*", s=200, color="gold", edgecolor="k", label="hand")
        ax.set_title(f"t = {t:.2f} s")
        ax.set_xlabel(f"{other} [m]")
        ax.set_aspect("equal", adjustable="datalim")
    axes[0].set_ylabel(f"{axis} [m]")
    axes[0].legend(loc="best", fontsize="small")


def fig6(run: RunData, axis: str, ax) -> None:
    mask = _guidance(run)
    t = _series(run, "t_s", mask)
    drones = _drones(run)
    first, last = drones[0], drones[-1]
    distance = np.abs(_series(run, f"pos_{first}_{axis}_m", mask) - _series(run, f"pos_{last}_{axis}_m", mask))
    ax.plot(t, _series(run, f"hand_v{axis}_mps", mask), label=f"hand velocity {axis} [m/s]")
    ax.plot(t, distance, label=f"distance {first}-{last} along {axis} [m]")
    ax.set_title("Fig. 6: hand velocity and inter-drone distance")


def fig7(run: RunData, axis: str, ax) -> None:
    mask = _guidance(run)
    t = _series(run, "t_s", mask)
    drones = _drones(run)
    for d in (drones[0], drones[-1]):
        ax.plot(t, _series(run, f"pos_{d}_{axis}_m", mask), label=f"{d} {axis}")
    ax.plot(t, _series(run, f"hand_{axis}_m", mask), color="gray", label=f"hand {axis}")
    ax.set_ylabel("position [m]")
    ax.set_title("Fig. 7: drone and hand positions")


def pattern_timeline(run: RunData, ax) -> None:
    sent = run.events_of("pattern")
    end = float(run.column("t_s")[-1]) if len(run.column("t_s")) else 0.0
    for k, e in enumerate(sent):
        stop = sent[k + 1]["t_s"] if k + 1 < len(sent) else end
        ax.barh(1, stop - e["t_s"], left=e["t_s"], color=PATTERN_COLOURS.get(e["pattern"].upper(), "#888888"), edgecolor="k")
        ax.text(e["t_s"], 1, f" {e['pattern']}", va="center", fontsize="small")
    for e in run.events_of("glove_event"):
        ax.plot([e["t_s"]], [0], marker="|" if e["event"] != "STARTED" else "^", color="k")
        if e["event"] == "STARTED":
            ax.text(e["t_s"], -0.25, e["pattern"], fontsize="x-small", ha="center")
    for e in run.events_of("phase"):
        ax.axvline(e["t_s"], color="gray", lw=0.5)
        ax.text(e["t_s"], 1.45, e["name"], fontsize="x-small", rotation=30)
    ax.set_yticks([0, 1], ["glove events", "patterns sent"])
    ax.set_ylim(-0.6, 1.8)
    ax.set_xlabel("time [s]")
    ax.set_title("Tactile patterns")


def obstacles_of(run: RunData) -> list[dict]:
    """The run's obstacles (name, radius_m, margin_m, center_m; tracked ones where first seen)."""
    listed = run.events_of("obstacles")
    if not listed:
        return []
    placed = run.events_of("obstacle_positions")
    centres = placed[0]["centers_m"] if placed else [o["center_m"] for o in listed[0]["obstacles"]]
    margin = float(listed[0].get("margin_m", 0.0))
    return [{**o, "center_m": c, "margin_m": margin} for o, c in zip(listed[0]["obstacles"], centres) if c is not None]


def fig5_obstacles(run: RunData, axes) -> None:
    """Fig. 5 from above with the obstacles, at the three instants of the largest push."""
    mask = _guidance(run)
    drones = _drones(run)
    t_all = run.column("t_s")
    push = sum(np.nan_to_num(run.column(f"obstacle_push_{d}_m").astype(float)) for d in drones)
    push = np.where(mask, push, -1.0)
    peak = int(np.argmax(push))
    rows = np.flatnonzero(mask)
    span = max(1, len(rows) // 12)
    picks = [max(rows[0], peak - 2 * span), peak, min(rows[-1], peak + 2 * span)]
    tracks = {d: (run.column(f"pos_{d}_x_m")[mask], run.column(f"pos_{d}_y_m")[mask]) for d in drones}
    obstacles = obstacles_of(run)
    for ax, i in zip(axes, picks):
        for o in obstacles:
            (cx, cy), r = o["center_m"][:2], o["radius_m"]
            ax.add_patch(plt.Circle((cx, cy), r, color="#888888", alpha=0.6, lw=0))
            ax.add_patch(plt.Circle((cx, cy), r + o["margin_m"], fill=False, ls="--", color="#555555", lw=0.8))
        for d in drones:
            ax.plot(*tracks[d], lw=0.6, alpha=0.5)
        goals = np.array([[run.column(f"goal_{d}_{a}_m")[i] for a in "xy"] for d in drones])
        pos = np.array([[run.column(f"pos_{d}_{a}_m")[i] for a in "xy"] for d in drones])
        ax.scatter(*pos.T, s=60, color="black", label="drones", zorder=3)
        for (gx, gy), (px, py) in zip(goals, pos):
            ax.annotate("", xy=(gx, gy), xytext=(px, py), arrowprops={"arrowstyle": "->", "color": "red"})
        ax.scatter(*goals.T, s=20, color="red", label="goals", zorder=3)
        ax.scatter([run.column("hand_x_m")[i]], [run.column("hand_y_m")[i]], marker="*", s=200, color="gold",
                   edgecolor="k", label="hand", zorder=3)
        side = run.column("side")[i] if "side" in run.ticks else ""
        ax.set_title(f"t = {t_all[i]:.2f} s, push {push[i]:.2f} m" + (f", {side}" if side and side != "none" else ""))
        ax.set_xlabel("x [m]")
        ax.set_aspect("equal", adjustable="datalim")
    axes[0].set_ylabel("y [m]")
    axes[0].legend(loc="best", fontsize="small")


def plot_run(run_dir: Path, out_dir: Path | None = None, axis: str | None = None) -> list[Path]:
    """Draw every figure of a run; returns the PNG paths (in ``RUN_DIR/plots`` by default)."""
    run = load_run(run_dir)
    axis = axis or main_axis(run)
    if axis not in AXES:
        raise PlotError(f"axis must be x, y or z, not {axis!r}")
    out_dir = Path(out_dir) if out_dir is not None else Path(run_dir) / "plots"
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []

    def save(fig, name: str) -> None:
        for ax in fig.axes:
            if ax.get_legend_handles_labels()[0] and ax.get_legend() is None:
                ax.legend(loc="best", fontsize="small")
            ax.grid(True, alpha=0.3)
        fig.tight_layout()
        path = out_dir / name
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    for name, draw in (("fig3_velocity_vs_impedance.png", fig3), ("fig4_hand_goal_actual.png", fig4),
                       ("fig6_distance_vs_velocity.png", fig6), ("fig7_positions.png", fig7)):
        fig, ax = plt.subplots(figsize=(8, 4))
        draw(run, axis, ax)
        ax.set_xlabel("time [s]")
        save(fig, name)
    fig, axes = plt.subplots(1, 3, figsize=(12, 4.5))
    fig5(run, axis, axes)
    fig.suptitle("Fig. 5: formation following the hand (drones black, goals red, hand star)")
    save(fig, "fig5_formation_snapshots.png")
    fig, ax = plt.subplots(figsize=(10, 3))
    pattern_timeline(run, ax)
    save(fig, "patterns.png")
    if obstacles_of(run):
        fig, axes = plt.subplots(1, 3, figsize=(14, 5))
        fig5_obstacles(run, axes)
        fig.suptitle("Fig. 5 from above, with obstacles (cylinders grey, keep-out dashed; drones black, goals red)")
        save(fig, "fig5_obstacles.png")
    return written
