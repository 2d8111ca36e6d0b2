"""The high-level commander's planner, vectorised over drones.

Follows the firmware's ``planner.c`` state machine: IDLE (stopped: it asks for motors off),
DISABLED (pre-empted by streamed setpoints: it asks for nothing), FLYING and LANDING. Takeoff is
accepted only from IDLE, land from anything but LANDING, and a finished landing returns to IDLE.
Trajectories are the firmware's single-piece 7th-order polynomials that start from the current
position, velocity and acceleration with zero jerk, and end at rest with zero jerk.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

IDLE, DISABLED, FLYING, LANDING = 0, 1, 2, 3
STATE_NAMES = {IDLE: "idle", DISABLED: "disabled", FLYING: "flying", LANDING: "landing"}
_N_COEF = 8
_POWERS = np.arange(_N_COEF)


@lru_cache(maxsize=64)
def _boundary_matrix(duration_s: float) -> np.ndarray:
    """Rows: position, velocity, acceleration and jerk of a 7th-order polynomial at 0 and T."""
    rows = []
    for t in (0.0, duration_s):
        for deriv in range(4):
            row = np.zeros(_N_COEF)
            for k in range(deriv, _N_COEF):
                factor = np.prod(np.arange(k - deriv + 1, k + 1)) if deriv else 1.0
                row[k] = factor * t ** (k - deriv)
            rows.append(row)
    return np.array(rows)


def seventh_order_coefficients(start: np.ndarray, start_vel: np.ndarray, start_acc: np.ndarray,
                               goal: np.ndarray, duration_s: float) -> np.ndarray:
    """Coefficients ``(dims, 8)`` of the no-jerk 7th-order polynomial from a state to rest at goal.

    Parameters
    ----------
    start, start_vel, start_acc
        Initial position, velocity and acceleration, one entry per dimension.
    goal
        Final position; the polynomial ends there with zero velocity, acceleration and jerk.
    duration_s
        Time to reach the goal, positive.
    """
    zeros = np.zeros_like(start)
    rhs = np.stack([start, start_vel, start_acc, zeros, goal, zeros, zeros, zeros])
    return np.linalg.solve(_boundary_matrix(float(duration_s)), rhs).T


def linear_coefficients(start: np.ndarray, goal: np.ndarray, duration_s: float) -> np.ndarray:
    """Coefficients ``(dims, 8)`` of a straight constant-velocity move (``go_to`` with linear)."""
    coef = np.zeros((start.shape[0], _N_COEF))
    coef[:, 0] = start
    coef[:, 1] = (goal - start) / duration_s
    return coef


def wrap_pi(angle_rad: np.ndarray | float) -> np.ndarray | float:
    """Wrap an angle to ``[-pi, pi)``."""
    return (np.asarray(angle_rad) + np.pi) % (2.0 * np.pi) - np.pi


@dataclass
class PlannerOutput:
    """What the planner asks the commander for at one tick, per drone.

    ``active`` drones get a position setpoint (pos, vel, acc, yaw); ``stopped`` drones get the
    null setpoint (motors off); others nothing.
    """

    active: np.ndarray
    stopped: np.ndarray
    pos_m: np.ndarray
    vel_mps: np.ndarray
    acc_mps2: np.ndarray
    yaw_rad: np.ndarray


class HighLevelPlanner:
    """Per-drone trajectory planners in arrays (``state``, coefficients, start times)."""

    def __init__(self, n_drones: int) -> None:
        self.state = np.full(n_drones, IDLE, dtype=np.int8)
        # Per drone, rows 0-3: polynomial of x, y, z, yaw; rows 4-7 and 8-11: its first and
        # second derivatives, so one product with the powers of time evaluates everything.
        self.basis = np.zeros((n_drones, 12, _N_COEF))
        self.t_begin_s = np.zeros(n_drones)
        self.duration_s = np.ones(n_drones)
        self.group_mask = np.zeros(n_drones, dtype=np.uint8)
        # The "last setpoint" the firmware keeps as initial condition for the next plan.
        self.last_pos_m = np.zeros((n_drones, 3))
        self.last_vel_mps = np.zeros((n_drones, 3))
        self.last_acc_mps2 = np.zeros((n_drones, 3))
        self.last_yaw_rad = np.zeros(n_drones)

    def in_group(self, i: int, mask: int) -> bool:
        """The firmware's ``isInGroup``: mask 0 addresses everyone."""
        return mask == 0 or (int(self.group_mask[i]) & mask) != 0

    def tell_state(self, i: int, pos_m: np.ndarray, vel_mps: np.ndarray, yaw_rad: float) -> None:
        """Set the initial condition for the next plan (``crtpCommanderHighLevelTellState``)."""
        self.last_pos_m[i] = pos_m
        self.last_vel_mps[i] = vel_mps
        self.last_acc_mps2[i] = 0.0
        self.last_yaw_rad[i] = yaw_rad

    def _plan(self, i: int, goal_m: np.ndarray, goal_yaw_rad: float, duration_s: float,
              t_s: float, state: int, *, from_rest: bool, linear: bool = False) -> None:
        duration_s = max(float(duration_s), 1e-3)
        yaw0 = float(wrap_pi(self.last_yaw_rad[i]))
        yaw1 = yaw0 + float(wrap_pi(wrap_pi(goal_yaw_rad) - yaw0))
        start = np.append(self.last_pos_m[i], yaw0)
        goal = np.append(goal_m, yaw1)
        if linear:
            coef = linear_coefficients(start, goal, duration_s)
        else:
            vel = np.zeros(4) if from_rest else np.append(self.last_vel_mps[i], 0.0)
            acc = np.zeros(4) if from_rest else np.append(self.last_acc_mps2[i], 0.0)
            coef = seventh_order_coefficients(start, vel, acc, goal, duration_s)
        self.basis[i] = 0.0
        self.basis[i, 0:4] = coef
        self.basis[i, 4:8, :-1] = coef[:, 1:] * _POWERS[1:]
        self.basis[i, 8:12, :-2] = coef[:, 2:] * (_POWERS[2:] * (_POWERS[2:] - 1))
        self.t_begin_s[i] = t_s
        self.duration_s[i] = duration_s
        self.state[i] = state

    def _vertical(self, i: int, height_m: float, yaw_rad: float | None, duration_s: float,
                  t_s: float, state: int) -> None:
        goal = self.last_pos_m[i].copy()
        goal[2] = height_m
        hover_yaw = self.last_yaw_rad[i] if yaw_rad is None else yaw_rad
        self._plan(i, goal, hover_yaw, duration_s, t_s, state, from_rest=True)

    def takeoff(self, i: int, height_m: float, yaw_rad: float | None, duration_s: float,
                t_s: float) -> int:
        """Plan a vertical takeoff; returns the firmware's result code (1 = refused, not idle)."""
        if self.state[i] != IDLE:
            return 1
        self._vertical(i, height_m, yaw_rad, duration_s, t_s, FLYING)
        return 0

    def land(self, i: int, height_m: float, yaw_rad: float | None, duration_s: float,
             t_s: float) -> int:
        """Plan a vertical landing; refused (1) while already landing."""
        if self.state[i] == LANDING:
            return 1
        self._vertical(i, height_m, yaw_rad, duration_s, t_s, LANDING)
        return 0

    def go_to(self, i: int, goal_m: np.ndarray, yaw_rad: float, duration_s: float, t_s: float,
              *, relative: bool, linear: bool) -> int:
        """Plan a move from the current setpoint (or state, when not flying a plan) to a goal."""
        if self.state[i] in (FLYING, LANDING):
            self._sample_into_last(i, t_s)
        goal = np.asarray(goal_m, dtype=float)
        if relative:
            goal = goal + self.last_pos_m[i]
            yaw_rad = yaw_rad + float(self.last_yaw_rad[i])
        self._plan(i, goal, yaw_rad, duration_s, t_s, FLYING, from_rest=False, linear=linear)
        return 0

    def stop(self, i: int) -> None:
        """Stop: the planner then asks for motors off."""
        self.state[i] = IDLE

    def disable(self, i: int) -> None:
        """Hand control to streamed setpoints (``crtpCommanderHighLevelDisable``)."""
        self.state[i] = DISABLED

    def _tau_s(self, t_s: float) -> np.ndarray:
        return np.clip(t_s - self.t_begin_s, 0.0, self.duration_s)

    def _evaluate(self, tau_s: np.ndarray, basis: np.ndarray) -> tuple[np.ndarray, ...]:
        out = np.matmul(basis, (tau_s[:, None] ** _POWERS)[:, :, None])[:, :, 0]
        return out[:, 0:4], out[:, 4:8], out[:, 8:12]

    def _sample_into_last(self, i: int, t_s: float) -> None:
        tau = self._tau_s(t_s)[i:i + 1]
        pos, vel, acc = self._evaluate(tau, self.basis[i:i + 1])
        self.last_pos_m[i], self.last_vel_mps[i], self.last_acc_mps2[i] = pos[0, :3], vel[0, :3], acc[0, :3]
        self.last_yaw_rad[i] = pos[0, 3]

    def update(self, t_s: float, est_pos_m: np.ndarray, est_vel_mps: np.ndarray,
               est_yaw_rad: np.ndarray) -> PlannerOutput:
        """Run one high-level commander tick for every drone.

        Drones that are idle or disabled track the state estimate as their "last setpoint", so a
        later plan starts where the drone is. A landing that has ended becomes idle.
        """
        planning = (self.state == FLYING) | (self.state == LANDING)
        if not planning.any():
            self.last_pos_m, self.last_vel_mps = est_pos_m.copy(), est_vel_mps.copy()
            self.last_acc_mps2[:] = 0.0
            self.last_yaw_rad = est_yaw_rad.copy()
            zeros = np.zeros_like(est_pos_m)
            return PlannerOutput(active=planning, stopped=self.state == IDLE, pos_m=zeros,
                                 vel_mps=zeros, acc_mps2=zeros, yaw_rad=np.zeros_like(est_yaw_rad))
        elapsed = t_s - self.t_begin_s
        pos, vel, acc = self._evaluate(np.clip(elapsed, 0.0, self.duration_s), self.basis)
        self.state[(self.state == LANDING) & (elapsed >= self.duration_s)] = IDLE
        pl = planning[:, None]
        self.last_pos_m = np.where(pl, pos[:, :3], est_pos_m)
        self.last_vel_mps = np.where(pl, vel[:, :3], est_vel_mps)
        self.last_acc_mps2 = np.where(pl, acc[:, :3], 0.0)
        self.last_yaw_rad = np.where(planning, pos[:, 3], est_yaw_rad)
        return PlannerOutput(active=planning, stopped=self.state == IDLE, pos_m=pos[:, :3],
                             vel_mps=vel[:, :3], acc_mps2=acc[:, :3], yaw_rad=pos[:, 3])

    def trajectory_finished(self, t_s: float) -> np.ndarray:
        """Per drone: a plan exists and its end time has passed (supervisor bit 9)."""
        return (t_s - self.t_begin_s) >= self.duration_s
