"""From takeoff to the formation: approach goals that keep their distance, paths that do not cross,
and the preflight's position checks. Pure functions of positions: no clock, no I/O.

The formation's places are the hand's position plus each drone's nominal offset. When the hand is
near a wall (or outside the room) some places fall outside the geofence; clipping each place on
its own collapses drones onto the same point (two drones once got the same goal and flew within
16 cm of each other). :func:`plan_approach` moves the *whole* formation instead, by the smallest
translation that puts every place inside the geofence, so the places keep the formation's
spacing. A formation wider than the geofence cannot be placed and is refused.

The high-level commander flies every drone's ``go_to`` on the same time scale, so at any instant
each drone is the same fraction of the way along its straight line: the closest two drones come
is a quadratic in that fraction (:func:`closest_approach_m`). Which drone takes which place is
fixed by the formation's names (drone 1 follows the hand), so the assignment cannot be changed
to avoid a crossing; when straight paths come closer than ``min_separation_m`` the plan flies in
layers instead: every drone climbs (or sinks) to a height of its own, ``min_separation_m`` apart,
crosses over at that height, and then moves vertically onto its place. The Hungarian assignment
(``scipy.optimize.linear_sum_assignment`` on squared distances) gives the advice for next time:
the placement on the floor under which straight paths would not cross (for synchronised straight
lines it is collision-free when starts and goals are far enough apart: Turpin, Michael and Kumar,
"CAPT", 2014).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Speed of the vertical legs of a layered approach [m/s] (a gentle climb).
LAYER_CLIMB_MPS = 0.4
#: Shortest leg of an approach [s].
MIN_LEG_S = 1.0
#: Preflight: a drone more than this from its ``initial_position_m`` is refused [m].
INITIAL_POSITION_TOLERANCE_M = 0.3


class ApproachError(ValueError):
    """The formation cannot be placed inside the geofence; the message says what to change."""


@dataclass(frozen=True)
class ApproachPlan:
    """How the drones get from where they hover after takeoff to their formation places.

    Attributes
    ----------
    goals_m : ndarray, shape (n, 3)
        The formation places, inside the geofence, keeping the formation's spacing.
    legs_m : tuple of ndarray
        Waypoints of every drone, one ``(n, 3)`` array per leg, flown one after the other; the
        last is ``goals_m``.
    legs_s : tuple of float
        Duration of each leg [s].
    shift_m : ndarray, shape (3,)
        How far the formation was moved to fit the geofence (zero when it fitted).
    layered : bool
        Straight paths would have come too close: the plan flies in layers.
    closest_m : float
        The closest two drones come along the plan [m].
    advice : str
        Empty, or how to place the drones so that straight paths do not cross.
    """

    goals_m: np.ndarray
    legs_m: tuple[np.ndarray, ...]
    legs_s: tuple[float, ...]
    shift_m: np.ndarray
    layered: bool
    closest_m: float
    advice: str = ""

    @property
    def duration_s(self) -> float:
        """The whole approach [s]."""
        return float(sum(self.legs_s))


def fit_inside(places_m: np.ndarray, lo_m, hi_m) -> np.ndarray:
    """The smallest translation (3,) that puts every row of ``places_m`` inside ``[lo, hi]``.

    Raises
    ------
    ApproachError
        When the places span more than the geofence on some axis.
    """
    places = np.asarray(places_m, float)
    lo, hi = np.asarray(lo_m, float), np.asarray(hi_m, float)
    need = lo - places.min(axis=0)   # > 0: some place is below the fence on that axis
    room = hi - places.max(axis=0)   # < 0: some place is above it
    if np.any(need > room + 1e-9):
        axis = "xyz"[int(np.argmax(need - room))]
        span = float(np.ptp(places, axis=0)["xyz".index(axis)])
        raise ApproachError(f"the formation spans {span:.2f} m along {axis}, more than the geofence's "
                            f"{float(hi['xyz'.index(axis)] - lo['xyz'.index(axis)]):.2f} m; widen "
                            "controller.safety.geofence_min_m/max_m or choose a smaller formation")
    return np.clip(0.0, need, room)


def closest_approach_m(start_m: np.ndarray, end_m: np.ndarray) -> tuple[float, tuple[int, int]]:
    """Closest distance of any two drones moving in step on straight lines from ``start`` to ``end``.

    Drone ``i`` is at ``start_i + s (end_i - start_i)`` for the same ``s`` in [0, 1]; for a pair,
    ``|d0 + s dd|`` is smallest at ``s = -d0.dd / |dd|^2`` (clamped to [0, 1]).

    Returns
    -------
    (distance_m, (i, j))
        The closest distance and the pair; ``(inf, (-1, -1))`` for fewer than two drones.
    """
    a, b = np.asarray(start_m, float), np.asarray(end_m, float)
    n = len(a)
    if n < 2:
        return float("inf"), (-1, -1)
    i, j = np.triu_indices(n, 1)
    d0 = a[i] - a[j]
    dd = (b[i] - a[i]) - (b[j] - a[j])
    denom = np.einsum("ij,ij->i", dd, dd)
    s = np.where(denom > 1e-12, -np.einsum("ij,ij->i", d0, dd) / np.maximum(denom, 1e-12), 0.0)
    s = np.clip(s, 0.0, 1.0)
    dist = np.linalg.norm(d0 + s[:, None] * dd, axis=1)
    k = int(np.argmin(dist))
    return float(dist[k]), (int(i[k]), int(j[k]))


def straight_assignment(start_m: np.ndarray, goals_m: np.ndarray) -> np.ndarray:
    """``perm`` with drone ``i`` best taking place ``perm[i]`` (Hungarian, squared distances)."""
    from scipy.optimize import linear_sum_assignment

    a, b = np.asarray(start_m, float), np.asarray(goals_m, float)
    cost = ((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2)
    rows, cols = linear_sum_assignment(cost)
    perm = np.empty(len(a), dtype=int)
    perm[rows] = cols
    return perm


def _layers(start_m: np.ndarray, goals_m: np.ndarray, lo_m, hi_m, min_separation_m: float) -> np.ndarray | None:
    """One height per drone, ``min_separation_m`` apart inside the fence (None if they do not fit).

    Drones whose places are higher get the higher layers, so the last, vertical legs are short.
    """
    n = len(start_m)
    lo_z, hi_z = float(lo_m[2]), float(hi_m[2])
    span = (n - 1) * min_separation_m
    if span > hi_z - lo_z:
        return None
    centre = float(np.clip(np.mean(goals_m[:, 2]), lo_z + span / 2, hi_z - span / 2))
    heights = centre - span / 2 + min_separation_m * np.arange(n)
    order = np.lexsort((np.arange(n), goals_m[:, 2]))
    out = np.empty(n)
    out[order] = heights
    return out


def _vertical_s(a: np.ndarray, b: np.ndarray) -> float:
    return max(MIN_LEG_S, float(np.max(np.abs(b[:, 2] - a[:, 2]))) / LAYER_CLIMB_MPS)


def plan_approach(hand_m, nominal_m, start_m, lo_m, hi_m, *, min_separation_m: float,
                  approach_s: float, names: tuple[str, ...] = ()) -> ApproachPlan:
    """Plan the approach from ``start_m`` (where the drones hover) to the formation around the hand.

    Parameters
    ----------
    hand_m : (3,)
        The hand's position [m].
    nominal_m : (n, 3)
        The formation's offsets from the hand [m].
    start_m : (n, 3)
        Where the drones are [m].
    lo_m, hi_m : (3,)
        The geofence.
    min_separation_m : float
        Closest two drones may come [m].
    approach_s : float
        Duration of a straight approach, and of a layered one's crossing leg [s].
    names : tuple of str
        Drone names, for the advice.

    Raises
    ------
    ApproachError
        The formation does not fit inside the geofence.
    """
    places = np.asarray(hand_m, float) + np.asarray(nominal_m, float)
    shift = fit_inside(places, lo_m, hi_m)
    goals = places + shift
    start = np.asarray(start_m, float)
    closest, pair = closest_approach_m(start, goals)
    if closest >= min_separation_m:
        return ApproachPlan(goals, (goals,), (float(approach_s),), shift, False, closest)
    names = names or tuple(f"drone {k}" for k in range(len(start)))
    perm = straight_assignment(start, goals)
    moved = [f"{names[i]} where {names[int(np.flatnonzero(perm == i)[0])]} stands"
             for i in range(len(start)) if perm[i] != i]
    advice = (f"{names[pair[0]]} and {names[pair[1]]} would pass {closest:.2f} m apart on straight paths"
              + (f"; to fly straight next time stand {', '.join(moved)}" if moved else ""))
    heights = _layers(start, goals, lo_m, hi_m, min_separation_m)
    if heights is None:  # no room for a layer each: fly straight, and say so
        return ApproachPlan(goals, (goals,), (float(approach_s),), shift, False, closest, advice)
    up = start.copy()
    up[:, 2] = heights
    across = goals.copy()
    across[:, 2] = heights
    legs = (up, across, goals)
    legs_s = (_vertical_s(start, up), float(approach_s), _vertical_s(across, goals))
    worst = min(closest_approach_m(a, b)[0] for a, b in zip((start, up, across), legs))
    return ApproachPlan(goals, legs, legs_s, shift, True, worst, advice)


def outside_geofence(names, pos_m, lo_m, hi_m, *, on_floor: bool) -> list[str]:
    """Names (with positions) of bodies outside the geofence.

    ``on_floor``: the bodies stand on the floor before takeoff, so only x, y and the ceiling count.
    """
    pos = np.asarray(pos_m, float).reshape(-1, 3)
    lo, hi = np.asarray(lo_m, float).copy(), np.asarray(hi_m, float)
    if on_floor:
        lo[2] = -np.inf
    out = []
    for name, p in zip(names, pos):
        if np.all(np.isfinite(p)) and (np.any(p < lo) or np.any(p > hi)):
            out.append(f"{name} at ({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}) m")
    return out


def preflight_position_problems(names, pos_m, hand_name: str, hand_m, lo_m, hi_m,
                                initial_m=None, tolerance_m: float = INITIAL_POSITION_TOLERANCE_M) -> list[str]:
    """What is wrong with where things stand before takeoff (empty when nothing is).

    Drones outside the geofence, the hand outside it, and drones more than ``tolerance_m`` from
    their configured ``initial_position_m`` (``initial_m``: one row or None per drone).
    """
    problems = []
    lo, hi = np.asarray(lo_m, float), np.asarray(hi_m, float)
    fence = f"[{', '.join(f'{v:g}' for v in lo)}]..[{', '.join(f'{v:g}' for v in hi)}] m"
    drones = outside_geofence(names, pos_m, lo, hi, on_floor=True)
    if drones:
        problems.append(f"outside the geofence {fence}: {'; '.join(drones)}; move them inside it, or widen "
                        "controller.safety.geofence_min_m/max_m if the room allows")
    if hand_m is not None:
        hand = outside_geofence([hand_name], hand_m, lo, hi, on_floor=False)
        if hand:
            problems.append(f"the hand ({hand[0]}) is outside the geofence {fence}; step inside the flight area "
                            "with the glove before takeoff")
    if initial_m is not None:
        pos = np.asarray(pos_m, float).reshape(-1, 3)
        far = []
        for name, p, want in zip(names, pos, initial_m):
            if want is not None and np.all(np.isfinite(p)):
                off = float(np.linalg.norm(p - np.asarray(want, float)))
                if off > tolerance_m:
                    far.append(f"{name} is {off:.2f} m from its initial_position "
                               f"({', '.join(f'{v:g}' for v in want)})")
        if far:
            problems.append(f"{'; '.join(far)} (more than {tolerance_m} m): put each drone where the config says, "
                            "or check that the URIs and rigid bodies are not swapped")
    return problems
