"""Safety on goals: finite, inside the geofence, apart from each other, and moving in small steps.

:class:`GoalGuard` turns the raw goals of one tick into the goals that may be sent:

1. *Finite*: a drone whose raw goal has a NaN or inf keeps its last safe goal (``held``). Nothing
   non-finite ever leaves the guard.
2. *Geofence*: goals are clamped into the box (``geofence_clamped``).
3. *Separation*: goals closer than ``min_separation_m`` are pushed apart symmetrically along the
   line joining them (a few passes; ``separation_pushed``), then clamped into the box again.
4. *Step*: a goal moves at most ``max_goal_step_m`` from the last safe goal (``step_limited``).
   The last safe goal and the target are both inside the (convex) box, so the result is too.

Guarantees: every goal is finite and inside the geofence, and no goal moves farther than
``max_goal_step_m`` per tick. Separation is restored as well as the step and the fence allow;
the final goals still closer than ``min_separation_m`` are flagged ``too_close`` so the runtime can
react (e.g. hold or land).

Finding close pairs: all pairs for a few drones; for larger swarms a Verlet neighbour list (pairs
within ``min_separation_m + skin`` from a k-d tree) that is rebuilt only when the drones have moved,
relative to their common motion, by more than half the skin, so a formation moving as a whole
costs a cheap check per tick instead of a tree query.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from scipy.spatial import cKDTree

from swarmtouch.linear_map import differences, row_norms_sq
from swarmtouch.paramsets import ParamSet, Range, check_ranges, check_vector, ranged

_ROOM = Range(ge=-100, le=100, note="metres; a lab is well inside 100 m")

BRUTE_FORCE_MAX_DRONES = 48
"""Up to this many drones every pair is checked each tick (cheaper than any index)."""


@dataclass(frozen=True)
class SafetyParams(ParamSet):
    """Limits applied to every goal.

    Attributes
    ----------
    geofence_min_m, geofence_max_m : tuple of 3 floats
        Corners of the flight box [m; world] (default: the paper's 5 m x 5 m room, 0.2-2.5 m high).
    min_separation_m : float
        Minimum distance between two goals [m] (0 disables the check).
    max_goal_step_m : float
        Largest goal change per tick [m] (0.05 m at 80 Hz is 4 m/s).
    separation_passes : int
        Push-apart passes per tick (each resolves the pairs found in it).
    position_margin_m : float
        A measured drone position farther than this outside the geofence [m] is not trusted
        (a tracking glitch); the drone counts as untracked for that tick.
    """

    config_path: ClassVar[str] = "controller.safety"

    geofence_min_m: tuple[float, float, float] = ranged(
        (-2.5, -2.5, 0.2), items=(_ROOM, _ROOM, Range(ge=0, le=100, note="the floor is at z = 0")))
    geofence_max_m: tuple[float, float, float] = ranged(
        (2.5, 2.5, 2.5), items=(_ROOM, _ROOM, Range(gt=0, le=100)))
    min_separation_m: float = ranged(0.2, ge=0, le=5, note="0 disables the check")
    max_goal_step_m: float = ranged(0.05, gt=0, le=10, note="0.05 m at 80 Hz is 4 m/s")
    separation_passes: int = ranged(3, ge=1, le=100)
    position_margin_m: float = ranged(1.0, ge=0, le=10)

    def __post_init__(self) -> None:
        lo = check_vector("geofence_min_m", self.geofence_min_m)
        hi = check_vector("geofence_max_m", self.geofence_max_m)
        object.__setattr__(self, "geofence_min_m", lo)
        object.__setattr__(self, "geofence_max_m", hi)
        for axis, a, b in zip("xyz", lo, hi):
            if not a < b:
                raise ValueError(f"geofence_min_m: {axis} minimum {a} must be below geofence_max_m's {b}; "
                                 "swap or widen the box")
        check_ranges(self)


class SafetyFlag(enum.IntFlag):
    """Bits of :attr:`SafetyFlags.bits`, one set per drone and tick."""

    POSITION_MISSING = 1
    """The drone's measured position was not finite or far outside the geofence; its last safe
    goal stood in for it."""
    HELD = 2
    """The raw goal was not finite; the last safe goal was kept."""
    SEPARATION_PUSHED = 4
    """The goal was pushed away from a neighbour's."""
    GEOFENCE_CLAMPED = 8
    """The goal was clamped into the geofence."""
    STEP_LIMITED = 16
    """The goal change was cut to max_goal_step_m."""
    TOO_CLOSE = 32
    """The final goal is still closer than min_separation_m to another."""


@dataclass(slots=True, eq=False)
class SafetyFlags:
    """What the safety layer did this tick, one boolean per drone in each array."""

    position_missing: np.ndarray
    held: np.ndarray
    separation_pushed: np.ndarray
    geofence_clamped: np.ndarray
    step_limited: np.ndarray
    too_close: np.ndarray

    @property
    def bits(self) -> np.ndarray:
        """The flags packed per drone as :class:`SafetyFlag` bits, ``uint8`` of shape ``(n_drones,)``."""
        out = np.zeros(self.held.shape, dtype=np.uint8)
        for flag, mask in zip(SafetyFlag, (self.position_missing, self.held, self.separation_pushed,
                                           self.geofence_clamped, self.step_limited, self.too_close)):
            out[mask] |= np.uint8(flag)
        return out

    @property
    def any(self) -> bool:
        """Whether any flag is set for any drone."""
        return bool(self.bits.any())


class NeighbourIndex:
    """Finds the pairs of points closer than a radius, tick after tick.

    Parameters
    ----------
    n_points : int
        Number of points (fixed).
    radius_m : float
        Pairs closer than this are reported.
    skin_m : float, optional
        Extra reach of the neighbour list (default ``radius_m``); larger means fewer rebuilds and
        more pairs to check.
    """

    def __init__(self, n_points: int, radius_m: float, skin_m: float | None = None) -> None:
        self.n_points = n_points
        self.radius_m = float(radius_m)
        self.skin_m = self.radius_m if skin_m is None else float(skin_m)
        self.rebuilds = 0
        self._brute = n_points <= BRUTE_FORCE_MAX_DRONES
        self._built_at: np.ndarray | None = None
        self._differences = None
        if self._brute:
            self._i, self._j = np.triu_indices(n_points, k=1)
            # Fixed pairs: their differences as one (dense or sparse) product.
            self._differences = differences(self._i, self._j, n_points)

    def close_pairs(self, pos_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pairs ``(i, j, distance)`` with ``distance < radius_m`` (each pair once, ``i < j``).

        ``pos_m`` must be finite.
        """
        if not self._brute and self._needs_rebuild(pos_m):
            self._rebuild(pos_m)
        if len(self._i) == 0:
            return self._i, self._j, np.zeros(0)
        if self._differences is not None:
            delta = self._differences.apply(pos_m)
        else:
            delta = pos_m[self._i] - pos_m[self._j]
        dist2 = row_norms_sq(delta)
        close = dist2 < self.radius_m * self.radius_m
        if not np.count_nonzero(close):
            return self._i[:0], self._j[:0], dist2[:0]
        return self._i[close], self._j[close], np.sqrt(dist2[close])

    def _needs_rebuild(self, pos_m: np.ndarray) -> bool:
        if self._built_at is None:
            return True
        moved = pos_m - self._built_at
        # Pair distances ignore a common translation; only motion relative to it can close a gap.
        moved -= moved.mean(axis=0)
        return float(row_norms_sq(moved).max()) >= (self.skin_m / 2.0) ** 2

    def _rebuild(self, pos_m: np.ndarray) -> None:
        tree = cKDTree(pos_m, balanced_tree=False, compact_nodes=False)
        pairs = tree.query_pairs(self.radius_m + self.skin_m, output_type="ndarray")
        self._i, self._j = pairs[:, 0], pairs[:, 1]
        self._built_at = pos_m.copy()
        self.rebuilds += 1


class GoalGuard:
    """Applies :class:`SafetyParams` to the goals of every tick; holds the last safe goals.

    Parameters
    ----------
    params : SafetyParams
        The limits.
    initial_goals_m : ndarray, shape (n_drones, 3)
        Safe goals to start from (e.g. the drones' positions after takeoff). Must be finite; they
        are clamped into the geofence.
    """

    def __init__(self, params: SafetyParams, initial_goals_m: np.ndarray) -> None:
        goals = np.array(initial_goals_m, dtype=float)
        if goals.ndim != 2 or goals.shape[1] != 3:
            raise ValueError(f"initial goals must have shape (n_drones, 3), got {goals.shape}")
        if not np.isfinite(goals).all():
            raise ValueError("initial goals must be finite; start the controller when every drone is tracked")
        self.params = params
        self._lo = np.array(params.geofence_min_m)
        self._hi = np.array(params.geofence_max_m)
        self._trusted_lo = self._lo - params.position_margin_m
        self._trusted_hi = self._hi + params.position_margin_m
        self.last_goals_m = np.clip(goals, self._lo, self._hi)
        n = len(goals)
        self._neighbours = NeighbourIndex(n, params.min_separation_m) if params.min_separation_m > 0 and n > 1 else None
        # One shared, read-only all-false mask stands for "no drone flagged" (the common case).
        self._none = np.zeros(n, dtype=bool)
        self._none.setflags(write=False)

    def untrusted_positions(self, pos_m: np.ndarray) -> np.ndarray | None:
        """Drones whose measured position is not finite or is beyond the geofence's margin.

        Returns None when every position is trusted (the common case), else a boolean mask of
        shape ``(n_drones,)``.
        """
        # NaN fails both comparisons, so one bounds check finds non-finite rows too.
        inside = (pos_m >= self._trusted_lo) & (pos_m <= self._trusted_hi)
        if np.count_nonzero(inside) == inside.size:
            return None
        return ~inside.all(axis=1)

    def apply(self, raw_goals_m: np.ndarray, position_missing: np.ndarray | None = None
              ) -> tuple[np.ndarray, SafetyFlags]:
        """Make this tick's goals safe.

        Parameters
        ----------
        raw_goals_m : ndarray, shape (n_drones, 3)
            Goals from the formation [m; world]; may contain NaN/inf.
        position_missing : ndarray of bool, shape (n_drones,), optional
            Drones whose measured position was not trusted (reported in the flags; see
            :meth:`untrusted_positions`).

        Returns
        -------
        goals_m : ndarray, shape (n_drones, 3)
            Safe goals (a fresh array).
        flags : SafetyFlags
            What was done to which drone.
        """
        p = self.params
        last = self.last_goals_m
        none = self._none
        lo, hi = self._lo, self._hi
        held = fenced = pushed = limited = too_close = none
        # Clamping first finds both problems at once: NaN survives min/max and differs from itself.
        goals = np.minimum(np.maximum(raw_goals_m, lo), hi)
        outside = goals != raw_goals_m
        if np.count_nonzero(outside):
            finite = np.isfinite(raw_goals_m).all(axis=1)
            if not finite.all():
                held = ~finite
                raw_goals_m = np.where(finite[:, None], raw_goals_m, last)
                goals = np.minimum(np.maximum(raw_goals_m, lo), hi)
                outside = goals != raw_goals_m
            fenced = outside.any(axis=1)
        if self._neighbours is not None:
            i, j, dist = self._neighbours.close_pairs(goals)
            if len(i):
                goals = goals.copy()
                pushed = self._push_apart(goals, i, j, dist)
                unfenced = goals
                goals = np.minimum(np.maximum(unfenced, lo), hi)
                fenced = fenced | (goals != unfenced).any(axis=1)
        step = goals - last
        step_len2 = row_norms_sq(step)
        over = step_len2 > p.max_goal_step_m * p.max_goal_step_m
        if np.count_nonzero(over):
            limited = over
            scale = p.max_goal_step_m / np.sqrt(step_len2[over])
            goals = goals.copy()
            goals[over] = last[over] + step[over] * scale[:, None]
        if self._neighbours is not None and not (limited is none and fenced is none and pushed is none):
            i, j, _ = self._neighbours.close_pairs(goals)
            if len(i):
                too_close = np.zeros(len(goals), dtype=bool)
                too_close[i] = True
                too_close[j] = True
        self.last_goals_m = goals
        missing = none if position_missing is None else np.asarray(position_missing, dtype=bool)
        return goals, SafetyFlags(missing, held, pushed, fenced, limited, too_close)

    def _push_apart(self, goals: np.ndarray, i: np.ndarray, j: np.ndarray, dist: np.ndarray) -> np.ndarray:
        """Push the close pairs ``(i, j)`` apart in place, then re-check for a few passes.

        Returns which drones moved.
        """
        sep = self.params.min_separation_m
        pushed = np.zeros(len(goals), dtype=bool)
        for attempt in range(self.params.separation_passes):
            if attempt:
                i, j, dist = self._neighbours.close_pairs(goals)
                if len(i) == 0:
                    break
            delta = goals[i] - goals[j]
            # Coincident goals have no direction of their own: use their last safe goals', else x.
            degenerate = dist < 1e-9
            if degenerate.any():
                fallback = self.last_goals_m[i[degenerate]] - self.last_goals_m[j[degenerate]]
                norm = np.linalg.norm(fallback, axis=1, keepdims=True)
                fallback = np.where(norm > 1e-9, fallback / np.maximum(norm, 1e-12), [1.0, 0.0, 0.0])
                delta[degenerate] = fallback
                dist = np.where(degenerate, 1.0, dist)
            unit = delta / dist[:, None]
            # Half the missing distance each (plus a hair so the pair is not found again).
            half = ((sep - np.where(degenerate, 0.0, dist)) * 0.5 + 1e-9)[:, None] * unit
            shift = np.zeros_like(goals)
            np.add.at(shift, i, half)
            np.add.at(shift, j, -half)
            goals += shift
            pushed[i] = True
            pushed[j] = True
        return pushed
