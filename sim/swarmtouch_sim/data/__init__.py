"""Data shipped with the simulators: real recorded operator-hand trajectories."""

from __future__ import annotations

from pathlib import Path

HAND_DIR = Path(__file__).parent / "hand"


def hand_trajectory_paths() -> list[Path]:
    """The recorded hand trajectories (60 Hz Vicon CSV: ``t_s,x_m,y_m,z_m,qx,qy,qz,qw``), by name."""
    return sorted(HAND_DIR.glob("*.csv"))
