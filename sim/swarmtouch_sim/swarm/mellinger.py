"""The firmware's Mellinger controller (``controller_mellinger.c``), its position law, vectorised.

The desired force is ``F = m (a_sp + g z) + kp e + kd e_v + ki int(e)`` with the firmware's
gains and its *assumed* mass ``g_vehicleMass = 0.032`` kg (not the drone's: the firmware uses a
fixed number). Its direction sets the desired attitude (yaw-aligned), its projection on the
body z axis the collective thrust, ``massThrust * (F . z_B)`` PWM. The firmware then runs an
SO(3) attitude law producing torques; the simulator tracks the desired roll and pitch with its
attitude loop instead (see :mod:`swarmtouch_sim.swarm.controller`), which is as fast as the
firmware's within a few milliseconds and shapes the position response very little.
"""

from __future__ import annotations

import numpy as np

from swarmtouch_sim.swarm.config import GRAVITY_MPS2, MellingerParams


def mellinger_position(p: MellingerParams, sp_pos_m: np.ndarray, sp_vel_mps: np.ndarray,
                       sp_acc_mps2: np.ndarray, pos_m: np.ndarray, vel_mps: np.ndarray,
                       yaw_deg: np.ndarray, integ: np.ndarray, dt_s: float
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One step of the position law.

    Returns
    -------
    roll_deg, pitch_deg, thrust_pwm
        Desired attitude in the firmware's convention (pitch positive nose up) and the
        collective thrust; ``integ`` (the position error integral, ``(n, 3)``) is updated in place.
    """
    err = sp_pos_m - pos_m
    verr = sp_vel_mps - vel_mps
    integ += err * dt_s
    np.clip(integ[:, :2], -p.i_range_xy, p.i_range_xy, out=integ[:, :2])
    np.clip(integ[:, 2], -p.i_range_z, p.i_range_z, out=integ[:, 2])
    force = p.mass_kg * sp_acc_mps2
    force[:, :2] += p.kp_xy * err[:, :2] + p.kd_xy * verr[:, :2] + p.ki_xy * integ[:, :2]
    force[:, 2] += p.mass_kg * GRAVITY_MPS2 + p.kp_z * err[:, 2] + p.kd_z * verr[:, 2] + p.ki_z * integ[:, 2]
    # Desired body z axis along the force; x_B towards the yaw (the firmware's x_c_des).
    yaw = np.radians(yaw_deg)
    c, s = np.cos(yaw), np.sin(yaw)
    fx_body = force[:, 0] * c + force[:, 1] * s
    fy_body = force[:, 1] * c - force[:, 0] * s
    fz = np.maximum(force[:, 2], 1e-6)
    pitch_deg = -np.degrees(np.arctan2(fx_body, fz))  # nose down (negative) to go +x
    roll_deg = np.degrees(np.arctan2(-fy_body, np.hypot(fx_body, fz)))
    norm = np.linalg.norm(force, axis=1)
    # F . z_B with z_B the current axis: about |F| cos(tilt error); the tilt error is small.
    thrust = p.mass_thrust * norm
    return roll_deg, pitch_deg, thrust


__all__ = ["mellinger_position"]
