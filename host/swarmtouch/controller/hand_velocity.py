"""Hand velocity from timestamped motion-capture frames (the input of eq. 3, ``F = Kv v_hand``).

The filter
----------
A constant-velocity Kalman filter (:class:`~swarmtouch.controller.kinematic_filter.ConstantVelocityFilter`)
fed with each new frame at the frame's own time stamp. Its velocity estimate is a second-order
Butterworth low-pass of the true hand velocity with corner ``bandwidth_hz`` (default 5 Hz): no
error for a constant velocity, a delay of ``sqrt(2) / (2 pi bandwidth_hz)`` for slow changes
(45 ms at 5 Hz; measured in ``tests/controller/test_hand_velocity.py`` and printed by
``bench/bench_controller.py``), and tremor at 10 Hz attenuated about four times. Because the
prediction uses the real interval between frames, jittery time stamps cost nothing and missing
frames only widen the covariance.

Robustness
----------
- *Duplicated frames* are ignored, so a 60 Hz stream read at 80 Hz gives the same estimate as the
  stream itself: a frame with a stamp is new only if its stamp is newer; a frame without one is new
  if its coordinates differ from the last frame's (a real marker is never bit-identical twice) or
  have stayed the same for more than two frame periods (a hand that really is still).
- *Non-finite* coordinates or stamps are ignored (counted as a missing frame).
- *Jumps* farther than ``max_speed_mps`` allows since the last frame are rejected (a swapped or
  ghost marker); ``reacquire_after_frames`` rejected frames in a row restart the filter there.
- *A lost hand*: with no accepted frame for ``lost_after_s`` of controller time the hand is
  reported lost and its velocity is zero. When it is found again, the filter restarts from that
  frame with zero velocity instead of differencing across the gap, so there is no velocity spike.

Time stamps: pass the motion-capture frame's time as :attr:`HandPose.stamp_s`. Without it the
controller's tick time is used, and a 60 Hz stream sampled by an 80 Hz loop then has intervals of
12.5 or 25 ms instead of 16.7 ms, which the filter averages but cannot undo.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from swarmtouch.controller.kinematic_filter import ConstantVelocityFilter, butterworth_delay_s
from swarmtouch.paramsets import ParamSet, check_ranges, ranged


@dataclass(frozen=True)
class HandVelocityParams(ParamSet):
    """Tuning of the hand-velocity estimate and of hand-loss handling.

    Attributes
    ----------
    bandwidth_hz : float
        Corner of the velocity estimate [Hz]; delay ``sqrt(2) / (2 pi bandwidth_hz)``.
    measurement_std_m : float
        Position noise of the motion capture [m] (Vicon/OptiTrack: well under 1 mm).
    frame_rate_hz : float
        Nominal motion-capture rate the bandwidth is tuned for [Hz] (paper 80; frames may come
        at any rate, the corner moves with the fourth root of the rate ratio).
    initial_speed_std_mps : float
        Uncertainty of the velocity when tracking (re)starts [m/s]: how fast the first frames
        pull the estimate away from zero.
    lost_after_s : float
        Without an accepted frame for this long [s] (controller time) the hand is lost: zero
        velocity, and the next frame restarts the filter.
    max_speed_mps : float
        A frame implying a faster jump than this since the last one is rejected [m/s].
    gate_margin_m : float
        Slack added to the jump gate [m] (marker noise and time-stamp error).
    reacquire_after_frames : int
        This many rejected frames in a row restart the filter at the new position.
    max_extrapolation_s : float
        The hand position at a tick is the last frame extrapolated with the velocity estimate
        by at most this long [s] (a 60 Hz stream read at 80 Hz does not stutter).
    """

    config_path: ClassVar[str] = "controller.hand"

    bandwidth_hz: float = ranged(5.0, gt=0, le=50, note="a hand moves below about 10 Hz; default 5")
    measurement_std_m: float = ranged(0.0005, gt=0, le=0.1)
    frame_rate_hz: float = ranged(80.0, gt=0, le=1000)
    initial_speed_std_mps: float = ranged(1.0, gt=0, le=20)
    lost_after_s: float = ranged(0.2, gt=0, le=10)
    max_speed_mps: float = ranged(6.0, gt=0, le=50)
    gate_margin_m: float = ranged(0.05, ge=0, le=1)
    reacquire_after_frames: int = ranged(3, ge=1, le=1000)
    max_extrapolation_s: float = ranged(0.05, ge=0, le=1)

    def __post_init__(self) -> None:
        check_ranges(self)

    @property
    def delay_s(self) -> float:
        """Nominal low-frequency delay of the velocity estimate [s]."""
        return butterworth_delay_s(self.bandwidth_hz)


@dataclass(frozen=True)
class HandPose:
    """One motion-capture frame of the operator's hand.

    Attributes
    ----------
    pos_m : array_like, shape (3,)
        Position [m; world].
    quat_xyzw : array_like, shape (4,), optional
        Orientation quaternion ``(x, y, z, w)``; needed only when the formation follows the yaw.
    stamp_s : float, optional
        Capture time of the frame [s] on the motion capture's clock; ``None`` uses the tick time.
    """

    pos_m: tuple[float, float, float] | np.ndarray
    quat_xyzw: tuple[float, float, float, float] | np.ndarray | None = None
    stamp_s: float | None = None


@dataclass(slots=True, eq=False)
class HandEstimate:
    """The hand as the controller sees it at one tick.

    Attributes
    ----------
    pos_m : ndarray, shape (3,)
        Last accepted frame's position [m; world] (NaN before the first frame).
    predicted_pos_m : ndarray, shape (3,)
        ``pos_m`` extrapolated to the tick with the velocity (at most ``max_extrapolation_s``).
    vel_mps : ndarray, shape (3,)
        Velocity estimate [m/s; world]; zero while the hand is lost.
    tracked : bool
        A frame was accepted within ``lost_after_s``.
    new_frame : bool
        A new frame was accepted this tick.
    rejected_frame : bool
        This tick's frame was rejected (jump, non-finite or out of order).
    restarted : bool
        The filter restarted this tick (first frame, hand found again, or reacquired after jumps).
    since_frame_s : float
        Controller time since the last accepted frame [s] (inf before the first).
    yaw_rad : float
        Yaw of the hand from its quaternion [rad] (NaN if never given).
    """

    pos_m: np.ndarray
    predicted_pos_m: np.ndarray
    vel_mps: np.ndarray
    tracked: bool
    new_frame: bool
    rejected_frame: bool
    restarted: bool
    since_frame_s: float
    yaw_rad: float

    @property
    def speed_mps(self) -> float:
        """Magnitude of :attr:`vel_mps` [m/s]."""
        return float(np.sqrt(self.vel_mps @ self.vel_mps))


def yaw_from_quaternion(quat_xyzw) -> float:
    """Yaw (rotation about world z) [rad] of a ``(x, y, z, w)`` quaternion."""
    x, y, z, w = (float(v) for v in quat_xyzw)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


_NAN3 = (math.nan, math.nan, math.nan)


class HandVelocityEstimator:
    """Stateful hand-velocity estimator; call :meth:`update` once per controller tick.

    Parameters
    ----------
    params : HandVelocityParams
        Filter tuning and loss handling.
    """

    def __init__(self, params: HandVelocityParams = HandVelocityParams()) -> None:
        self.params = params
        self._filter = ConstantVelocityFilter(
            3, params.bandwidth_hz, params.measurement_std_m, 1.0 / params.frame_rate_hz,
            params.initial_speed_std_mps)
        self._last_pos = _NAN3
        self._last_arrival_s = -math.inf
        self._seen: tuple[float, tuple[float, ...]] | None = None
        self._rejections = 0
        self._yaw_rad = math.nan

    def update(self, time_s: float, pose: HandPose | None) -> HandEstimate:
        """Take this tick's frame (``None`` if there is none) and return the hand estimate.

        Parameters
        ----------
        time_s : float
            Controller time of the tick [s].
        pose : HandPose or None
            The latest frame; repeating the previous frame is fine (it is recognised).
        """
        new = rejected = restarted = False
        if pose is not None:
            new, rejected, restarted = self._take(time_s, pose)
        since = time_s - self._last_arrival_s
        tracked = self._filter.started and since <= self.params.lost_after_s
        x, y, z = self._last_pos
        if tracked:
            vx, vy, vz = self._filter.rate
            ahead = min(max(since, 0.0), self.params.max_extrapolation_s)
            predicted = np.array((x + vx * ahead, y + vy * ahead, z + vz * ahead))
            vel = np.array((vx, vy, vz))
        else:
            predicted = np.array((x, y, z))
            vel = np.zeros(3)
        pos = np.array((x, y, z))
        return HandEstimate(pos, predicted, vel, tracked, new, rejected, restarted, since, self._yaw_rad)

    def _take(self, time_s: float, pose: HandPose) -> tuple[bool, bool, bool]:
        """Fuse one frame; return (accepted, rejected, restarted)."""
        p = self.params
        try:
            x, y, z = pose.pos_m
            z = (float(x), float(y), float(z))
            stamp = float(time_s if pose.stamp_s is None else pose.stamp_s)
        except (TypeError, ValueError):
            return False, True, False
        if not math.isfinite(z[0] + z[1] + z[2] + stamp):
            return False, True, False
        seen = self._seen
        if seen is not None:
            if stamp < seen[0]:
                return False, True, False
            if pose.stamp_s is not None and stamp == seen[0]:
                return False, False, False
            if pose.stamp_s is None and z == seen[1] and time_s - seen[0] < 2.0 / p.frame_rate_hz:
                # Without stamps a repeat is recognised by its identical coordinates; one that
                # lasts longer than two frame periods is a hand that really is still.
                return False, False, False
        self._seen = (stamp, z)
        filt = self._filter
        lost = time_s - self._last_arrival_s > p.lost_after_s
        restarted = False
        if not filt.started or lost or stamp - filt.stamp_s > p.lost_after_s:
            filt.start(stamp, z)
            restarted = True
        else:
            ix, iy, iz = filt.innovation(stamp, z)
            jump_m = math.sqrt(ix * ix + iy * iy + iz * iz)
            if jump_m > p.max_speed_mps * (stamp - filt.stamp_s) + p.gate_margin_m:
                self._rejections += 1
                if self._rejections < p.reacquire_after_frames:
                    return False, True, False
                filt.start(stamp, z)
                restarted = True
            else:
                filt.update(stamp, z)
        self._rejections = 0
        self._last_pos = z
        self._last_arrival_s = time_s
        if pose.quat_xyzw is not None:
            quat = tuple(float(v) for v in pose.quat_xyzw)
            if len(quat) == 4 and math.isfinite(sum(quat)) and any(quat):
                self._yaw_rad = yaw_from_quaternion(quat)
        return True, False, restarted
