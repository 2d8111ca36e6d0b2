"""Rigid-body motion of the drones: thrust, attitude response, drag, gravity and the floor.

The body rates follow their setpoints with a first-order lag (the firmware's rate loop plus
motors, see :class:`~swarmtouch_sim.swarm.config.ControllerParams`), and the collective thrust
follows the PWM command through the motors' lag and the PWM-to-thrust curve. Attitude is held
as roll, pitch, yaw in degrees in the firmware's convention (pitch positive nose up), so the
right-handed pitch is its negative.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarmtouch_sim.swarm.config import GRAVITY_MPS2, AirframeParams

#: Height below which a drone with too little thrust to climb sits on the floor.
GROUND_EPS_M = 1e-4


def thrust_direction(att_deg: np.ndarray) -> np.ndarray:
    """World-frame unit thrust axis ``(n, 3)`` for attitudes in the firmware's convention."""
    rad = np.radians(att_deg)
    rad[:, 1] = -rad[:, 1]
    c, s = np.cos(rad), np.sin(rad)
    cr, cp, cy = c[:, 0], c[:, 1], c[:, 2]
    sr, sp, sy = s[:, 0], s[:, 1], s[:, 2]
    out = np.empty_like(rad)
    out[:, 0] = cy * sp * cr + sy * sr
    out[:, 1] = sy * sp * cr - cy * sr
    out[:, 2] = cp * cr
    return out


def quaternion_xyzw(att_deg: np.ndarray) -> np.ndarray:
    """Right-handed quaternions ``(n, 4)`` as ``[qx, qy, qz, qw]`` (ZYX Euler order)."""
    half = np.radians(att_deg) / 2.0
    half[:, 1] = -half[:, 1]
    cr, sr = np.cos(half[:, 0]), np.sin(half[:, 0])
    cp, sp = np.cos(half[:, 1]), np.sin(half[:, 1])
    cy, sy = np.cos(half[:, 2]), np.sin(half[:, 2])
    return np.stack([sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy,
                     cr * cp * cy + sr * sp * sy], axis=1)


def motor_thrust_n(pwm: np.ndarray, airframe: AirframeParams) -> np.ndarray:
    """Thrust of one motor (N) for a PWM command; zero command means the motor is off."""
    a2, a1, a0 = airframe.pwm_to_thrust_n
    return np.where(pwm > 0.0, a2 * pwm * pwm + a1 * pwm + a0, 0.0)


@dataclass
class StepResult:
    """What happened during one integration step, per drone."""

    impact_speed_mps: np.ndarray
    landed: np.ndarray


class RigidBodies:
    """Positions, velocities, attitudes, body rates and produced thrust of every drone."""

    def __init__(self, start_pos_m: np.ndarray, airframe: AirframeParams,
                 rate_time_constant_s: float, max_rate_dps: float) -> None:
        n = start_pos_m.shape[0]
        self.airframe = airframe
        self.pos_m = start_pos_m.astype(float).copy()
        self.vel_mps = np.zeros((n, 3))
        self.acc_mps2 = np.zeros((n, 3))
        self.att_deg = np.zeros((n, 3))
        self.rate_dps = np.zeros((n, 3))
        self.thrust_n = np.zeros(n)
        self.on_ground = self.pos_m[:, 2] <= GROUND_EPS_M
        self.pos_m[self.on_ground, 2] = 0.0
        self._tau_rate_s = rate_time_constant_s
        self._max_rate_dps = max_rate_dps
        self._alpha_cache: dict[float, tuple[float, float]] = {}
        self._drag = np.array(airframe.drag_n_per_mps)

    def step(self, dt_s: float, rate_cmd_dps: np.ndarray, thrust_cmd_pwm: np.ndarray,
             max_pwm: np.ndarray, disturbance_n: np.ndarray | None) -> StepResult:
        """Advance every drone by ``dt_s``.

        Parameters
        ----------
        rate_cmd_dps
            Body-rate setpoints from the attitude loop, ``(n, 3)``.
        thrust_cmd_pwm
            Collective PWM command per motor, ``(n,)``; 0 is motors off.
        max_pwm
            Highest PWM the battery can deliver at nominal-voltage equivalence, ``(n,)``.
        disturbance_n
            Extra world-frame force ``(n, 3)``, or None.
        """
        af = self.airframe
        if dt_s not in self._alpha_cache:
            self._alpha_cache[dt_s] = (1.0 - np.exp(-dt_s / self._tau_rate_s),
                                       1.0 - np.exp(-dt_s / af.motor_time_constant_s))
        alpha_rate, alpha_motor = self._alpha_cache[dt_s]
        rate_cmd = np.minimum(np.maximum(rate_cmd_dps, -self._max_rate_dps), self._max_rate_dps)
        self.rate_dps += (rate_cmd - self.rate_dps) * alpha_rate
        target_thrust = 4.0 * motor_thrust_n(np.minimum(thrust_cmd_pwm, max_pwm), af)
        self.thrust_n += (target_thrust - self.thrust_n) * alpha_motor

        any_grounded = bool(self.on_ground.any())
        if any_grounded:
            self.att_deg += self.rate_dps * (dt_s * ~self.on_ground)[:, None]
        else:
            self.att_deg += self.rate_dps * dt_s

        force = thrust_direction(self.att_deg) * self.thrust_n[:, None] - self._drag * self.vel_mps
        if disturbance_n is not None:
            force += disturbance_n
        acc = force * (1.0 / af.mass_kg)
        acc[:, 2] -= GRAVITY_MPS2

        self.vel_mps += acc * dt_s
        self.pos_m += self.vel_mps * dt_s
        below = self.pos_m[:, 2] <= 0.0
        if not (any_grounded or below.any()):
            self.acc_mps2 = acc
            return StepResult(impact_speed_mps=np.zeros(self.thrust_n.shape), landed=below)
        # Resting on the floor until the thrust lifts the drone.
        stay_down = self.on_ground & (acc[:, 2] <= 0.0)
        touching = below & ~self.on_ground
        impact = np.where(touching, -self.vel_mps[:, 2], 0.0)
        down = below | stay_down
        keep = (~down)[:, None]
        self.pos_m[:, 2] = np.where(down, 0.0, self.pos_m[:, 2])
        self.vel_mps *= keep
        self.acc_mps2 = acc * keep
        # A drone resting on its legs is level; the floor stops rolling and pitching.
        self.att_deg[:, :2] *= keep
        self.rate_dps[:, :2] *= keep
        self.on_ground = down
        return StepResult(impact_speed_mps=impact, landed=touching)
