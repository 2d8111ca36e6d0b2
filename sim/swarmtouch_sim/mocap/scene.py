"""What the fake mocap system sees: the hand on a trajectory plus bodies fed by a callback.

The scene is sampled once per frame at the frame's time. The hand's pose comes from any
:class:`~swarmtouch.mocap.trajectory.Trajectory` (a pure function of time); extra bodies come
from a callable returning ``{name: (pos_m, quat_xyzw)}`` (the swarm simulator's true drone
poses). Measurement effects are added on top, reproducibly from a seed: Gaussian position
noise, random per-frame dropouts, scheduled dropout windows, and dropouts switched on and off
by a test while the server runs.
"""

from __future__ import annotations

import logging
import math
import random
import threading
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

from swarmtouch.mocap.frame import Quat, Vec3
from swarmtouch.mocap.quat import rotate, z_up_to_y_up
from swarmtouch.mocap.trajectory import Trajectory
from swarmtouch_sim.mocap.natnet_wire import BodyModel, WireBody

log = logging.getLogger(__name__)

BodyFeed = Callable[[], Mapping[str, tuple[Vec3, Quat]]]

# A small asymmetric constellation (body frame, metres), like the 4-marker decks on a Crazyflie;
# asymmetric so that a real solver could tell its orientation.
DEFAULT_MARKER_OFFSETS_M: tuple[Vec3, ...] = (
    (0.030, 0.000, 0.005),
    (-0.020, 0.025, 0.005),
    (-0.015, -0.030, 0.005),
    (0.000, 0.010, 0.020),
)

LOST_POS_M: Vec3 = (0.0, 0.0, 0.0)
LOST_QUAT: Quat = (0.0, 0.0, 0.0, 1.0)

# NatNet sends float32: a larger value cannot be packed (struct raises OverflowError), and a
# pose that far away cannot be a tracked body, so it is streamed as not tracked. Marker
# positions add up to a metre of offset, hence the margin.
FLOAT32_MAX = 3.4028234663852886e38
WIRE_LIMIT_M = FLOAT32_MAX / 2.0


def _on_the_wire(values: Sequence[float]) -> bool:
    """True when every value is finite and fits a float32 (with room for marker offsets)."""
    # Three C calls instead of a generator per value (it was a fifth of a 100-body frame): the sum
    # is NaN or infinite when any value is, and with none of those min and max are exact. A sum
    # that overflows needs a value far beyond the limit, which min or max rejects anyway.
    return bool(math.isfinite(sum(values)) and -WIRE_LIMIT_M <= min(values) and max(values) <= WIRE_LIMIT_M)


@dataclass(frozen=True)
class Dropout:
    """A scheduled tracking loss: ``body`` is not tracked for ``start_s <= t < end_s``."""

    body: str
    start_s: float
    end_s: float


@dataclass(frozen=True)
class SceneConfig:
    """Measurement effects of the fake mocap system.

    Attributes
    ----------
    hand_name : str
        Rigid-body name of the hand.
    position_noise_m : float
        Standard deviation of Gaussian noise added to every position, per axis [m].
    dropout_probability : float
        Chance that a body is not tracked in a frame, independently per body and frame.
    dropouts : tuple of Dropout
        Scheduled tracking losses.
    seed : int
        Seed of the noise and dropout generator: same seed, same measurements.
    up_axis : "z" or "y"
        World axis the system streams as up; Motive's default is y.
    marker_offsets_m : tuple of positions
        Marker constellation of every body (body frame) [m].
    """

    hand_name: str = "hand"
    position_noise_m: float = 0.0
    dropout_probability: float = 0.0
    dropouts: tuple[Dropout, ...] = ()
    seed: int = 0
    up_axis: str = "z"
    marker_offsets_m: tuple[Vec3, ...] = DEFAULT_MARKER_OFFSETS_M

    def __post_init__(self) -> None:
        if self.position_noise_m < 0.0:
            raise ValueError(f"position_noise_m = {self.position_noise_m}: must not be negative")
        if not 0.0 <= self.dropout_probability < 1.0:
            raise ValueError(f"dropout_probability = {self.dropout_probability}: must be in [0, 1)")
        if self.up_axis not in ("z", "y"):
            raise ValueError(f"up_axis = {self.up_axis!r}: must be 'z' or 'y'")


class MocapScene:
    """The bodies of the fake mocap system and how they are measured.

    Parameters
    ----------
    hand : Trajectory, optional
        The hand's motion; no hand body when None.
    extra_bodies : callable, optional
        Called once per frame; returns ``{name: (pos_m, quat_xyzw)}`` in the z-up world. Bodies
        may appear later than the first frame (they get the next free id).
    config : SceneConfig, optional
    """

    def __init__(
        self, hand: Trajectory | None = None, *, extra_bodies: BodyFeed | None = None, config: SceneConfig | None = None
    ) -> None:
        self.hand = hand
        self.extra_bodies = extra_bodies
        self.config = config or SceneConfig()
        self._rng = random.Random(self.config.seed)
        self._ids: dict[str, int] = {}
        self._lock = threading.Lock()
        self._forced_lost: set[str] = set()
        self._feed_errors = 0
        self._unsendable: set[str] = set()  # bodies already warned about (say so once)
        self._last_extra: Mapping[str, tuple[Vec3, Quat]] = {}
        if hand is not None:
            self._id_for(self.config.hand_name)

    def _id_for(self, name: str) -> int:
        body_id = self._ids.get(name)
        if body_id is None:
            body_id = self._ids[name] = len(self._ids) + 1
        return body_id

    @property
    def feed_errors(self) -> int:
        """How many times the extra-bodies callback raised (its last good answer was reused)."""
        return self._feed_errors

    def models(self) -> list[BodyModel]:
        """Model definitions of every body known now (the callback is asked too), in id order."""
        for name in self._true_poses(0.0):
            with self._lock:
                self._id_for(name)
        with self._lock:
            ids = sorted(self._ids.items(), key=lambda item: item[1])
        return [BodyModel(body_id, name, self.config.marker_offsets_m) for name, body_id in ids]

    def set_tracking_lost(self, name: str, lost: bool = True) -> None:
        """Make ``name`` untracked (or tracked again) from the next frame on, until changed."""
        with self._lock:
            if lost:
                self._forced_lost.add(name)
            else:
                self._forced_lost.discard(name)

    def _true_poses(self, t_s: float) -> dict[str, tuple[Vec3, Quat, bool]]:
        poses: dict[str, tuple[Vec3, Quat, bool]] = {}
        if self.hand is not None:
            pose = self.hand.pose(t_s)
            poses[self.config.hand_name] = (pose.pos_m, pose.quat_xyzw, pose.tracking_valid)
        if self.extra_bodies is not None:
            try:
                extra = dict(self.extra_bodies())
                self._last_extra = extra
            except Exception:
                self._feed_errors += 1
                if self._feed_errors == 1:
                    log.exception("fake mocap: the extra-bodies callback raised; reusing its last answer")
                extra = dict(self._last_extra)
            for name, (pos, quat) in extra.items():
                poses[name] = (tuple(map(float, pos)), tuple(map(float, quat)), True)  # type: ignore[assignment]
        return poses

    def _is_lost(self, name: str, t_s: float) -> bool:
        if name in self._forced_lost:
            return True
        if any(d.body == name and d.start_s <= t_s < d.end_s for d in self.config.dropouts):
            return True
        return self.config.dropout_probability > 0.0 and self._rng.random() < self.config.dropout_probability

    def sample(self, t_s: float, *, with_markers: bool = True) -> tuple[list[WireBody], bool]:
        """Measure every body at scene time ``t_s``.

        Returns
        -------
        bodies : list of WireBody
            In id order, noise and dropouts applied, in the configured up-axis convention.
        models_changed : bool
            True when a body appeared for the first time in this frame.
        """
        poses = self._true_poses(t_s)
        cfg = self.config
        with self._lock:
            known = len(self._ids)
            for name in poses:
                self._id_for(name)
            models_changed = len(self._ids) != known
            ids = dict(self._ids)
            # Nothing can be lost without a forced loss, a dropout window or a dropout chance
            # (and then no random number is drawn): skip asking body by body.
            lost_now = ({name for name in poses if self._is_lost(name, t_s)}
                        if self._forced_lost or cfg.dropouts or cfg.dropout_probability > 0.0 else set())
        bodies: list[WireBody] = []
        for name, (pos, quat, valid) in sorted(poses.items(), key=lambda item: ids[item[0]]):
            if valid and not _on_the_wire((*pos, *quat)):
                valid = False
                if name not in self._unsendable:
                    self._unsendable.add(name)
                    log.warning("fake mocap: %s's pose %s %s is not finite or does not fit NatNet's "
                                "float32; streaming it as not tracked while it stays so", name, pos, quat)
            if not valid or name in lost_now:
                bodies.append(WireBody(ids[name], name, LOST_POS_M, LOST_QUAT, tracking_valid=False))
                continue
            if cfg.position_noise_m > 0.0:
                pos = tuple(v + self._rng.gauss(0.0, cfg.position_noise_m) for v in pos)  # type: ignore[assignment]
            markers: tuple[Vec3, ...] = ()
            if with_markers:
                markers = tuple(
                    tuple(p + r for p, r in zip(pos, rotate(quat, offset)))  # type: ignore[misc]
                    for offset in cfg.marker_offsets_m
                )
            if cfg.up_axis == "y":
                pos, quat = z_up_to_y_up(pos, quat)
                markers = tuple(z_up_to_y_up(m, quat)[0] for m in markers)
            bodies.append(
                WireBody(ids[name], name, pos, quat, True, cfg.position_noise_m, markers)  # type: ignore[arg-type]
            )
        return bodies, models_changed


def hand_dropouts(spans: Sequence[tuple[float, float]], hand_name: str = "hand") -> tuple[Dropout, ...]:
    """Scheduled hand dropouts from ``(start_s, end_s)`` pairs."""
    return tuple(Dropout(hand_name, start, end) for start, end in spans)
