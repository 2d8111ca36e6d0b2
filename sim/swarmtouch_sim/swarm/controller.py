"""The firmware's PID cascade (``controller_pid.c``), vectorised over drones.

Position -> velocity runs at the position rate (100 Hz) and produces roll/pitch angles and a
thrust command; attitude runs at the attitude rate (500 Hz) and produces body-rate setpoints.
Angles are degrees in the firmware's convention (pitch positive nose up), positions are in the
world frame, and the x/y loops run in the yaw-aligned body frame, as in the firmware.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarmtouch_sim.swarm.commander import (AX_PITCH, AX_ROLL, AX_X, AX_Y, AX_YAW, AX_Z,
                                            MODE_ABS, MODE_DISABLE, MODE_VELOCITY,
                                            SetpointArrays)
from swarmtouch_sim.swarm.config import ControllerParams
from swarmtouch_sim.swarm.mellinger import mellinger_position


_MIN_VEL_LIMIT = np.array([0.0, 0.0, 0.5])  # the firmware keeps z >= 0.5 m/s for landing detectors


def _clamp(x: np.ndarray, lo: np.ndarray | float, hi: np.ndarray | float) -> np.ndarray:
    return np.minimum(np.maximum(x, lo), hi)


def cap_angle_deg(angle_deg: np.ndarray) -> np.ndarray:
    """Wrap degrees to ``[-180, 180)`` (the firmware's ``capAngle``)."""
    return (angle_deg + 180.0) % 360.0 - 180.0


class GainBank:
    """Per-drone controller gains, so parameter writes change one drone only.

    Position and velocity gains are ``(n, 3)`` for x, y, z; attitude gains ``(n, 3)`` for roll,
    pitch, yaw.
    """

    def __init__(self, n: int, p: ControllerParams) -> None:
        ones = np.ones((n, 3))
        self.pos_kp = ones * [p.pos_xy.kp, p.pos_xy.kp, p.pos_z.kp]
        self.pos_ki = ones * [p.pos_xy.ki, p.pos_xy.ki, p.pos_z.ki]
        self.vel_kp = ones * [p.vel_xy.kp, p.vel_xy.kp, p.vel_z.kp]
        self.vel_ki = ones * [p.vel_xy.ki, p.vel_xy.ki, p.vel_z.ki]
        self.att_kp = ones * [p.attitude_rp.kp, p.attitude_rp.kp, p.attitude_yaw.kp]
        self.att_ki = ones * [p.attitude_rp.ki, p.attitude_rp.ki, p.attitude_yaw.ki]
        self.att_kd = ones * [p.attitude_rp.kd, p.attitude_rp.kd, p.attitude_yaw.kd]
        self.att_ilimit = ones * [p.attitude_rp.integration_limit,
                                  p.attitude_rp.integration_limit,
                                  p.attitude_yaw.integration_limit]
        self.vel_max_mps = ones * [p.pos_xy.output_limit / 1.1, p.pos_xy.output_limit / 1.1,
                                   p.pos_z.output_limit / 1.1]
        self.thrust_base_pwm = np.full(n, p.thrust_base_pwm)
        self.thrust_min_pwm = np.full(n, p.thrust_min_pwm)


@dataclass
class AttitudeCommand:
    """Output of the attitude loop: body-rate setpoints (deg/s) and thrust (PWM)."""

    rate_dps: np.ndarray
    thrust_pwm: np.ndarray


class PidCascade:
    """Integrators and memories of every drone's cascade, with the firmware's update rules."""

    def __init__(self, n: int, params: ControllerParams) -> None:
        self.p = params
        self.gains = GainBank(n, params)
        self.dt_pos_s = 1.0 / params.position_rate_hz
        self.dt_att_s = 1.0 / params.attitude_rate_hz
        self.pos_integ = np.zeros((n, 3))
        self.vel_integ = np.zeros((n, 3))
        self.att_integ = np.zeros((n, 3))
        self.att_prev_deg = np.zeros((n, 3))
        self.attitude_desired_deg = np.zeros((n, 3))
        self.actuator_thrust_pwm = np.zeros(n)
        self.target_vel_mps = np.zeros((n, 3))
        self._prev_modes = np.full((n, 6), -1, dtype=np.int8)

    def reset(self, mask: np.ndarray, att_deg: np.ndarray) -> None:
        """Reset all loops of the masked drones (``controllerResetAllPids``)."""
        self.pos_integ[mask] = 0.0
        self.vel_integ[mask] = 0.0
        self.att_integ[mask] = 0.0
        self.att_prev_deg[mask] = att_deg[mask]
        self.attitude_desired_deg[mask, :2] = att_deg[mask, :2]

    def reset_on_mode_change(self, sp: SetpointArrays, att_deg: np.ndarray) -> None:
        """The firmware resets every PID when a drone's setpoint modes change."""
        changed = np.any(sp.modes != self._prev_modes, axis=1)
        if changed.any():
            self.reset(changed, att_deg)
            self._prev_modes[changed] = sp.modes[changed]

    def position_step(self, sp: SetpointArrays, pos_m: np.ndarray, vel_mps: np.ndarray,
                      yaw_deg: np.ndarray) -> None:
        """Position and velocity loops: update desired roll/pitch and the thrust command."""
        g, dt = self.gains, self.dt_pos_s
        yaw = np.radians(yaw_deg)
        c, s = np.cos(yaw), np.sin(yaw)

        def to_body(v: np.ndarray) -> np.ndarray:
            out = v.copy()
            out[:, 0] = v[:, 0] * c + v[:, 1] * s
            out[:, 1] = v[:, 1] * c - v[:, 0] * s
            return out

        pos_abs = sp.modes[:, :3] == MODE_ABS
        if self.p.kind == "mellinger" and pos_abs.all():
            self._mellinger_step(sp, pos_m, vel_mps, yaw_deg)
            return
        err = to_body(sp.pos_m - pos_m)  # the rotation is linear: R(a) - R(b) = R(a - b)
        integ = _clamp(self.pos_integ + err * dt, -5000.0, 5000.0)
        self.pos_integ = np.where(pos_abs, integ, self.pos_integ)
        limit = np.maximum(g.vel_max_mps, _MIN_VEL_LIMIT) * 1.1
        pid_vel = _clamp(g.pos_kp * err + g.pos_ki * self.pos_integ, -limit, limit)
        body_vel = np.where(sp.velocity_body[:, None], sp.vel_mps, to_body(sp.vel_mps))
        vel_cmd = np.where(pos_abs, pid_vel, body_vel)
        self.target_vel_mps = vel_cmd

        verr = vel_cmd - to_body(vel_mps)
        self.vel_integ = _clamp(self.vel_integ + verr * dt, -5000.0, 5000.0)
        out = g.vel_kp * verr + g.vel_ki * self.vel_integ
        rp = self.p.roll_pitch_limit_deg
        # The PID output limit (110 % of the tilt limit) applies first, then the tilt limit.
        tilt = _clamp(-_clamp(out[:, :2], -rp * 1.1, rp * 1.1), -rp, rp)
        self.attitude_desired_deg[:, 1] = tilt[:, 0]
        self.attitude_desired_deg[:, 0] = tilt[:, 1]
        z_limit = self.p.vel_z.output_limit
        thrust = _clamp(out[:, 2], -z_limit, z_limit) * self.p.thrust_scale + g.thrust_base_pwm
        self.actuator_thrust_pwm = _clamp(np.maximum(thrust, g.thrust_min_pwm), 0.0, 65535.0)

    def _mellinger_step(self, sp: SetpointArrays, pos_m: np.ndarray, vel_mps: np.ndarray,
                        yaw_deg: np.ndarray) -> None:
        """Position law of ``controller_mellinger.c`` (absolute position setpoints only; other
        modes fly the PID cascade, a simplification: the firmware's Mellinger has its own)."""
        roll, pitch, thrust = mellinger_position(self.p.mellinger, sp.pos_m, sp.vel_mps, sp.acc_mps2,
                                                 pos_m, vel_mps, yaw_deg, self.pos_integ, self.dt_pos_s)
        self.attitude_desired_deg[:, 0] = roll
        self.attitude_desired_deg[:, 1] = pitch
        self.target_vel_mps = sp.vel_mps.copy()
        self.actuator_thrust_pwm = _clamp(thrust, 0.0, 65535.0)

    def prepare_attitude(self, sp: SetpointArrays) -> None:
        """Cache what the attitude loop needs from the setpoint until the next control tick.

        Setpoints and the position loop's outputs change only at control ticks, so the attitude
        ticks in between reuse these masks and the selected thrust.
        """
        modes = sp.modes
        self._yaw_velocity = modes[:, AX_YAW] == MODE_VELOCITY
        self._yaw_abs = modes[:, AX_YAW] == MODE_ABS
        self._manual_rp = (modes[:, AX_X] == MODE_DISABLE) | (modes[:, AX_Y] == MODE_DISABLE)
        self._rate_override = np.zeros((modes.shape[0], 3), dtype=bool)
        self._rate_override[:, 0] = modes[:, AX_ROLL] == MODE_VELOCITY
        self._rate_override[:, 1] = modes[:, AX_PITCH] == MODE_VELOCITY
        self._thrust_pwm = np.where(modes[:, AX_Z] == MODE_DISABLE, sp.thrust_pwm,
                                    self.actuator_thrust_pwm)
        self._off = self._thrust_pwm == 0.0
        self._any = (self._yaw_velocity.any(), self._yaw_abs.any(), self._manual_rp.any(),
                     self._rate_override.any(), self._off.any())

    def attitude_step(self, sp: SetpointArrays, att_deg: np.ndarray) -> AttitudeCommand:
        """Yaw setpoint, attitude loop and thrust selection for one attitude tick.

        Call :meth:`prepare_attitude` after every change of setpoint or position loop.
        """
        g, dt = self.gains, self.dt_att_s
        desired = self.attitude_desired_deg
        any_yaw_vel, any_yaw_abs, any_manual, any_override, any_off = self._any
        if any_yaw_vel:
            desired[:, 2] += self._yaw_velocity * sp.rate_dps[:, 2] * dt
        if any_yaw_abs:
            desired[:, 2] = np.where(self._yaw_abs, sp.attitude_deg[:, 2], desired[:, 2])
        desired[:, 2] = cap_angle_deg(desired[:, 2])
        if any_manual:
            desired[:, :2] = np.where(self._manual_rp[:, None], sp.attitude_deg[:, :2], desired[:, :2])

        err = desired - att_deg
        err[:, 2] = cap_angle_deg(err[:, 2])
        self.att_integ = _clamp(self.att_integ + err * dt, -g.att_ilimit, g.att_ilimit)
        deriv = cap_angle_deg(self.att_prev_deg - att_deg) * (1.0 / dt)
        self.att_prev_deg = att_deg.copy()
        rate = g.att_kp * err + g.att_ki * self.att_integ + g.att_kd * deriv
        if any_override:
            rate = np.where(self._rate_override, sp.rate_dps, rate)
        if any_off:
            self.reset(self._off, att_deg)
            desired[self._off, 2] = att_deg[self._off, 2]
            rate[self._off] = 0.0
        return AttitudeCommand(rate_dps=rate, thrust_pwm=self._thrust_pwm)


__all__ = ["AttitudeCommand", "GainBank", "PidCascade", "cap_angle_deg"]
