"""The impedance formation controller: one object, one :meth:`FormationController.step` per tick.

The sign convention of the impedance corrections (``Kv < 0``: every drone lags its parent along
the hand's velocity, the formation stretches along the motion when pulled, displacement grows with
the distance from the hand) is defined in :mod:`swarmtouch.controller.goals`.

Per tick (:meth:`FormationController.step`): hand velocity estimate -> impedance links (exact
discretisation, limit without wind-up) -> goals -> obstacles (:mod:`swarmtouch.obstacles`: round
them, never through) -> safety (finite, geofence, separation, step) -> formation state (shape,
trend, and the side the obstacles pushed it to) and glove pattern from the measured positions.

The per-tick records (:class:`ControllerTick` and what it holds) are snapshots for the caller to
read and log, never written again by the controller. They are plain slotted dataclasses rather
than frozen ones because building a frozen dataclass costs about 2 us more, five times a tick.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from swarmtouch.controller.classifier import ClassifierParams, FormationClassifier, FormationState
from swarmtouch.controller.formation import Formation
from swarmtouch.controller.formation_config import formation_from_mapping
from swarmtouch.controller.goals import GoalComposer
from swarmtouch.controller.hand_velocity import HandEstimate, HandPose, HandVelocityEstimator, HandVelocityParams
from swarmtouch.controller.impedance import ImpedanceBank
from swarmtouch.obstacles import AvoidanceParams, ObstacleAvoider, ObstacleField, ObstaclePush, ObstacleSpec
from swarmtouch.obstacle_field import obstacles_from_config
from swarmtouch.paramsets import ConfigError, ParamSet, check_choice, check_ranges, ranged, read_toml, require_mapping
from swarmtouch.controller.safety import GoalGuard, SafetyFlags, SafetyParams

PARENT_POSITIONS = ("measured", "goals")
HAND_POSITIONS = ("extrapolated", "raw")


@dataclass(frozen=True)
class ControllerParams(ParamSet):
    """Parameters of the whole controller (the ``[controller]`` table of a config).

    Attributes
    ----------
    tick_s : float
        Control period [s] (paper 1/80). The impedance model advances in whole ticks of this
        length; a late call advances as many ticks as have passed (at most
        ``max_catch_up_ticks``, then the backlog is dropped).
    parent_positions : str
        ``"measured"`` (the paper) or ``"goals"``: where a child's parent is taken to be.
    hand_position : str
        ``"extrapolated"``: the last frame moved on by the velocity estimate to the tick time
        (smooth when the motion capture is slower than the loop); ``"raw"``: the last frame.
    follow_hand_yaw : bool
        Rotate the formation's offsets about world z with the hand's yaw (relative to its yaw
        at the first frame).
    max_catch_up_ticks : int
        Most impedance steps one call may take after a late tick.
    hand : HandVelocityParams
        Hand-velocity estimation (``[controller.hand]``).
    safety : SafetyParams
        Goal limits (``[controller.safety]``).
    classifier : ClassifierParams
        Formation state and patterns (``[controller.classifier]``).
    obstacles : AvoidanceParams
        Obstacle margin and avoidance (``[controller.obstacles]``; the obstacles themselves are
        the config's ``[[obstacles]]``).
    """

    config_path: ClassVar[str] = "controller"

    tick_s: float = ranged(1.0 / 80.0, gt=0, le=1, note="paper 1/80")
    parent_positions: str = "measured"
    hand_position: str = "extrapolated"
    follow_hand_yaw: bool = False
    max_catch_up_ticks: int = ranged(4, ge=1, le=1000)
    hand: HandVelocityParams = field(default_factory=HandVelocityParams)
    safety: SafetyParams = field(default_factory=SafetyParams)
    classifier: ClassifierParams = field(default_factory=ClassifierParams)
    obstacles: AvoidanceParams = field(default_factory=AvoidanceParams)

    def __post_init__(self) -> None:
        check_ranges(self)
        check_choice("parent_positions", self.parent_positions, PARENT_POSITIONS)
        check_choice("hand_position", self.hand_position, HAND_POSITIONS)


@dataclass(slots=True, eq=False)
class LinkTerms:
    """The impedance links at one tick, rows in :attr:`Formation.links` order.

    Attributes
    ----------
    force_n : ndarray, shape (n_links, 3)
        External force ``Kv * v_hand`` [N].
    pos_m : ndarray, shape (n_links, 3)
        Corrections ``x_imp`` [m; world] (the sign convention is in this module's docs).
    vel_mps : ndarray, shape (n_links, 3)
        Their rates [m/s].
    limited : ndarray of bool, shape (n_links, 3)
        Where the limit of eq. (4) held the correction this tick.
    """

    force_n: np.ndarray
    pos_m: np.ndarray
    vel_mps: np.ndarray
    limited: np.ndarray


@dataclass(slots=True, eq=False)
class ControllerTick:
    """Everything one tick decided, for the radio, the glove and the run log.

    Unpacks as ``goals_m, safety, formation = controller.step(...)``.

    Attributes
    ----------
    time_s : float
        Tick time [s].
    ticks_advanced : int
        Impedance steps taken this call (1 normally; 0 on the first call or a repeated time).
    goals_m : ndarray, shape (n_drones, 3)
        Goals to send [m; world], safe (finite, inside the geofence, rate-limited).
    raw_goals_m : ndarray, shape (n_drones, 3)
        Goals of the formation, before the obstacles and the safety layer [m; world] (may hold NaN).
    hand : HandEstimate
        Hand position and velocity as used this tick.
    links : LinkTerms
        Impedance terms per link.
    safety : SafetyFlags
        What the safety layer did, per drone.
    formation : FormationState
        Shape, trend, side, metric and the glove pattern to send (or None).
    obstacles : ObstaclePush
        Which obstacle moved which drone's goal, and by how much.
    obstacle_names : tuple of str
        Names of the obstacles (:attr:`ObstaclePush.obstacle` indexes them).
    """

    time_s: float
    ticks_advanced: int
    goals_m: np.ndarray
    raw_goals_m: np.ndarray
    hand: HandEstimate
    links: LinkTerms
    safety: SafetyFlags
    formation: FormationState
    obstacles: ObstaclePush
    obstacle_names: tuple[str, ...] = ()

    def __iter__(self) -> Iterator[Any]:
        return iter((self.goals_m, self.safety, self.formation))

    @property
    def pattern(self) -> int | None:
        """Glove pattern to send this tick (see :attr:`FormationState.pattern`)."""
        return self.formation.pattern

    def to_record(self) -> dict[str, Any]:
        """A JSON-friendly dict of this tick (plain floats, ints, bools and lists) for run logs."""
        f, h = self.formation, self.hand
        return {
            "time_s": self.time_s,
            "ticks_advanced": self.ticks_advanced,
            "goals_m": self.goals_m.tolist(),
            "hand_pos_m": h.pos_m.tolist(),
            "hand_vel_mps": h.vel_mps.tolist(),
            "hand_tracked": h.tracked,
            "hand_rejected_frame": h.rejected_frame,
            "impedance_m": self.links.pos_m.tolist(),
            "force_n": self.links.force_n.tolist(),
            "impedance_limited": self.links.limited.any(axis=1).tolist(),
            "safety_bits": self.safety.bits.tolist(),
            "metric_m": f.metric_m,
            "deviation_pct": f.deviation_pct,
            "rate_pct_per_s": f.rate_pct_per_s,
            "shape": f.shape.value,
            "trend": f.trend.value,
            "side": f.side.value,
            "obstacle": [None if k < 0 else self.obstacle_names[k] for k in self.obstacles.obstacle.tolist()],
            "obstacle_push_m": self.obstacles.push_m.tolist(),
            "pattern": None if f.pattern is None else int(f.pattern),
        }


class FormationController:
    """The formation controller: holds all state, one :meth:`step` per tick.

    Parameters
    ----------
    formation : Formation
        Drones, links, offsets and impedance parameters.
    params : ControllerParams
        Everything else.
    initial_goals_m : array_like, shape (n_drones, 3), optional
        Safe goals to start from; default: the drone positions given to the first :meth:`step`.
    obstacles : sequence of ObstacleSpec
        Obstacles to fly round (the config's ``[[obstacles]]``).

    Raises
    ------
    ConfigError
        If the classifier cannot work on this formation (see :class:`FormationClassifier`).
    """

    def __init__(self, formation: Formation, params: ControllerParams = ControllerParams(),
                 initial_goals_m=None, obstacles: Sequence[ObstacleSpec] = ()) -> None:
        self.formation = formation
        self.params = params
        self.bank = ImpedanceBank([link.impedance for link in formation.links], params.tick_s)
        self.hand = HandVelocityEstimator(params.hand)
        self.classifier = FormationClassifier(formation, params.classifier, params.tick_s)
        self._initial_goals = None if initial_goals_m is None else np.array(initial_goals_m, dtype=float)
        self._guard: GoalGuard | None = None
        self._model_time_s = math.nan
        self.composer = GoalComposer(formation, params.parent_positions)
        self._yaw0_rad = math.nan
        self.obstacle_field = ObstacleField(obstacles, params.obstacles.margin_m)
        self.avoider = ObstacleAvoider(self.obstacle_field, params.obstacles, params.safety.max_goal_step_m,
                                       formation.n_drones, params.tick_s)

    @classmethod
    def from_config(cls, config: Mapping[str, Any] | str | Path) -> FormationController:
        """A controller from a config with ``[formation]`` and ``[controller]`` tables (see
        :func:`load_controller_config`)."""
        document = read_toml(config) if isinstance(config, (str, Path)) else config
        formation, params = load_controller_config(document)
        return cls(formation, params, obstacles=obstacles_from_config(document.get("obstacles")))

    def step(self, time_s: float, hand_pose: HandPose | None, drone_positions_m,
             obstacle_positions_m: Mapping[str, Any] | None = None) -> ControllerTick:
        """Run one control tick.

        Parameters
        ----------
        time_s : float
            Tick time [s], on one monotonic clock.
        hand_pose : HandPose or None
            Latest hand frame (repeats are recognised), or None when there is none.
        drone_positions_m : array_like, shape (n_drones, 3)
            Measured drone positions [m; world], rows in :attr:`Formation.drones` order; a row
            with NaN marks a drone not tracked this tick (so does a position far outside the
            geofence, see :attr:`SafetyParams.position_margin_m`).
        obstacle_positions_m : mapping, optional
            This frame's positions of tracked obstacles, ``{body: (x, y, z)}`` [m; world] (a
            body missing keeps its last position).

        Returns
        -------
        ControllerTick
            Goals, per-link impedance terms, safety flags, formation state and pattern.

        Raises
        ------
        ValueError
            If ``time_s`` is not finite, the positions have the wrong shape, or on the first tick
            a drone has no finite position and no ``initial_goals_m`` were given.
        """
        time_s = float(time_s)
        if not math.isfinite(time_s):
            raise ValueError(f"step: time_s must be finite, got {time_s!r}")
        n = self.formation.n_drones
        pos = np.asarray(drone_positions_m, dtype=float)
        if pos.shape != (n, 3):
            raise ValueError(f"step: drone_positions_m must have shape ({n}, 3) in the order "
                             f"{', '.join(self.formation.drones[:8])}{'...' if n > 8 else ''}; got {pos.shape}")
        if self._guard is None:
            self._start(time_s, pos)
        advanced = self._advance_ticks(time_s)
        hand = self.hand.update(time_s, hand_pose)
        bank = self.bank
        force = bank.force_n(hand.vel_mps)
        for _ in range(advanced):
            bank.step(force)
        missing = self._guard.untrusted_positions(pos)
        if missing is None:
            parents_pos = measured = pos
        else:
            # An untracked drone's last safe goal is the best guess of where it is.
            parents_pos = np.where(missing[:, None], self._guard.last_goals_m, pos)
            measured = np.where(missing[:, None], np.nan, pos)
        hand_pos = hand.predicted_pos_m if self.params.hand_position == "extrapolated" else hand.pos_m
        if math.isfinite(hand_pos[0] + hand_pos[1] + hand_pos[2]):
            raw = self.composer.compose(parents_pos, hand_pos, bank.pos_m, self._rotation(hand))
        else:
            # No hand frame yet: nothing to follow, so every drone holds its goal.
            raw = np.full((n, 3), np.nan)
        if obstacle_positions_m is not None:
            self.obstacle_field.update_bodies(obstacle_positions_m)
        last = self._guard.last_goals_m
        avoided, pushed = self.avoider.apply(raw, last, hand.vel_mps)
        goals, flags = self._guard.apply(avoided, missing)
        if len(self.obstacle_field) and flags.separation_pushed.any():
            goals = self._keep_out_beats_separation(goals, avoided, last, flags)
        state = self.classifier.update(time_s, measured, hand.pos_m, pushed.mean_push_xy_m(), hand.yaw_rad)
        links = LinkTerms(force, bank.pos_m, bank.vel_mps, bank.limited)
        return ControllerTick(time_s, advanced, goals, raw, hand, links, flags, state, pushed,
                              self.obstacle_field.names)

    def _keep_out_beats_separation(self, goals: np.ndarray, avoided: np.ndarray, last: np.ndarray,
                                   flags: SafetyFlags) -> np.ndarray:
        """Undo a separation push that moved a goal into a keep-out circle.

        The avoided goal's walk from the last safe goal is clear of every keep-out circle, so its
        first ``max_goal_step_m`` is too: that is the goal instead, and the drone is flagged
        ``too_close`` (the runtime reacts to that). Measured on the shared flights without this:
        the push ate up to 2 cm of the 10 cm margin, with drones squeezed between two obstacles.
        """
        field = self.obstacle_field
        inside = field.inside(goals, field.keep_out_m - 1e-3).any(axis=1) & flags.separation_pushed
        if not inside.any():
            return goals
        step = np.where(np.isfinite(avoided), avoided, last) - last
        length = np.sqrt((step ** 2).sum(axis=1, keepdims=True))
        limit = self.params.safety.max_goal_step_m
        fallback = last + step * np.minimum(1.0, limit / np.maximum(length, 1e-12))
        goals = np.where(inside[:, None], fallback, goals)
        self._guard.last_goals_m = goals
        flags.too_close = flags.too_close | inside
        return goals

    def _start(self, time_s: float, pos: np.ndarray) -> None:
        initial = pos if self._initial_goals is None else self._initial_goals
        if initial.shape != pos.shape:
            raise ValueError(f"initial_goals_m must have shape {pos.shape}, got {initial.shape}")
        bad = ~np.isfinite(initial).all(axis=1)
        if bad.any():
            names = ", ".join(np.array(self.formation.drones)[bad][:8])
            raise ValueError(f"step: no finite position for {names} on the first tick; start the controller "
                             "once every drone is tracked (after takeoff), or pass initial_goals_m")
        self._guard = GoalGuard(self.params.safety, initial)
        self._model_time_s = time_s

    def _advance_ticks(self, time_s: float) -> int:
        """Whole ticks of model time to advance to ``time_s`` (the model keeps its own clock)."""
        tick = self.params.tick_s
        ticks = math.floor((time_s - self._model_time_s) / tick + 0.5)
        if ticks <= 0:
            return 0
        if ticks > self.params.max_catch_up_ticks:
            self._model_time_s = time_s
            return self.params.max_catch_up_ticks
        self._model_time_s += ticks * tick
        return ticks

    def _rotation(self, hand: HandEstimate) -> np.ndarray | None:
        """Rotation of the offsets about z by the hand's yaw since its first frame (or None)."""
        if not self.params.follow_hand_yaw or not math.isfinite(hand.yaw_rad):
            return None
        if not math.isfinite(self._yaw0_rad):
            self._yaw0_rad = hand.yaw_rad
        turn = hand.yaw_rad - self._yaw0_rad
        c, s = math.cos(turn), math.sin(turn)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def load_controller_config(config: Mapping[str, Any] | str | Path) -> tuple[Formation, ControllerParams]:
    """Formation and controller parameters from a config's ``[formation]`` and ``[controller]``.

    Parameters
    ----------
    config : Mapping or path
        A parsed TOML document, or the path of a TOML file. ``[controller]`` may be absent
        (defaults); ``[formation]`` is required.

    Raises
    ------
    ConfigError
        With the dotted key and the fix, for any bad value or a formation the classifier cannot
        judge.
    """
    document = read_toml(config) if isinstance(config, (str, Path)) else require_mapping(config, "")
    if "formation" not in document:
        raise ConfigError("formation: missing; add a [formation] table (builtin = \"rhombus\", or drones and links)")
    formation = formation_from_mapping(document["formation"], "formation")
    params = ControllerParams.from_mapping(document.get("controller", {}), "controller")
    FormationClassifier(formation, params.classifier, params.tick_s)
    return formation, params
