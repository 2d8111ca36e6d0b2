"""Formation state from measured drone positions, and the tactile pattern that tells it (paper III-B).

Every tick, a metric of the formation is computed from the measured positions and compared with
its nominal value: ``deviation_pct = 100 (metric / nominal - 1)``. Two metrics:

- ``"mean_link_length"``: mean length of the drone-to-drone links (optionally, and for a single
  drone necessarily, the hand links too);
- ``"span"``: distance between two chosen drones, optionally along one world axis (the paper's
  Fig. 6 shows drone 1 to drone 4 along y).

A 1-axis constant-velocity Kalman filter (:mod:`swarmtouch.controller.kinematic_filter`) smooths the
deviation and estimates its rate (% per second). Then:

- *shape*: ``extended`` above ``extended_above_pct``, ``contracted`` below
  ``-contracted_below_pct``, ``regular`` between, each boundary with ``shape_hysteresis_pct``;
- *trend*: ``increasing`` above ``trend_deadband_pct_per_s``, ``decreasing`` below minus that,
  ``constant`` between, with ``trend_hysteresis_pct_per_s``;
- *side*: how the obstacles displaced the formation (the mean over the drones of avoided minus
  raw goal, :class:`~swarmtouch.obstacles.ObstaclePush`) across the heading: ``left`` above
  ``side_threshold_m`` (the authors' 1 cm), ``right`` below minus that, ``none`` between, with
  ``side_hysteresis_m``. The heading is ``operator_facing_deg`` when set (the direction the
  operator faces, world yaw), else the hand's yaw;
- *debounce*: a new shape, trend or side is reported only after it has held for ``min_hold_s``;
- *pattern*: :class:`PatternMap` maps (shape, trend) to a glove pattern (default: the protocol's
  ``CD CI CC ED EI EC``; regular -> none), and (shape, side) when a side is reported (default:
  the protocol's side patterns ``CL CR EL ER``; regular -> none), which then wins over the
  trend. A pattern is emitted when the mapped pattern changes,
  and again every ``refresh_s`` while it holds. Moving to a state without a pattern emits
  ``PatternId.NONE`` once, so the glove can stop.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field, fields
from typing import ClassVar

import numpy as np

from swarmtouch.controller.formation import Formation
from swarmtouch.controller.kinematic_filter import ConstantVelocityFilter
from swarmtouch.linear_map import differences, row_norms_sq
from swarmtouch.links.glove.patterns import pattern_id
from swarmtouch.paramsets import ConfigError, ParamSet, check_choice, check_ranges, ranged
from swarmtouch.protocol import BUILTIN_PATTERNS, PatternId


class Shape(enum.StrEnum):
    """Formation shape against its nominal metric (the protocol's pattern ``state`` names)."""

    CONTRACTED = "contracted"
    REGULAR = "regular"
    EXTENDED = "extended"


class Trend(enum.StrEnum):
    """Direction of the metric's change (the protocol's pattern ``trend`` names)."""

    DECREASING = "decreasing"
    CONSTANT = "constant"
    INCREASING = "increasing"


class Side(enum.StrEnum):
    """Which way the obstacles pushed the formation, across the heading (the protocol's pattern ``side`` names)."""

    LEFT = "left"
    NONE = "none"
    RIGHT = "right"


METRICS = ("mean_link_length", "span")
SPAN_AXES = ("distance", "x", "y", "z")


def parse_pattern(name: str) -> int:
    """Pattern id for a config name (the one parser: :func:`swarmtouch.links.glove.patterns.pattern_id`).

    Raises
    ------
    ValueError
        For any other name; the message lists the valid ones.
    """
    return pattern_id(name)


def _default_pattern(shape: Shape, trend: Trend | None = None, side: Side = Side.NONE) -> str:
    for pattern in BUILTIN_PATTERNS.values():
        if pattern.state == shape.value and pattern.side == side.value and (trend is None or pattern.trend == trend.value):
            return pattern.name
    return "none"


@dataclass(frozen=True)
class PatternMap(ParamSet):
    """Glove pattern per (shape, trend), and per (shape, side) when the obstacles push the
    formation sideways: a built-in name, ``"none"`` or ``"custom0"`` .. ``"custom3"``.

    The defaults come from the protocol spec's built-in patterns (``state``/``trend``/``side`` of
    each); a regular formation has no pattern. A side pattern set to ``"none"`` leaves the trend's.
    """

    config_path: ClassVar[str] = "controller.classifier.patterns"

    contracted_decreasing: str = _default_pattern(Shape.CONTRACTED, Trend.DECREASING)
    contracted_constant: str = _default_pattern(Shape.CONTRACTED, Trend.CONSTANT)
    contracted_increasing: str = _default_pattern(Shape.CONTRACTED, Trend.INCREASING)
    regular_decreasing: str = "none"
    regular_constant: str = "none"
    regular_increasing: str = "none"
    extended_decreasing: str = _default_pattern(Shape.EXTENDED, Trend.DECREASING)
    extended_constant: str = _default_pattern(Shape.EXTENDED, Trend.CONSTANT)
    extended_increasing: str = _default_pattern(Shape.EXTENDED, Trend.INCREASING)
    contracted_left: str = _default_pattern(Shape.CONTRACTED, side=Side.LEFT)
    contracted_right: str = _default_pattern(Shape.CONTRACTED, side=Side.RIGHT)
    regular_left: str = "none"
    regular_right: str = "none"
    extended_left: str = _default_pattern(Shape.EXTENDED, side=Side.LEFT)
    extended_right: str = _default_pattern(Shape.EXTENDED, side=Side.RIGHT)

    def __post_init__(self) -> None:
        for f in fields(self):
            try:
                parse_pattern(getattr(self, f.name))
            except ValueError as exc:
                raise ValueError(f"{f.name}: {exc}") from None

    def pattern(self, shape: Shape, trend: Trend, side: Side = Side.NONE) -> int:
        """Pattern id for a state (``PatternId.NONE`` for no pattern)."""
        if side is not Side.NONE:
            sided = parse_pattern(getattr(self, f"{shape.value}_{side.value}"))
            if sided != PatternId.NONE:
                return sided
        return parse_pattern(getattr(self, f"{shape.value}_{trend.value}"))


@dataclass(frozen=True)
class ClassifierParams(ParamSet):
    """How the formation state is judged and turned into glove patterns.

    Attributes
    ----------
    metric : str
        ``"mean_link_length"`` or ``"span"``.
    include_hand_links : bool
        With ``mean_link_length``: count the hand-to-drone links too (always done for a formation
        without drone-to-drone links, such as a single drone).
    span_drones : tuple of 2 str, optional
        With ``span``: the two drones (default: the first and the last of the formation).
    span_axis : str
        With ``span``: ``"distance"`` (3-D), or ``"x"``, ``"y"``, ``"z"`` for the distance along
        that world axis.
    extended_above_pct, contracted_below_pct : float
        Deviation from nominal beyond which the formation is extended / contracted [%].
    shape_hysteresis_pct : float
        How far back inside a threshold the deviation must come to leave that shape [%].
    trend_deadband_pct_per_s : float
        Rate of the deviation beyond which the distance is increasing / decreasing [%/s].
    trend_hysteresis_pct_per_s : float
        How far back inside the dead band the rate must come to return to constant [%/s].
    filter_bandwidth_hz : float
        Corner of the deviation's rate estimate [Hz] (delay ``sqrt(2)/(2 pi f)``).
    measurement_std_pct : float
        Noise of one deviation sample [%] (drone position noise relative to the metric).
    side_threshold_m : float
        Sideways push of the formation's centroid by the obstacles beyond which it is ``left`` or
        ``right`` [m] (the authors: 1 cm).
    side_hysteresis_m : float
        How far back inside the threshold the push must come to return to ``none`` [m].
    operator_facing_deg : float, optional
        The direction the operator faces (world yaw, 0 = +x, 90 = +y) [deg], which ``left`` and
        ``right`` are relative to; default: the hand's yaw (+x until a hand orientation arrives).
    min_hold_s : float
        A new shape, trend or side must hold this long before it is reported [s].
    refresh_s : float
        Re-emit the current pattern this often while it holds [s] (0: only on changes).
    patterns : PatternMap
        Pattern per state.
    """

    config_path: ClassVar[str] = "controller.classifier"

    metric: str = "mean_link_length"
    include_hand_links: bool = False
    span_drones: tuple[str, str] | None = None
    span_axis: str = "distance"
    extended_above_pct: float = ranged(10.0, gt=0, le=1000)
    contracted_below_pct: float = ranged(10.0, gt=0, lt=100, note="100 % would be a formation of length 0")
    shape_hysteresis_pct: float = ranged(3.0, ge=0, le=100)
    trend_deadband_pct_per_s: float = ranged(5.0, gt=0, le=10000)
    trend_hysteresis_pct_per_s: float = ranged(2.0, ge=0, le=10000)
    filter_bandwidth_hz: float = ranged(1.0, gt=0, le=50)
    measurement_std_pct: float = ranged(1.0, gt=0, le=100)
    side_threshold_m: float = ranged(0.01, gt=0, le=10)
    side_hysteresis_m: float = ranged(0.005, ge=0, le=10)
    operator_facing_deg: float | None = ranged(None, ge=-360, le=360, note="None: relative to the hand's heading")
    min_hold_s: float = ranged(0.2, ge=0, le=60)
    refresh_s: float = ranged(3.0, ge=0, le=3600, note="0: only on changes")
    patterns: PatternMap = field(default_factory=PatternMap)

    def __post_init__(self) -> None:
        check_choice("metric", self.metric, METRICS)
        check_choice("span_axis", self.span_axis, SPAN_AXES)
        if self.span_drones is not None:
            if len(self.span_drones) != 2 or self.span_drones[0] == self.span_drones[1]:
                raise ValueError(f"span_drones: must be two different drone names, got {self.span_drones!r}")
            object.__setattr__(self, "span_drones", tuple(self.span_drones))
        check_ranges(self)
        if self.shape_hysteresis_pct >= min(self.extended_above_pct, self.contracted_below_pct):
            raise ValueError("shape_hysteresis_pct: must be smaller than both shape thresholds, got "
                             f"{self.shape_hysteresis_pct!r}")
        if self.trend_hysteresis_pct_per_s >= self.trend_deadband_pct_per_s:
            raise ValueError("trend_hysteresis_pct_per_s: must be smaller than trend_deadband_pct_per_s, got "
                             f"{self.trend_hysteresis_pct_per_s!r}")
        if self.side_hysteresis_m >= self.side_threshold_m:
            raise ValueError(f"side_hysteresis_m: must be smaller than side_threshold_m, got {self.side_hysteresis_m!r}")


@dataclass(slots=True, eq=False)
class FormationState:
    """The formation's state at one tick.

    Attributes
    ----------
    metric_m : float
        The metric from the measured positions [m] (NaN if it could not be computed).
    nominal_m : float
        Its nominal value [m].
    deviation_pct : float
        Filtered deviation from nominal [%].
    rate_pct_per_s : float
        Filtered rate of the deviation [%/s].
    shape : Shape
        Reported (debounced) shape.
    trend : Trend
        Reported (debounced) trend.
    side : Side
        Reported (debounced) side the obstacles pushed the formation to.
    pattern : int or None
        Pattern to send to the glove this tick: a :class:`~swarmtouch.protocol.PatternId` or a
        custom id; ``PatternId.NONE`` to stop; ``None`` to send nothing.
    valid : bool
        The metric could be computed this tick (enough finite positions).
    """

    metric_m: float
    nominal_m: float
    deviation_pct: float
    rate_pct_per_s: float
    shape: Shape
    trend: Trend
    pattern: int | None
    valid: bool
    side: Side = Side.NONE
    side_push_m: float = 0.0


class _Hysteresis:
    """Three-level classification of a value with thresholds ``low < 0 < high`` and hysteresis."""

    def __init__(self, low: float, high: float, hysteresis: float, levels: tuple) -> None:
        self.low, self.high, self.hysteresis = low, high, hysteresis
        self.levels = levels
        self.level = levels[1]

    def classify(self, value: float) -> object:
        below, middle, above = self.levels
        if self.level is above and value > self.high - self.hysteresis:
            return above
        if self.level is below and value < self.low + self.hysteresis:
            return below
        if value > self.high:
            self.level = above
        elif value < self.low:
            self.level = below
        else:
            self.level = middle
        return self.level


class _Debounce:
    """Reports a new value only after it has been seen continuously for ``hold_s``."""

    def __init__(self, initial: object, hold_s: float) -> None:
        self.value = initial
        self.hold_s = hold_s
        self._candidate = initial
        self._since_s = -math.inf

    def update(self, time_s: float, value: object) -> object:
        if value == self.value:
            self._candidate = value
        elif value != self._candidate:
            self._candidate, self._since_s = value, time_s
        if self._candidate != self.value and time_s - self._since_s >= self.hold_s:
            self.value = self._candidate
        return self.value


class FormationClassifier:
    """Stateful classifier; call :meth:`update` once per tick with the measured positions.

    Parameters
    ----------
    formation : Formation
        The formation (for its links and nominal geometry).
    params : ClassifierParams
        Metric, thresholds and patterns.
    nominal_period_s : float
        Tick period the rate filter is tuned for [s].
    config_path : str
        Where ``params`` sit in the config, for error messages.

    Raises
    ------
    ConfigError
        If the span cannot be computed for this formation (unknown span drones, zero nominal
        span along the axis).
    """

    def __init__(self, formation: Formation, params: ClassifierParams = ClassifierParams(),
                 nominal_period_s: float = 1.0 / 80.0, config_path: str = "controller.classifier") -> None:
        self.formation = formation
        self.params = params
        nominal = formation.nominal_m
        self.uses_hand_links = False
        if params.metric == "mean_link_length":
            keep = formation.parent_index < formation.n_drones
            # A formation without drone-to-drone links (one drone) can only be judged by its
            # hand links.
            self.uses_hand_links = params.include_hand_links or not keep.any()
            if self.uses_hand_links:
                keep = np.ones_like(keep)
            self._child = formation.child_index[keep]
            self._parent = formation.parent_index[keep]
            n_points = formation.n_drones + 1 if self.uses_hand_links else formation.n_drones
            self._differences = differences(self._child, self._parent, n_points)
            with_hand = np.vstack([nominal, np.zeros(3)])
            self.nominal_m = float(np.sqrt(row_norms_sq(with_hand[self._child] - with_hand[self._parent])).mean())
        else:
            names = params.span_drones or (formation.drones[0], formation.drones[-1])
            for name in names:
                if name not in formation.index:
                    raise ConfigError(f"{config_path}.span_drones: unknown drone {name!r}; use two of "
                                      f"{', '.join(formation.drones)}")
            self._span = (formation.index[names[0]], formation.index[names[1]])
            self._axis = None if params.span_axis == "distance" else "xyz".index(params.span_axis)
            self.nominal_m = self._span_of(nominal)
        if not self.nominal_m > 1e-3:
            raise ConfigError(f"{config_path}: the nominal {params.metric} is {self.nominal_m:.4f} m; choose "
                              "other span_drones or span_axis so the nominal value is not zero")
        self._filter = ConstantVelocityFilter(1, params.filter_bandwidth_hz, params.measurement_std_pct,
                                              nominal_period_s, initial_rate_std=10.0)
        self._shape = _Hysteresis(-params.contracted_below_pct, params.extended_above_pct,
                                  params.shape_hysteresis_pct, (Shape.CONTRACTED, Shape.REGULAR, Shape.EXTENDED))
        self._trend = _Hysteresis(-params.trend_deadband_pct_per_s, params.trend_deadband_pct_per_s,
                                  params.trend_hysteresis_pct_per_s,
                                  (Trend.DECREASING, Trend.CONSTANT, Trend.INCREASING))
        self._shape_out = _Debounce(Shape.REGULAR, params.min_hold_s)
        self._trend_out = _Debounce(Trend.CONSTANT, params.min_hold_s)
        self._side = _Hysteresis(-params.side_threshold_m, params.side_threshold_m, params.side_hysteresis_m,
                                 (Side.RIGHT, Side.NONE, Side.LEFT))
        self._side_out = _Debounce(Side.NONE, params.min_hold_s)
        self._pattern_of = {(shape, trend, side): params.patterns.pattern(shape, trend, side)
                            for shape in Shape for trend in Trend for side in Side}
        facing = params.operator_facing_deg
        self._facing_left = None if facing is None else (-math.sin(math.radians(facing)), math.cos(math.radians(facing)))
        self._emitted = PatternId.NONE
        self._emitted_at_s = -math.inf
        self._last_time_s = -math.inf

    def _span_of(self, pos_m: np.ndarray) -> float:
        delta = pos_m[self._span[1]] - pos_m[self._span[0]]
        if self._axis is None:
            return float(np.sqrt(delta @ delta))
        return abs(float(delta[self._axis]))

    def metric_m(self, drone_pos_m: np.ndarray, hand_pos_m: np.ndarray | None = None) -> float:
        """The metric for measured positions [m]; NaN if no term of it is finite.

        Parameters
        ----------
        drone_pos_m : ndarray, shape (n_drones, 3)
            Measured drone positions [m; world]; rows may be NaN (lost drones are left out).
        hand_pos_m : ndarray, shape (3,), optional
            Hand position (only for ``include_hand_links``).
        """
        if self.params.metric == "span":
            return self._span_of(drone_pos_m)
        points = drone_pos_m
        if self.uses_hand_links:
            points = np.vstack([drone_pos_m, np.full(3, np.nan) if hand_pos_m is None else hand_pos_m])
        total = float(np.sqrt(row_norms_sq(self._differences.apply(points))).sum())
        if math.isfinite(total):
            return total / len(self._child)
        # Some position is missing: a dense product would spread it, so measure link by link.
        delta = points[self._child] - points[self._parent]
        lengths = np.sqrt(row_norms_sq(delta))
        finite = np.isfinite(lengths)
        return float(lengths[finite].mean()) if finite.any() else math.nan

    def update(self, time_s: float, drone_pos_m: np.ndarray, hand_pos_m: np.ndarray | None = None,
               push_xy_m: np.ndarray | None = None, hand_yaw_rad: float = math.nan) -> FormationState:
        """Classify this tick's measured positions; return the state and the pattern to send.

        Parameters
        ----------
        time_s : float
            Tick time [s] (increasing).
        drone_pos_m : ndarray, shape (n_drones, 3)
            Measured drone positions [m; world]; NaN rows are left out of the metric.
        hand_pos_m : ndarray, shape (3,), optional
            Hand position, for ``include_hand_links``.
        push_xy_m : ndarray, shape (2,), optional
            The formation's centroid displacement by the obstacles this tick [m; world x-y].
        hand_yaw_rad : float
            The hand's yaw (the heading for the side, unless ``operator_facing_deg`` is set).
        """
        metric = self.metric_m(drone_pos_m, hand_pos_m)
        valid = math.isfinite(metric)
        filt = self._filter
        if valid and time_s > self._last_time_s:
            deviation = 100.0 * (metric / self.nominal_m - 1.0)
            if filt.started:
                filt.update(time_s, (deviation,))
            else:
                filt.start(time_s, (deviation,))
            self._last_time_s = time_s
        if filt.started:
            deviation_pct, rate = filt.predict_to(time_s)[0], filt.rate[0]
            shape = self._shape_out.update(time_s, self._shape.classify(deviation_pct))
            trend = self._trend_out.update(time_s, self._trend.classify(rate))
        else:
            deviation_pct, rate = math.nan, math.nan
            shape, trend = self._shape_out.value, self._trend_out.value
        lateral = self._lateral_m(push_xy_m, hand_yaw_rad)
        side = self._side_out.update(time_s, self._side.classify(lateral))
        return FormationState(metric, self.nominal_m, deviation_pct, rate, shape, trend,
                              self._emit(time_s, shape, trend, side), valid, side, lateral)

    def _lateral_m(self, push_xy_m: np.ndarray | None, hand_yaw_rad: float) -> float:
        """The push across the heading, positive to the left [m]."""
        if push_xy_m is None:
            return 0.0
        left = self._facing_left
        if left is None:
            yaw = hand_yaw_rad if math.isfinite(hand_yaw_rad) else 0.0
            left = (-math.sin(yaw), math.cos(yaw))
        return float(push_xy_m[0] * left[0] + push_xy_m[1] * left[1])

    def _emit(self, time_s: float, shape: Shape, trend: Trend, side: Side = Side.NONE) -> int | None:
        wanted = self._pattern_of[shape, trend, side]
        refresh = self.params.refresh_s
        due = refresh > 0 and wanted != PatternId.NONE and time_s - self._emitted_at_s >= refresh
        if wanted == self._emitted and not due:
            return None
        self._emitted, self._emitted_at_s = wanted, time_s
        return wanted
