"""Hand trajectories as pure functions of time: synthetic profiles and recorded ones.

Nothing here touches a socket or a clock: ``trajectory.pose(t_s)`` is the pose at time ``t_s``
after the trajectory's start, so the fake Motive server, the demo and controller tests can all
drive the same motion deterministically, in real time or in lockstep.

- :class:`HoldTrajectory`: stand still.
- :class:`SweepTrajectory`: the paper's experiment, a straight right-to-left move (along -y by
  default) with a minimum-jerk speed profile and a chosen peak speed, between two holds.
- :class:`FigureEightTrajectory`: an endless horizontal figure eight.
- :class:`RecordedTrajectory`: a :class:`~swarmtouch.mocap.recording.Recording`, interpolated,
  at recorded or scaled speed.
- :class:`Looped`: any finite trajectory repeated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple, Protocol

import numpy as np

from swarmtouch.mocap.frame import IDENTITY_QUAT, Quat, Vec3
from swarmtouch.mocap.quat import slerp
from swarmtouch.mocap.recording import Recording, load_recording
from swarmtouch.paramsets import check_non_negative

# The paper: "normal human hand velocity does not go over 1.5 m/sec while manipulating the
# formation". Faster synthetic hands are allowed up to this bound, beyond which no hand goes.
MAX_HAND_SPEED_MPS = 5.0

# Peak speed of a minimum-jerk move of length D in time T is 15/8 * D / T.
MIN_JERK_PEAK_FACTOR = 15.0 / 8.0


class Pose(NamedTuple):
    """A pose at one instant: position [m; world, z up], orientation (x, y, z, w), tracked flag."""

    pos_m: Vec3
    quat_xyzw: Quat = IDENTITY_QUAT
    tracking_valid: bool = True


class Trajectory(Protocol):
    """Anything with a duration and a pose at every time in it.

    ``duration_s`` is ``math.inf`` for endless trajectories; after a finite one ends, ``pose``
    keeps returning its last pose.
    """

    @property
    def duration_s(self) -> float: ...

    def pose(self, t_s: float) -> Pose: ...


def _vec(v: Vec3 | np.ndarray) -> Vec3:
    return (float(v[0]), float(v[1]), float(v[2]))


@dataclass(frozen=True)
class HoldTrajectory:
    """The hand held still at ``pos_m`` forever."""

    pos_m: Vec3 = (0.0, 0.0, 1.0)
    quat_xyzw: Quat = IDENTITY_QUAT
    duration_s: float = math.inf

    def pose(self, t_s: float) -> Pose:
        """The constant pose."""
        return Pose(self.pos_m, self.quat_xyzw)


@dataclass(frozen=True)
class SweepTrajectory:
    """A straight move from ``start_m`` to ``end_m`` with a minimum-jerk profile, between holds.

    Minimum jerk (``s = 10u^3 - 15u^4 + 6u^5``) is how people move a hand from rest to rest; its
    speed rises smoothly from zero to ``peak_speed_mps`` at mid-move and back.

    Parameters
    ----------
    start_m, end_m : tuple of 3 float
        Where the move starts and ends [m; world]. The default is the paper's right-to-left
        sweep: 1 m along -y at 1 m height.
    peak_speed_mps : float
        Speed at mid-move [m/s]; the move takes ``15/8 * distance / peak_speed_mps``.
    hold_start_s, hold_end_s : float
        Time at rest before and after the move [s].
    return_sweep : bool
        Also move back to ``start_m`` (then hold again), so that looping the trajectory is
        continuous.
    """

    start_m: Vec3 = (0.0, 0.5, 1.0)
    end_m: Vec3 = (0.0, -0.5, 1.0)
    peak_speed_mps: float = 1.0
    hold_start_s: float = 2.0
    hold_end_s: float = 3.0
    return_sweep: bool = False
    quat_xyzw: Quat = IDENTITY_QUAT
    move_s: float = field(init=False)

    def __post_init__(self) -> None:
        if not 0.0 < self.peak_speed_mps <= MAX_HAND_SPEED_MPS:
            raise ValueError(f"peak_speed_mps: must be > 0 and <= {MAX_HAND_SPEED_MPS:g}, got {self.peak_speed_mps!r} (m/s; no hand is faster)")
        for name in ("hold_start_s", "hold_end_s"):
            check_non_negative(name, getattr(self, name))
        distance = math.dist(self.start_m, self.end_m)
        if distance == 0.0:
            raise ValueError("start_m and end_m are the same point: a sweep must move; use HoldTrajectory")
        object.__setattr__(self, "move_s", MIN_JERK_PEAK_FACTOR * distance / self.peak_speed_mps)

    @property
    def duration_s(self) -> float:
        """Holds plus one move (two with ``return_sweep``) [s]."""
        one_way = self.hold_start_s + self.move_s + self.hold_end_s
        return 2.0 * one_way if self.return_sweep else one_way

    def _progress(self, t_s: float) -> float:
        u = min(1.0, max(0.0, (t_s - self.hold_start_s) / self.move_s))
        return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))

    def pose(self, t_s: float) -> Pose:
        """Position along the sweep at ``t_s``."""
        one_way = self.hold_start_s + self.move_s + self.hold_end_s
        if self.return_sweep and t_s >= one_way:
            s = 1.0 - self._progress(t_s - one_way)
        else:
            s = self._progress(t_s)
        pos = tuple(a + s * (b - a) for a, b in zip(self.start_m, self.end_m))
        return Pose(pos, self.quat_xyzw)  # type: ignore[arg-type]


@dataclass(frozen=True)
class FigureEightTrajectory:
    """An endless horizontal figure eight (a 1:2 Lissajous curve) around ``center_m``.

    ``y = half_width_m * sin(w t)``, ``x = half_depth_m * sin(2 w t)``, with ``w = 2 pi / period_s``.
    """

    center_m: Vec3 = (0.0, 0.0, 1.0)
    half_width_m: float = 0.5
    half_depth_m: float = 0.25
    period_s: float = 8.0
    quat_xyzw: Quat = IDENTITY_QUAT
    duration_s: float = math.inf

    def __post_init__(self) -> None:
        if self.period_s <= 0.0:
            raise ValueError(f"period_s: must be > 0, got {self.period_s!r}")
        if self.peak_speed_mps > MAX_HAND_SPEED_MPS:
            raise ValueError(
                f"this figure eight peaks at {self.peak_speed_mps:.2f} m/s, faster than any hand "
                f"({MAX_HAND_SPEED_MPS} m/s): make it smaller or slower"
            )

    @property
    def peak_speed_mps(self) -> float:
        """Highest speed along the curve [m/s] (at the crossing, where both axes move fastest)."""
        w = 2.0 * math.pi / self.period_s
        return w * math.hypot(self.half_width_m, 2.0 * self.half_depth_m)

    def pose(self, t_s: float) -> Pose:
        """Position on the curve at ``t_s``."""
        w = 2.0 * math.pi / self.period_s
        c = self.center_m
        return Pose(
            (c[0] + self.half_depth_m * math.sin(2.0 * w * t_s), c[1] + self.half_width_m * math.sin(w * t_s), c[2]),
            self.quat_xyzw,
        )


class RecordedTrajectory:
    """One body of a :class:`Recording`, interpolated in time (linear position, slerp orientation).

    Parameters
    ----------
    recording : Recording
    body : str
        Which body to follow; default the only one.
    speed : float
        Playback speed: 2.0 plays twice as fast (and so twice the hand speed).
    offset_m : tuple of 3 float
        Added to every position, to move the recorded motion into another arena.

    A sample is tracked only if both neighbours are; between an untracked and a tracked sample
    the pose is untracked, as a mocap system would report it.
    """

    def __init__(
        self, recording: Recording, body: str | None = None, *, speed: float = 1.0, offset_m: Vec3 = (0.0, 0.0, 0.0)
    ) -> None:
        if body is None:
            if len(recording.bodies) != 1:
                raise ValueError(f"recording has bodies {sorted(recording.bodies)}: say which one to follow")
            body = next(iter(recording.bodies))
        if body not in recording.bodies:
            raise ValueError(f"recording {recording.source} has no body {body!r}; it has {sorted(recording.bodies)}")
        if not speed > 0.0:
            raise ValueError(f"speed: must be > 0, got {speed!r} (1 = as recorded)")
        self.recording = recording
        self.body = body
        self.speed = speed
        self.offset_m = offset_m
        self._track = recording.bodies[body]
        self._t = recording.times_s

    @classmethod
    def from_file(cls, path: str | Path, *, speed: float = 1.0, offset_m: Vec3 = (0.0, 0.0, 0.0)) -> "RecordedTrajectory":
        """Load a recording file (any registered format) and follow its single body."""
        return cls(load_recording(path), speed=speed, offset_m=offset_m)

    @property
    def duration_s(self) -> float:
        """Playback duration [s]: the recording's, divided by the speed."""
        return self.recording.duration_s / self.speed

    def pose(self, t_s: float) -> Pose:
        """The interpolated pose ``t_s`` after the start of playback."""
        t = min(max(t_s * self.speed, 0.0), float(self._t[-1]))
        i = int(np.searchsorted(self._t, t, side="right")) - 1
        i = min(max(i, 0), len(self._t) - 2)
        t0, t1 = float(self._t[i]), float(self._t[i + 1])
        u = (t - t0) / (t1 - t0)
        track = self._track
        valid = bool(track.valid[i] and track.valid[i + 1])
        p0, p1 = track.pos_m[i], track.pos_m[i + 1]
        pos = tuple(float(a + u * (b - a)) + o for a, b, o in zip(p0, p1, self.offset_m))
        if valid:
            q = slerp(tuple(track.quat_xyzw[i]), tuple(track.quat_xyzw[i + 1]), u)  # type: ignore[arg-type]
        else:
            q = IDENTITY_QUAT
        return Pose(pos, tuple(float(c) for c in q), valid)  # type: ignore[arg-type]


@dataclass(frozen=True)
class Looped:
    """A finite trajectory repeated forever (``pose(t) = inner.pose(t mod inner.duration_s)``)."""

    inner: Trajectory
    duration_s: float = math.inf

    def __post_init__(self) -> None:
        if not 0.0 < self.inner.duration_s < math.inf:
            raise ValueError("only a trajectory with a finite, positive duration can loop")

    def pose(self, t_s: float) -> Pose:
        """The inner pose at ``t_s`` modulo its duration."""
        return self.inner.pose(math.fmod(max(t_s, 0.0), self.inner.duration_s))


HAND_PROFILES = ("sweep", "figure8", "hold")


def hand_trajectory(
    spec: str,
    *,
    peak_speed_mps: float = 1.0,
    center_m: Vec3 = (0.0, 0.0, 1.0),
    sweep_length_m: float = 1.0,
    loop: bool = False,
    speed: float = 1.0,
) -> Trajectory:
    """A hand trajectory by name (``sweep``, ``figure8``, ``hold``) or from a recording file.

    Parameters
    ----------
    spec : str
        A profile name from :data:`HAND_PROFILES`, or a recording (see :func:`load_hand_recording`).
    peak_speed_mps : float
        Peak speed of the sweep and the figure eight [m/s].
    center_m : tuple of 3 float
        Where the motion is centred [m; world].
    sweep_length_m : float
        Length of the sweep (right to left, along -y) [m].
    loop : bool
        Repeat a finite trajectory forever (a sweep then also sweeps back each time).
    speed : float
        Playback speed of a recording.
    """
    cx, cy, cz = center_m
    if spec == "hold":
        return HoldTrajectory((cx, cy, cz))
    if spec == "sweep":
        half = sweep_length_m / 2.0
        sweep = SweepTrajectory(
            start_m=(cx, cy + half, cz), end_m=(cx, cy - half, cz), peak_speed_mps=peak_speed_mps, return_sweep=loop
        )
        return Looped(sweep) if loop else sweep
    if spec == "figure8":
        # Choose the period that gives the requested peak speed for the default shape.
        shape = FigureEightTrajectory(center_m=center_m)
        period = shape.period_s * shape.peak_speed_mps / peak_speed_mps
        return FigureEightTrajectory(center_m=center_m, period_s=period)
    recorded = RecordedTrajectory(load_hand_recording(spec), speed=speed)
    return Looped(recorded) if loop else recorded


#: The hand's topic in the shared flights' bags (Vicon body ``glove``).
DEFAULT_HAND_TOPIC = "/vicon/glove/glove"


def load_hand_recording(spec: str) -> Recording:
    """A recorded hand: a hand CSV, a flight folder (its ``hand_vicon.csv``), or a ROS bag.

    A bag takes its hand topic after ``#`` (``flight.bag#/vicon/glove/glove``), by default
    :data:`DEFAULT_HAND_TOPIC`.

    Raises
    ------
    ValueError
        Nothing readable there; the message says what is accepted.
    """
    from swarmtouch.mocap.rosbag_reader import is_bag, read_bag

    path_text, _, topic = (spec, "", "") if Path(spec).exists() else spec.partition("#")
    path = Path(path_text)
    if not path.exists():
        raise ValueError(f"hand {spec!r}: neither a profile ({', '.join(HAND_PROFILES)}) nor an existing file "
                         "(a hand CSV, a flight folder or a ROS bag)")
    if is_bag(path):
        return read_bag(path, {"hand": topic or DEFAULT_HAND_TOPIC})
    if topic:
        raise ValueError(f"hand {spec!r}: a topic ({topic}) is only for a ROS bag, and {path} is none")
    if path.is_dir():
        if not (path / "hand_vicon.csv").is_file():
            raise ValueError(f"hand {spec!r}: a folder, but no hand_vicon.csv in it (a recorded flight has one)")
        path = path / "hand_vicon.csv"
    return load_recording(path)
