"""Data shipped with the simulators: real recorded operator-hand trajectories, and the obstacle
fields (and the authors' tactile patterns) of the same three real flights."""

from __future__ import annotations

from pathlib import Path

HAND_DIR = Path(__file__).parent / "hand"
FLIGHTS_DIR = Path(__file__).parent / "flights"


def hand_trajectory_paths() -> list[Path]:
    """The recorded hand trajectories (60 Hz Vicon CSV: ``t_s,x_m,y_m,z_m,qx,qy,qz,qw``), by name."""
    return sorted(HAND_DIR.glob("*.csv"))


def flight_obstacle_paths() -> dict[str, Path]:
    """Each shared flight's ``obstacles.csv`` (``name,x_m,y_m,z_m,frames``) by flight name (the hand's file stem)."""
    return {path.parent.name: path for path in sorted(FLIGHTS_DIR.glob("*/obstacles.csv"))}
