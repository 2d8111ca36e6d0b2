"""What every motion-capture source delivers: frames of named rigid-body poses.

Conventions, the same for every source:

- positions ``pos_m`` are metres in the world frame, **z up** (sources convert Motive's y-up);
- orientations ``quat_xyzw`` are unit quaternions, scalar last (NatNet's and the recorded CSVs'
  order), rotating body coordinates into world coordinates;
- ``timestamp_s`` is the mocap system's own clock (Motive's frame timestamp, the recording's
  time column); the local arrival time of a frame is a separate monotonic-clock value that
  :meth:`MocapSource.latest <swarmtouch.mocap.source.MocapSource.latest>` returns beside it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, NamedTuple

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

IDENTITY_QUAT: Quat = (0.0, 0.0, 0.0, 1.0)


@dataclass(frozen=True, slots=True)
class BodyPose:
    """One rigid body in one frame.

    Attributes
    ----------
    pos_m : tuple of 3 float
        Position [m; world, z up].
    quat_xyzw : tuple of 4 float
        Orientation, body to world, scalar last.
    tracking_valid : bool
        False when the mocap system reports the body as not tracked in this frame (occluded,
        too few markers); its pose is then meaningless and must not be used.
    """

    pos_m: Vec3
    quat_xyzw: Quat = IDENTITY_QUAT
    tracking_valid: bool = True


@dataclass(frozen=True, slots=True)
class MocapFrame:
    """All rigid bodies the mocap system reported at one instant.

    Attributes
    ----------
    frame_number : int
        The mocap system's frame counter (consecutive at its frame rate; gaps mean lost frames).
    timestamp_s : float
        Time of the frame on the mocap system's clock [s].
    bodies : Mapping[str, BodyPose]
        Poses by rigid-body name. A body the system knows but does not see is either missing
        or present with ``tracking_valid`` False, depending on the source: use :meth:`tracked`.
        Treat the mapping as read-only.
    """

    frame_number: int
    timestamp_s: float
    bodies: Mapping[str, BodyPose]

    def tracked(self, name: str) -> BodyPose | None:
        """The pose of ``name`` if the body is in this frame and tracked, else None."""
        pose = self.bodies.get(name)
        if pose is None or not pose.tracking_valid:
            return None
        return pose

    def untracked(self, names: "list[str] | tuple[str, ...]") -> list[str]:
        """Those of ``names`` that are missing from this frame or not tracked in it."""
        return [n for n in names if self.tracked(n) is None]


class Received(NamedTuple):
    """A frame together with the local time it arrived.

    Attributes
    ----------
    frame : MocapFrame
    arrival_s : float
        Local arrival time on the source's clock (``time.monotonic`` unless a test injected
        another) [s].
    """

    frame: MocapFrame
    arrival_s: float


def pose_is_finite(pos_m: Vec3, quat_xyzw: Quat) -> bool:
    """True when every coordinate is a finite number (NaN marks lost tracking in some systems)."""
    return all(math.isfinite(v) for v in pos_m) and all(math.isfinite(v) for v in quat_xyzw)
