"""The few quaternion operations mocap needs (scalar-last ``(x, y, z, w)``, unit length)."""

from __future__ import annotations

import math

from swarmtouch.mocap.frame import Quat, Vec3


def normalized(q: Quat) -> Quat:
    """``q`` scaled to unit length.

    Raises
    ------
    ValueError
        For a zero quaternion, which is no rotation at all.
    """
    n = math.sqrt(sum(c * c for c in q))
    if n == 0.0 or not math.isfinite(n):
        raise ValueError(f"quaternion {q} has no direction; it cannot describe an orientation")
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def slerp(q0: Quat, q1: Quat, u: float) -> Quat:
    """Spherical interpolation from ``q0`` (u = 0) to ``q1`` (u = 1) along the shorter arc."""
    dot = sum(a * b for a, b in zip(q0, q1))
    if dot < 0.0:  # q and -q are the same rotation; take the short way round
        q1 = (-q1[0], -q1[1], -q1[2], -q1[3])
        dot = -dot
    if dot > 0.9995:  # nearly parallel: linear interpolation is exact enough and avoids 0/0
        return normalized(tuple(a + u * (b - a) for a, b in zip(q0, q1)))  # type: ignore[arg-type]
    theta = math.acos(min(1.0, dot))
    s0 = math.sin((1.0 - u) * theta) / math.sin(theta)
    s1 = math.sin(u * theta) / math.sin(theta)
    return tuple(s0 * a + s1 * b for a, b in zip(q0, q1))  # type: ignore[return-value]


def rotate(q: Quat, v: Vec3) -> Vec3:
    """The vector ``v`` rotated by the unit quaternion ``q``."""
    x, y, z, w = q
    # v' = v + 2 w (u x v) + 2 u x (u x v), with u the vector part: no trig, no matrix
    tx = 2.0 * (y * v[2] - z * v[1])
    ty = 2.0 * (z * v[0] - x * v[2])
    tz = 2.0 * (x * v[1] - y * v[0])
    return (
        v[0] + w * tx + (y * tz - z * ty),
        v[1] + w * ty + (z * tx - x * tz),
        v[2] + w * tz + (x * ty - y * tx),
    )


def y_up_to_z_up(pos: Vec3, q: Quat) -> tuple[Vec3, Quat]:
    """Convert a pose from a y-up world (Motive's default) to our z-up world.

    The z-up world is the y-up one turned +90 degrees about x: ``(x, y, z) -> (x, -z, y)``; an
    orientation's vector part turns the same way and its scalar part is unchanged.
    """
    return (pos[0], -pos[2], pos[1]), (q[0], -q[2], q[1], q[3])


def z_up_to_y_up(pos: Vec3, q: Quat) -> tuple[Vec3, Quat]:
    """The inverse of :func:`y_up_to_z_up`: express a z-up pose in a y-up world."""
    return (pos[0], pos[2], -pos[1]), (q[0], q[2], -q[1], q[3])
