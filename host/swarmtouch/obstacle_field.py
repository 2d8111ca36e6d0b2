"""Obstacles in the config and their geometry now: vertical cylinders, fixed or tracked.

``[[obstacles]]`` entries (:class:`ObstacleSpec`), ``[controller.obstacles]``
(:class:`AvoidanceParams`), obstacle CSV files (the shared flights' ``obstacles.csv``) and
:class:`ObstacleField`, which the avoider (:mod:`swarmtouch.obstacles`) and the plots read.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from swarmtouch.paramsets import ConfigError, ParamSet, check_ranges, check_vector, ranged, require_mapping


@dataclass(frozen=True)
class ObstacleSpec(ParamSet):
    """One ``[[obstacles]]`` entry: a vertical cylinder, fixed or tracked.

    Attributes
    ----------
    name : str
        Shown in logs and plots.
    radius_m : float
        Cylinder radius in x-y [m] (the authors' obstacles: 0.27 m).
    center_m : tuple of 2 float, optional
        Fixed centre ``[x, y]`` [m; world]. Exactly one of ``center_m`` and ``body``.
    body : str, optional
        Rigid body of the motion capture whose position is the centre, every frame.
    height_m : float, optional
        Top of the cylinder above the floor [m]; without it the cylinder reaches the ceiling.
    """

    config_path: ClassVar[str] = "obstacles"

    name: str
    radius_m: float = ranged(gt=0, le=100)
    center_m: tuple[float, float] | None = ranged(None, ge=-1000, le=1000)
    body: str | None = None
    height_m: float | None = ranged(None, gt=0, le=100)

    def __post_init__(self) -> None:
        if not self.name:
            raise ValueError("name: must not be empty; name the obstacle (it appears in logs and plots)")
        check_ranges(self)
        if (self.center_m is None) == (self.body is None):
            raise ValueError("center_m: give exactly one of center_m = [x, y] (a fixed obstacle) or "
                             "body = \"...\" (tracked by the motion capture)")
        if self.center_m is not None:
            object.__setattr__(self, "center_m", check_vector("center_m", self.center_m, 2))


@dataclass(frozen=True)
class AvoidanceParams(ParamSet):
    """How goals avoid obstacles (``[controller.obstacles]``).

    Attributes
    ----------
    margin_m : float
        Clearance added to every obstacle's radius [m]: no goal comes closer to a centre than
        ``radius_m + margin_m``.
    side_hysteresis_deg : float
        Within this angle of diametrically opposite, a drone keeps the side it goes round by
        (so a goal crossing an obstacle's centre does not flip it from side to side) [deg].
    max_arc_speed_mps : float
        Fastest a goal walks along a keep-out circle [m/s]. A drone lags its goal (the shared
        flights: ~0.2 s) and cuts inside a curve: a first-order lag of 0.18 s on a 0.37 m circle
        keeps 93 % of the radius at 0.8 m/s, and came 0.17 m from a centre at the 4 m/s of
        ``max_goal_step_m`` (measured on the shared flights).
    max_passes : int
        Straight and arc segments one goal may walk per tick (a goal rounding a blob of
        overlapping obstacles needs one per circle).
    """

    config_path: ClassVar[str] = "controller.obstacles"

    margin_m: float = ranged(0.1, ge=0, le=10)
    side_hysteresis_deg: float = ranged(30.0, ge=0, lt=90)
    max_arc_speed_mps: float = ranged(0.8, gt=0, le=10)
    max_passes: int = ranged(4, ge=1, le=64)

    def __post_init__(self) -> None:
        check_ranges(self)


def obstacles_from_config(value: Any, path: str = "obstacles") -> tuple[ObstacleSpec, ...]:
    """The ``[[obstacles]]`` array of a config (absent: no obstacles).

    Raises
    ------
    ConfigError
        Naming ``obstacles[i].key`` and the fix, for a bad entry or a repeated name.
    """
    if value is None:
        return ()
    if not isinstance(value, (list, tuple)):
        raise ConfigError(f"{path}: must be an array of tables ([[obstacles]] entries), got {type(value).__name__}")
    specs = tuple(ObstacleSpec.from_mapping(require_mapping(entry, f"{path}[{i}]"), f"{path}[{i}]")
                  for i, entry in enumerate(value))
    seen: set[str] = set()
    for i, spec in enumerate(specs):
        if spec.name in seen:
            raise ConfigError(f"{path}[{i}].name: {spec.name!r} is used twice; give every obstacle its own name")
        seen.add(spec.name)
    return specs


def read_obstacles_csv(path: str | Path, radius_m: float = 0.27, height_m: float | None = None
                       ) -> tuple[ObstacleSpec, ...]:
    """Fixed obstacles from a CSV with ``name,x_m,y_m`` columns (the shared flights' ``obstacles.csv``).

    Optional columns ``radius_m`` and ``height_m`` override the defaults per row.

    Raises
    ------
    ConfigError
        If the file cannot be read or a row is not valid, naming the file, the line and the fix.
    """
    try:
        with open(path, newline="") as handle:
            rows = list(csv.DictReader(handle))
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror}); check the path") from None
    specs = []
    for line, row in enumerate(rows, start=2):
        try:
            radius = float(row.get("radius_m") or radius_m)
            height = row.get("height_m")
            specs.append(ObstacleSpec(row["name"], radius, (float(row["x_m"]), float(row["y_m"])),
                                      height_m=float(height) if height else height_m))
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"{path}: line {line}: {exc}; each row needs name,x_m,y_m "
                              "(optional radius_m,height_m) as numbers") from None
    if not specs:
        raise ConfigError(f"{path}: no obstacles; the file needs a header name,x_m,y_m and one row per obstacle")
    return tuple(specs)


class ObstacleField:
    """The obstacles' geometry now: centres (fixed or tracked), keep-out radii and tops.

    Parameters
    ----------
    specs : sequence of ObstacleSpec
        The obstacles.
    margin_m : float
        Added to every radius for the keep-out circles.
    """

    def __init__(self, specs: Sequence[ObstacleSpec], margin_m: float = 0.1) -> None:
        self.specs = tuple(specs)
        self.names = tuple(s.name for s in self.specs)
        m = len(self.specs)
        self.centers_m = np.full((m, 2), np.nan)
        for k, spec in enumerate(self.specs):
            if spec.center_m is not None:
                self.centers_m[k] = spec.center_m
        self.radii_m = np.array([s.radius_m for s in self.specs], dtype=float).reshape(m)
        self.keep_out_m = self.radii_m + float(margin_m)
        self.tops_m = np.array([math.inf if s.height_m is None else s.height_m for s in self.specs],
                               dtype=float).reshape(m)
        self._bodies = {s.body: k for k, s in enumerate(self.specs) if s.body is not None}

    def __len__(self) -> int:
        return len(self.specs)

    @property
    def bodies(self) -> tuple[str, ...]:
        """Rigid-body names of the tracked obstacles."""
        return tuple(self._bodies)

    @property
    def unknown(self) -> tuple[str, ...]:
        """Tracked obstacles not seen yet (not avoided until they are)."""
        return tuple(self.names[k] for k in range(len(self)) if not math.isfinite(self.centers_m[k, 0]))

    def update_bodies(self, positions_m: Mapping[str, Any]) -> None:
        """Move tracked obstacles to this frame's positions (``{body: (x, y, z)}``; others ignored)."""
        for body, k in self._bodies.items():
            pos = positions_m.get(body)
            if pos is not None and math.isfinite(pos[0]) and math.isfinite(pos[1]):
                self.centers_m[k, 0] = pos[0]
                self.centers_m[k, 1] = pos[1]

    def inside(self, pos_m: np.ndarray, clearance_m: np.ndarray | None = None) -> np.ndarray:
        """Which points lie inside which cylinder, ``(n_points, n_obstacles)`` bool.

        ``clearance_m`` per obstacle is the radius tested (default the cylinders' own radii).
        """
        pos = np.atleast_2d(np.asarray(pos_m, dtype=float))
        radius = self.radii_m if clearance_m is None else clearance_m
        delta = pos[:, None, :2] - self.centers_m[None, :, :]
        dist2 = np.einsum("nmk,nmk->nm", delta, delta)
        below = pos[:, 2:3] < self.tops_m[None, :] if pos.shape[1] > 2 else True
        return (dist2 < radius[None, :] ** 2) & below
