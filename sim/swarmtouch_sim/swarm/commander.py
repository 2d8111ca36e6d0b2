"""The firmware commander: one active setpoint per drone, priorities and the watchdog.

As in the firmware's ``commander.c``, a setpoint replaces the active one only when its priority
is at least the active priority; streamed (CRTP) setpoints outrank the high-level commander and
pre-empt it. ``notify_setpoint_stop`` lowers the priority and ages the active setpoint so that
it stays valid only ``remain_valid`` longer. A streamed setpoint that is not refreshed is
levelled after the stabilise timeout and replaced by the null setpoint (motors off) after the
shutdown timeout.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

MODE_DISABLE, MODE_ABS, MODE_VELOCITY = 0, 1, 2
AX_X, AX_Y, AX_Z, AX_ROLL, AX_PITCH, AX_YAW = range(6)
PRIORITY_DISABLE, PRIORITY_HIGHLEVEL, PRIORITY_CRTP = 0, 1, 2
PRIORITY_LOWEST = PRIORITY_HIGHLEVEL


@dataclass
class Setpoint:
    """One decoded setpoint, in the firmware's ``setpoint_t`` units.

    Attitude is ``[roll, pitch, yaw]`` in degrees with the firmware's pitch sign (positive nose
    up); rates in degrees per second; thrust as a 16-bit PWM value. ``modes`` holds the mode of
    x, y, z, roll, pitch and yaw.
    """

    modes: tuple[int, int, int, int, int, int] = (MODE_DISABLE,) * 6
    pos_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    vel_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    acc_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    attitude_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rate_dps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    thrust_pwm: float = 0.0
    velocity_body: bool = False


NULL_SETPOINT = Setpoint()


@dataclass
class SetpointArrays:
    """Setpoints of every drone as arrays (the commander's view at one instant)."""

    modes: np.ndarray
    pos_m: np.ndarray
    vel_mps: np.ndarray
    acc_mps2: np.ndarray
    attitude_deg: np.ndarray
    rate_dps: np.ndarray
    thrust_pwm: np.ndarray
    velocity_body: np.ndarray

    @classmethod
    def zeros(cls, n: int) -> "SetpointArrays":
        """Null setpoints for ``n`` drones."""
        return cls(np.zeros((n, 6), dtype=np.int8), np.zeros((n, 3)), np.zeros((n, 3)),
                   np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n),
                   np.zeros(n, dtype=bool))

    def copy(self) -> "SetpointArrays":
        """Deep copy."""
        return SetpointArrays(*(a.copy() for a in (self.modes, self.pos_m, self.vel_mps,
                                                   self.acc_mps2, self.attitude_deg,
                                                   self.rate_dps, self.thrust_pwm,
                                                   self.velocity_body)))

    def put(self, i: int, sp: Setpoint) -> None:
        """Store one drone's setpoint."""
        self.modes[i] = sp.modes
        self.pos_m[i] = sp.pos_m
        self.vel_mps[i] = sp.vel_mps
        self.acc_mps2[i] = sp.acc_mps2
        self.attitude_deg[i] = sp.attitude_deg
        self.rate_dps[i] = sp.rate_dps
        self.thrust_pwm[i] = sp.thrust_pwm
        self.velocity_body[i] = sp.velocity_body

    def clear(self, mask: np.ndarray) -> None:
        """Make the masked drones' setpoints null."""
        for a in (self.modes, self.pos_m, self.vel_mps, self.acc_mps2, self.attitude_deg,
                  self.rate_dps, self.thrust_pwm, self.velocity_body):
            a[mask] = 0


@dataclass
class Commander:
    """Active setpoint, its priority and timestamp, per drone."""

    n_drones: int
    stabilize_timeout_s: float
    shutdown_timeout_s: float
    active: SetpointArrays = field(init=False)
    priority: np.ndarray = field(init=False)
    timestamp_s: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.active = SetpointArrays.zeros(self.n_drones)
        self.priority = np.full(self.n_drones, PRIORITY_DISABLE, dtype=np.int8)
        self.timestamp_s = np.zeros(self.n_drones)

    def set_setpoint(self, i: int, sp: Setpoint, priority: int, t_s: float) -> bool:
        """Offer a setpoint; returns True when accepted (priority high enough)."""
        if priority < self.priority[i]:
            return False
        self.active.put(i, sp)
        self.priority[i] = priority
        self.timestamp_s[i] = t_s
        return True

    def set_high_level(self, mask: np.ndarray, pos_m: np.ndarray, vel_mps: np.ndarray,
                       acc_mps2: np.ndarray, yaw_rad: np.ndarray, null: np.ndarray,
                       t_s: float) -> None:
        """Offer the high-level commander's setpoints (position, or null where ``null``)."""
        allowed = self.priority <= PRIORITY_HIGHLEVEL
        take = (mask | null) & allowed
        if not take.any():
            return
        self.active.clear(take)
        fly = take & mask & ~null
        self.active.modes[fly] = (MODE_ABS, MODE_ABS, MODE_ABS, MODE_DISABLE, MODE_DISABLE, MODE_ABS)
        self.active.pos_m[fly] = pos_m[fly]
        self.active.vel_mps[fly] = vel_mps[fly]
        self.active.acc_mps2[fly] = acc_mps2[fly]
        self.active.attitude_deg[fly, 2] = np.degrees(yaw_rad[fly])
        self.priority[take] = PRIORITY_HIGHLEVEL
        self.timestamp_s[take] = t_s

    def notify_setpoint_stop(self, i: int, remain_valid_s: float, t_s: float) -> None:
        """Lower the priority and age the setpoint so it stays valid ``remain_valid_s`` more."""
        setback_s = max(self.shutdown_timeout_s - remain_valid_s, 0.0)
        self.timestamp_s[i] = min(self.timestamp_s[i], t_s - setback_s)
        self.priority[i] = PRIORITY_LOWEST

    def effective(self, t_s: float) -> tuple[SetpointArrays, np.ndarray, np.ndarray]:
        """The setpoints the controller runs on now, with the watchdog applied.

        Returns
        -------
        setpoints, levelled, shut_down
            Setpoints after the watchdog, and per drone whether it levelled or shut down.
        """
        age_s = t_s - self.timestamp_s
        shut_down = age_s > self.shutdown_timeout_s
        levelled = (age_s > self.stabilize_timeout_s) & ~shut_down
        if not (shut_down.any() or levelled.any()):
            return self.active, levelled, shut_down
        sp = self.active.copy()
        sp.clear(shut_down)
        if levelled.any():
            sp.modes[levelled, AX_X] = MODE_DISABLE
            sp.modes[levelled, AX_Y] = MODE_DISABLE
            sp.modes[levelled, AX_ROLL] = MODE_ABS
            sp.modes[levelled, AX_PITCH] = MODE_ABS
            sp.modes[levelled, AX_YAW] = MODE_VELOCITY
            sp.attitude_deg[levelled, :2] = 0.0
            sp.rate_dps[levelled, 2] = 0.0
        return sp, levelled, shut_down
