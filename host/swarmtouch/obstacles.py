"""Obstacle-aware goals: the formation flows round tracked vertical cylinders, never through them.

Every obstacle is a vertical cylinder (centre in x-y, ``radius_m``, optionally ``height_m`` above
the floor; without a height it reaches the ceiling). Each is inflated by ``margin_m``: the
*keep-out circle* of radius ``R = radius_m + margin_m``. :class:`ObstacleAvoider` runs after the
goals are composed and before the safety layer, and moves each goal along a path that starts at
the drone's last safe goal and never enters a keep-out circle:

1. A goal whose straight path from the last safe goal is clear is left as it is (the common case;
   the formation keeps its shape, and recovers it as soon as the path is clear again).
2. Otherwise the goal walks at most ``max_step_m`` this tick: straight to the keep-out circle, then
   *along* it (an arc, never a chord through it) towards the raw goal's bearing, and straight on
   from the tangent point once the raw goal can be seen. A raw goal inside the circle thus ends on
   the boundary at its bearing, reached in small steps (the authors' code jumps there, and flips
   to the far side when the goal crosses the centre); within half the radius of the centre,
   where the bearing is mostly noise, the slide slows with the square of the goal's distance
   from the centre (1 cm of noise at the centre moves it 0.15 mm a tick, not a random walk).
3. Which way round (the *side*) is the shorter arc, unless the raw goal sits almost diametrically
   opposite (within ``side_hysteresis_deg`` of it), where the shorter arc would flip from tick to
   tick: there the drone keeps the side it has; a new contact there takes the side another drone
   already uses on that obstacle, else the side the formation moves to (the hand's velocity
   across the line to the obstacle), else the side the formation stands on. A drone whose goal
   lies behind the obstacle (more than 90 degrees round) follows the side others already use.
4. Overlapping keep-out circles (the shared flights' obstacles stand 0.18 m apart, far closer than
   two keep-out radii) are one *blob*: an arc that runs into a neighbour continues on it in the
   same sense of rotation (that follows the blob's outline), and the side round a blob is chosen
   once, at first contact, for the whole blob: the side another drone already rounds it by, else
   the side on which the blob reaches out less across the line to the goal, else rule 3's
   preference; it is kept while the drone touches the blob.
5. A last safe goal already inside a keep-out circle (a drone that started there, or a goal the
   separation push moved in) walks radially out at ``max_step_m`` per tick.

The result per drone is which obstacle moved its goal (``-1``: none) and by how much: the distance
from the raw goal to the avoided one (:class:`ObstaclePush`).

Body obstacles (``body = "obstacle3"``) take their centre from the motion capture every frame
(:meth:`ObstacleField.update_bodies`); until their first frame they are not avoided, and
:attr:`ObstacleField.unknown` names them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from swarmtouch.obstacle_field import AvoidanceParams, ObstacleField, ObstacleSpec  # noqa: F401 (re-exported)

TWO_PI = 2.0 * math.pi
INSIDE_TOLERANCE_M = 1e-3
"""A final goal this far inside a keep-out circle counts as inside (arcs are built from chords of at
most ``max_step_m``: 0.05 m on a 0.37 m circle sags 0.85 mm)."""
_BISECTIONS = 12


@dataclass(slots=True, eq=False)
class ObstaclePush:
    """What the obstacles did to the goals at one tick, per drone.

    Attributes
    ----------
    obstacle : ndarray of int, shape (n_drones,)
        Index of the obstacle that moved the goal (``-1``: none); the last one touched when a goal
        rounded several.
    push_m : ndarray, shape (n_drones,)
        Distance from the raw goal to the avoided goal [m] (0 where no obstacle acted).
    push_xy_m : ndarray, shape (n_drones, 2)
        The same as a vector in x-y, avoided minus raw [m; world].
    """

    obstacle: np.ndarray
    push_m: np.ndarray
    push_xy_m: np.ndarray

    @classmethod
    def none(cls, n: int) -> ObstaclePush:
        return cls(np.full(n, -1, dtype=int), np.zeros(n), np.zeros((n, 2)))

    def mean_push_xy_m(self) -> np.ndarray:
        """The formation's centroid displacement by the obstacles [m; world x-y]."""
        return self.push_xy_m.mean(axis=0) if len(self.push_xy_m) else np.zeros(2)


def _wrap(angle: float) -> float:
    """Angle in (-pi, pi]."""
    angle = math.fmod(angle + math.pi, TWO_PI)
    if angle <= 0.0:
        angle += TWO_PI
    return angle - math.pi


class ObstacleAvoider:
    """Moves each tick's goals round the obstacles (the rules are in this module's docs).

    Parameters
    ----------
    field : ObstacleField
        The obstacles (tracked ones updated by the caller).
    params : AvoidanceParams
        Margin and side hysteresis (the field's margin must be ``params.margin_m``).
    max_step_m : float
        Longest walk of one goal per tick [m] (the safety layer's ``max_goal_step_m``).
    n_drones : int
        Number of drones.
    tick_s : float
        Control period [s] (for ``max_arc_speed_mps``).
    """

    def __init__(self, field: ObstacleField, params: AvoidanceParams, max_step_m: float, n_drones: int,
                 tick_s: float = 1.0 / 80.0) -> None:
        self.field = field
        self.params = params
        self.max_step_m = float(max_step_m)
        self.max_arc_step_m = min(self.max_step_m, params.max_arc_speed_mps * tick_s)
        self._ambiguous_rad = math.pi - math.radians(params.side_hysteresis_deg)
        m = len(field)
        self._side = np.zeros((n_drones, m), dtype=np.int8)
        self._obstacle_side = np.zeros(m, dtype=np.int8)
        self._blob = np.arange(m)
        self._blob_key = b""
        self._neighbours: list[list[tuple[int, float, float, float, float]]] = [[] for _ in range(m)]
        self._geometry()
        self._none = ObstaclePush.none(n_drones)

    def apply(self, raw_goals_m: np.ndarray, last_goals_m: np.ndarray, formation_vel_mps: np.ndarray | None = None
              ) -> tuple[np.ndarray, ObstaclePush]:
        """Avoided goals for this tick.

        Parameters
        ----------
        raw_goals_m : ndarray, shape (n_drones, 3)
            Goals from the formation [m; world]; non-finite rows pass through untouched.
        last_goals_m : ndarray, shape (n_drones, 3)
            The last safe goals (where each walk starts), finite.
        formation_vel_mps : ndarray, shape (3,), optional
            The formation's velocity (the hand's), for the side of a head-on contact.

        Returns
        -------
        goals_m : ndarray, shape (n_drones, 3)
            ``raw_goals_m`` itself when no obstacle acted, else a fresh array.
        push : ObstaclePush
            Which obstacle moved which goal, and by how much.
        """
        f = self.field
        if len(f) == 0:
            return raw_goals_m, self._none
        if f.bodies:
            self._geometry()
        blocked = self._blocked(raw_goals_m, last_goals_m)
        if not blocked.any():
            if self._side.any():
                self._side[:] = 0
                self._obstacle_side[:] = 0
            return raw_goals_m, self._none
        goals = raw_goals_m.copy()
        n = len(goals)
        obstacle = np.full(n, -1, dtype=int)
        touched = np.zeros(self._side.shape, dtype=bool)
        finite = np.isfinite(raw_goals_m).all(axis=1)
        centroid = raw_goals_m[finite, :2].mean(axis=0) if finite.any() else last_goals_m[:, :2].mean(axis=0)
        vel = (0.0, 0.0) if formation_vel_mps is None else (float(formation_vel_mps[0]), float(formation_vel_mps[1]))
        for i in np.flatnonzero(blocked & finite):
            goals[i], obstacle[i] = self._route(i, last_goals_m[i], raw_goals_m[i], vel, centroid, touched[i])
        self._side[~touched] = 0
        self._obstacle_side[~touched.any(axis=0)] = 0
        push_xy = np.where(finite[:, None], goals[:, :2] - raw_goals_m[:, :2], 0.0)
        push = np.where(obstacle >= 0, np.sqrt((push_xy ** 2).sum(axis=1)
                                               + np.where(finite, goals[:, 2] - raw_goals_m[:, 2], 0.0) ** 2), 0.0)
        return goals, ObstaclePush(obstacle, push, push_xy)

    # ------------------------------------------------------------------ vectorised test

    def _blocked(self, goals: np.ndarray, last: np.ndarray) -> np.ndarray:
        """Drones whose straight walk from ``last`` to ``goals`` enters (or starts in) a keep-out circle.

        The walk's closest point to each centre, in plain complex arithmetic (einsum's set-up
        cost made this 60 us a tick for 4 x 26; this is the clear-field cost the bench measures).
        """
        f = self.field
        # x + iy: half the array operations of separate x and y (measured 35 -> ~15 us).
        start = last[:, 0:1] + 1j * last[:, 1:2]
        walk = (goals[:, 0:1] + 1j * goals[:, 1:2]) - start
        rel = start - self._c
        length2 = (walk * walk.conj()).real
        with np.errstate(invalid="ignore", divide="ignore"):
            t = np.clip(-(rel * walk.conj()).real / np.maximum(length2, 1e-18), 0.0, 1.0)
        q = rel + t * walk
        hit = (q * q.conj()).real < self._r2_inner
        if self._any_top:
            hit &= np.minimum(last[:, 2:3], goals[:, 2:3]) < f.tops_m
        return hit.any(axis=1)

    # ------------------------------------------------------------------ one drone

    def _first_hit(self, px: float, py: float, gx: float, gy: float, z: float) -> tuple[int, float, bool]:
        """First keep-out circle the walk from p to g meets: (index or -1, entry fraction, p inside)."""
        f = self.field
        R = f.keep_out_m
        fx = px - f.centers_m[:, 0]
        fy = py - f.centers_m[:, 1]
        dx, dy = gx - px, gy - py
        a = dx * dx + dy * dy
        b = 2.0 * (fx * dx + fy * dy)
        c = fx * fx + fy * fy - R * R
        active = z < f.tops_m
        inside = (c < -1e-9) & active
        if inside.any():
            return int(np.argmin(np.where(inside, c, np.inf))), 0.0, True
        if a <= 0.0:
            return -1, 1.0, False
        with np.errstate(invalid="ignore"):
            disc = b * b - 4.0 * a * c
            t = (-b - np.sqrt(np.maximum(disc, 0.0))) / (2.0 * a)
        enters = (b < 0.0) & (disc > 1e-12 * a) & (t <= 1.0) & active & np.isfinite(t)
        if not enters.any():
            return -1, 1.0, False
        k = int(np.argmin(np.where(enters, t, np.inf)))
        return k, max(float(t[k]), 0.0), False

    def _inside_any(self, x: float, y: float, z: float, tolerance_m: float = INSIDE_TOLERANCE_M) -> int:
        """Index of a keep-out circle containing (x, y) beyond the tolerance, or -1."""
        f = self.field
        dx = x - f.centers_m[:, 0]
        dy = y - f.centers_m[:, 1]
        r = f.keep_out_m - tolerance_m
        inside = (dx * dx + dy * dy < r * r) & (z < f.tops_m)
        return int(np.argmax(inside)) if inside.any() else -1

    def _geometry(self) -> None:
        """Cache the centres' arrays, the blobs and each circle's overlapping neighbours (again only
        when a tracked obstacle has moved)."""
        f = self.field
        key = f.centers_m.tobytes()
        if key == self._blob_key:
            return
        self._blob_key = key
        self._c = f.centers_m[:, 0] + 1j * f.centers_m[:, 1]
        self._r2_inner = f.keep_out_m ** 2 - 1e-9
        self._any_top = bool(np.isfinite(f.tops_m).any())
        delta = f.centers_m[:, None, :] - f.centers_m[None, :, :]
        reach = f.keep_out_m[:, None] + f.keep_out_m[None, :]
        with np.errstate(invalid="ignore"):
            overlap = (delta ** 2).sum(axis=2) < reach ** 2
        np.fill_diagonal(overlap, False)
        label = np.arange(len(f))
        for a, b in zip(*np.nonzero(np.triu(overlap, 1))):
            old, new = max(label[a], label[b]), min(label[a], label[b])
            label[label == old] = new
        self._blob = label
        self._neighbours = [[(int(j), float(f.centers_m[j, 0]), float(f.centers_m[j, 1]),
                              float(f.keep_out_m[j] ** 2 - 1e-9), float(f.tops_m[j])) for j in np.flatnonzero(row)]
                            for row in overlap]

    def _members(self, k: int) -> np.ndarray:
        return np.flatnonzero(self._blob == self._blob[k])

    def _blob_side(self, members: np.ndarray, px: float, py: float, gx: float, gy: float) -> int:
        """The side round a blob on which it reaches out less across the line to the goal (0: a tie)."""
        f = self.field
        ux, uy = gx - px, gy - py
        norm = math.hypot(ux, uy) or 1.0
        lateral = (-uy * (f.centers_m[members, 0] - px) + ux * (f.centers_m[members, 1] - py)) / norm
        left = float((lateral + f.keep_out_m[members]).max())
        right = float((f.keep_out_m[members] - lateral).max())
        if abs(left - right) < 0.05:
            return 0
        return -1 if left < right else 1

    def _choose_side(self, i: int, k: int, px: float, py: float, phi_p: float, phi_g: float,
                     vel: tuple[float, float], centroid: np.ndarray, goal: tuple[float, float]) -> int:
        """+1 counter-clockwise, -1 clockwise round obstacle k (the rules in the module docs)."""
        members = self._members(k)
        delta = _wrap(phi_g - phi_p)
        if len(members) > 1:
            # A blob: the side is kept while the drone touches it (its shorter way can only be
            # judged from the whole blob, not from the circle it happens to touch).
            side = int(self._side[i, k] or self._obstacle_side[k] or self._blob_side(members, px, py, *goal))
            if side == 0:
                side = self._preferred_side(k, px, py, vel, centroid)
            self._side[i, members] = side
            self._obstacle_side[members] = np.where(self._obstacle_side[members] == 0, side, self._obstacle_side[members])
            return side
        if self._obstacle_side[k] and not self._side[i, k] and abs(delta) > 0.5 * math.pi:
            # The goal is behind it and others already go round one way: follow them, as a train
            # (two drones rounding one post in opposite senses jam each other's separation).
            side = int(self._obstacle_side[k])
        elif abs(delta) < self._ambiguous_rad and delta != 0.0:
            side = 1 if delta > 0.0 else -1
        elif self._side[i, k]:
            side = int(self._side[i, k])
        elif self._obstacle_side[k]:
            side = int(self._obstacle_side[k])
        else:
            side = self._preferred_side(k, px, py, vel, centroid)
        self._side[i, k] = side
        if not self._obstacle_side[k]:
            self._obstacle_side[k] = side
        return side

    def _preferred_side(self, k: int, px: float, py: float, vel: tuple[float, float], centroid: np.ndarray) -> int:
        """The side the formation moves to across the line to obstacle k, else the side it stands on."""
        cx, cy = self.field.centers_m[k]
        ux, uy = cx - px, cy - py
        norm_u = math.hypot(ux, uy) or 1.0
        across = (ux * vel[1] - uy * vel[0]) / norm_u
        if abs(across) > 0.02:
            left = across > 0.0
        else:
            left = ux * (centroid[1] - cy) - uy * (centroid[0] - cx) > 0.0
        # Passing with the obstacle on the right (going left) turns clockwise about it.
        return -1 if left else 1

    def _route(self, i: int, last: np.ndarray, goal: np.ndarray, vel: tuple[float, float], centroid: np.ndarray,
               touched: np.ndarray) -> tuple[np.ndarray, int]:
        """Walk drone i's goal from its last safe goal towards the raw goal round the obstacles."""
        f = self.field
        px, py, z = float(last[0]), float(last[1]), float(last[2])
        gx, gy = float(goal[0]), float(goal[1])
        budget = self.max_step_m
        arc_budget = self.max_arc_step_m
        pushed_by = -1
        on: int | None = None
        side = 0
        for _ in range(self.params.max_passes):
            if budget <= 1e-12:
                break
            if on is None:
                k, t, inside = self._first_hit(px, py, gx, gy, z)
                if k < 0:
                    dx, dy = gx - px, gy - py
                    length = math.hypot(dx, dy)
                    if length <= budget:
                        px, py = gx, gy
                    else:
                        px, py = px + dx * budget / length, py + dy * budget / length
                    break
                pushed_by = k
                touched[self._members(k)] = True
                cx, cy = f.centers_m[k]
                R = float(f.keep_out_m[k])
                if inside:
                    ox, oy = px - cx, py - cy
                    r = math.hypot(ox, oy)
                    if r < 1e-9:
                        ox, oy, r = gx - cx, gy - cy, math.hypot(gx - cx, gy - cy)
                        if r < 1e-9:
                            ox, oy, r = 1.0, 0.0, 1.0
                    move = min(R - r, budget)
                    px, py = px + ox / r * move, py + oy / r * move
                    budget -= move
                    if budget <= 1e-12:
                        break
                    continue
                dx, dy = gx - px, gy - py
                length = math.hypot(dx, dy)
                entry = t * length
                if entry >= budget:
                    px, py = px + dx * budget / length, py + dy * budget / length
                    break
                px, py = px + dx * t, py + dy * t
                budget -= entry
                phi_p = math.atan2(py - cy, px - cx)
                side = self._choose_side(i, k, px, py, phi_p, math.atan2(gy - cy, gx - cx), vel, centroid, (gx, gy))
                on = k
            k = on
            cx, cy = f.centers_m[k]
            R = float(f.keep_out_m[k])
            phi_p = math.atan2(py - cy, px - cx)
            dist_g = math.hypot(gx - cx, gy - cy)
            phi_g = math.atan2(gy - cy, gx - cx)
            goal_outside = dist_g > R
            target = phi_g - side * math.acos(R / dist_g) if goal_outside else phi_g
            togo = math.fmod((target - phi_p) * side, TWO_PI)
            if togo < 0.0:
                togo += TWO_PI
            if togo > TWO_PI - 1e-9:
                togo = 0.0
            arc = min(togo, min(budget, arc_budget) / R)
            if not goal_outside:
                # Near the centre the goal's bearing is noise: slide slower the deeper it sits.
                arc = min(arc, budget / R * (dist_g / (0.5 * R)) ** 2)
            end, blocker = self._arc_end(z, k, phi_p, side, arc)
            phi = phi_p + side * end
            px, py = cx + R * math.cos(phi), cy + R * math.sin(phi)
            budget -= end * R
            arc_budget -= end * R
            if blocker >= 0 and goal_outside:
                # A neighbour overlaps: go on round it in the same sense (one blob).
                on = pushed_by = blocker
                touched[self._members(blocker)] = True
                self._side[i, self._members(blocker)] = side
                continue
            if end < togo - 1e-12 or not goal_outside or arc_budget <= 1e-12:
                break
            on = None
        out = goal.copy()
        out[0], out[1] = px, py
        if self._inside_any(px, py, z) >= 0 and self._inside_any(float(last[0]), float(last[1]), z) < 0:
            out[:2] = last[:2]
        roofs = f.inside(out, f.keep_out_m)[0] & (last[2] >= f.tops_m) if self._any_top else None
        if roofs is not None and roofs.any():
            # Above a cylinder's top: stay above it while over its keep-out circle.
            out[2] = max(out[2], float(f.tops_m[roofs].max()))
            if pushed_by < 0:
                pushed_by = int(np.argmax(roofs))
        return out, pushed_by

    def _arc_end(self, z: float, k: int, phi_p: float, side: int, arc: float) -> tuple[float, int]:
        """How far (angle) the walk on circle k gets before entering another circle, and that circle (or -1)."""
        if arc <= 0.0:
            return 0.0, -1
        cx, cy = self.field.centers_m[k]
        R = float(self.field.keep_out_m[k])

        def blocker(angle: float) -> int:
            return self._other_inside(cx + R * math.cos(phi_p + side * angle), cy + R * math.sin(phi_p + side * angle),
                                      z, k)

        first = blocker(arc)
        if first < 0:
            return arc, -1
        lo, hi = 0.0, arc
        for _ in range(_BISECTIONS):
            mid = 0.5 * (lo + hi)
            found = blocker(mid)
            if found < 0:
                lo = mid
            else:
                hi, first = mid, found
        return lo, first

    def _other_inside(self, x: float, y: float, z: float, k: int) -> int:
        """A keep-out circle overlapping k that contains (x, y), or -1 (only k's neighbours can)."""
        for j, cx, cy, r2, top in self._neighbours[k]:
            if (x - cx) ** 2 + (y - cy) ** 2 < r2 and z < top:
                return j
        return -1
