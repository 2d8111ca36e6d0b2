"""The whole simulated swarm as one step function over arrays.

:class:`SwarmModel` owns the firmware parts (commander, high-level planner, PID cascade,
supervisor, estimator) and the physical parts (rigid bodies, batteries) of every drone, and
advances them together: :meth:`SwarmModel.step` is one physics step, and every
``physics_rate / position_rate`` steps it also runs one control tick, as the firmware's
stabilizer loop does. It knows nothing about sockets or threads; callers serialise access.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from swarmtouch_sim.swarm.battery import Batteries
from swarmtouch_sim.swarm.commander import (PRIORITY_CRTP, PRIORITY_DISABLE, PRIORITY_HIGHLEVEL,
                                            Commander, Setpoint, SetpointArrays)
from swarmtouch_sim.swarm.config import GRAVITY_MPS2, SwarmConfig
from swarmtouch_sim.swarm.controller import PidCascade
from swarmtouch_sim.swarm.estimator import Estimators
from swarmtouch_sim.swarm.physics import RigidBodies, quaternion_xyzw
from swarmtouch_sim.swarm.planner import DISABLED, FLYING, LANDING, HighLevelPlanner

# Supervisor bitfield positions, as cflib's Supervisor decodes them.
BIT_CAN_BE_ARMED, BIT_IS_ARMED, BIT_AUTO_ARMED, BIT_CAN_FLY, BIT_IS_FLYING = 0, 1, 2, 3, 4
BIT_TUMBLED, BIT_LOCKED, BIT_CRASHED = 5, 6, 7
BIT_HL_ACTIVE, BIT_HL_FINISHED, BIT_HL_DISABLED = 8, 9, 10


@dataclass(frozen=True)
class CollisionEvent:
    """Two drones came closer than the collision distance (reported once per approach)."""

    t_s: float
    drone_a: int
    drone_b: int
    distance_m: float


def pairwise_distance2_m2(pos_m: np.ndarray) -> np.ndarray:
    """Squared distances ``(n, n)`` between drones, ``inf`` on the diagonal.

    One axis at a time: the ``(n, n, 3)`` difference array and its reduction cost 6 % of the
    simulator's CPU at 100 drones (py-spy); this sums the same three squares in the same order.
    """
    x, y, z = pos_m[:, 0], pos_m[:, 1], pos_m[:, 2]
    dx = x[:, None] - x[None, :]
    d2 = dx * dx
    dy = y[:, None] - y[None, :]
    d2 += dy * dy
    dz = z[:, None] - z[None, :]
    d2 += dz * dz
    np.fill_diagonal(d2, np.inf)
    return d2


class SwarmModel:
    """State of ``n`` simulated Crazyflies and the step function that advances them."""

    def __init__(self, config: SwarmConfig) -> None:
        self.config = config
        n = self.n = config.n_drones
        self.rng = np.random.default_rng(config.seed)
        ctl = config.controller
        self.dt_s = 1.0 / config.physics_rate_hz
        self.dt_control_s = 1.0 / ctl.position_rate_hz
        self._control_every = int(round(config.physics_rate_hz / ctl.position_rate_hz))
        self._attitude_every = int(round(config.physics_rate_hz / ctl.attitude_rate_hz))
        self.t_s = 0.0
        self.step_count = 0

        self.body = RigidBodies(config.start_positions_m(), config.airframe,
                                ctl.rate_time_constant_s, ctl.max_rate_dps)
        self.commander = Commander(n, config.commander.stabilize_timeout_s,
                                   config.commander.shutdown_timeout_s)
        self.planner = HighLevelPlanner(n)
        self.planner.last_pos_m[:] = self.body.pos_m
        self.pid = PidCascade(n, ctl)
        self.gains = self.pid.gains
        self.batteries = Batteries(n, config.battery)
        self.estimator = Estimators(self.body.pos_m, config.estimator, self.rng, self.dt_control_s)

        # Auto-armed unless the firmware needs an arming request (Crazyflie 2.1 Brushless).
        self.auto_armed = np.full(n, config.supervisor.auto_arm)
        if config.arming_required is not None:
            self.auto_armed &= ~np.asarray(config.arming_required, dtype=bool)
        self.armed = self.auto_armed.copy()
        self.locked = np.zeros(n, dtype=bool)
        self.crashed = np.zeros(n, dtype=bool)
        self.tumbled = np.zeros(n, dtype=bool)
        self.stabilizer_stopped = np.zeros(n, dtype=bool)
        self.emergency_watchdog_deadline_s = np.full(n, np.inf)
        self._tilted_since_s = np.full(n, np.inf)
        self._upside_down_since_s = np.full(n, np.inf)

        self.setpoint = SetpointArrays.zeros(n)
        self.levelled = np.zeros(n, dtype=bool)
        self.shut_down = np.zeros(n, dtype=bool)
        self.rate_cmd_dps = np.zeros((n, 3))
        self.thrust_cmd_pwm = np.zeros(n)
        self.extpos_quat_xyzw = np.full((n, 4), np.nan)

        self.in_collision = np.zeros(n, dtype=bool)
        self.collision_count = np.zeros(n, dtype=np.int64)
        self.min_distance_m = np.full(n, np.inf)
        self.collision_events: deque[CollisionEvent] = deque(maxlen=10_000)
        self._pair_close = np.zeros((n, n), dtype=bool)
        self.impact_speed_mps = np.zeros(n)
        self._setpoint_latency_s = config.commander.setpoint_latency_s
        self._delayed_setpoints: deque[tuple[float, int, Setpoint | float]] = deque()

    # ----------------------------------------------------------------- views used by the TOC
    @property
    def est_pos_m(self) -> np.ndarray:
        """Estimated positions ``(n, 3)``."""
        return self.estimator.pos_m

    @property
    def est_vel_mps(self) -> np.ndarray:
        """Estimated velocities ``(n, 3)``."""
        return self.estimator.vel_mps

    @property
    def est_var_m2(self) -> np.ndarray:
        """Position variances ``(n, 3)`` (``kalman.varPX/PY/PZ``)."""
        return self.estimator.var_m2

    @property
    def acc_mps2(self) -> np.ndarray:
        """True accelerations ``(n, 3)``; the accelerometer reads them plus gravity."""
        acc = self.body.acc_mps2.copy()
        acc[:, 2] += GRAVITY_MPS2
        return acc

    @property
    def att_deg(self) -> np.ndarray:
        """Attitudes ``(n, 3)`` roll, pitch (positive nose up), yaw in degrees."""
        return self.body.att_deg

    @property
    def extpos_m(self) -> np.ndarray:
        """Last external position received, NaN before the first (``locSrv.x/y/z``)."""
        return self.estimator.extpos_m

    @property
    def target_pos_m(self) -> np.ndarray:
        """Position setpoints the controller is tracking (``ctrltarget``)."""
        return self.setpoint.pos_m

    @property
    def target_vel_mps(self) -> np.ndarray:
        """Velocity commands out of the position loop, in the yaw-aligned body frame."""
        return self.pid.target_vel_mps

    @property
    def yaw_desired_deg(self) -> np.ndarray:
        """Yaw the attitude loop is tracking."""
        return self.pid.attitude_desired_deg[:, 2]

    @property
    def flying(self) -> np.ndarray:
        """Motors on and off the floor."""
        return self.motors_on & ~self.body.on_ground

    @property
    def motors_on(self) -> np.ndarray:
        """A non-zero thrust command reaches the motors."""
        return self.thrust_cmd_pwm > 0.0

    def quaternion_xyzw(self) -> np.ndarray:
        """Attitude quaternions ``(n, 4)``."""
        return quaternion_xyzw(self.body.att_deg)

    def battery_level_pct(self, i: int) -> float:
        """``pm.batteryLevel`` of drone ``i``."""
        return float(self.batteries.level_pct()[i])

    def power_state(self, i: int) -> int:
        """``pm.state`` of drone ``i``."""
        return self.batteries.power_state_of(i, self.t_s)

    @property
    def vbat_v(self) -> np.ndarray:
        """Battery terminal voltages (``pm.vbat``)."""
        return self.batteries.vbat_v

    def can_fly(self, i: int) -> bool:
        """Armed, not locked, not crashed or tumbled."""
        return bool(self.armed[i] and not (self.locked[i] or self.crashed[i] or self.tumbled[i]))

    def supervisor_bits(self, i: int) -> int:
        """The supervisor's state bitfield of drone ``i``."""
        # Read drone i's values only: the telemetry block asks for this 10 times a second per
        # drone, and the whole-swarm properties (flying, trajectory_finished) cost 10x as much.
        planner = self.planner
        hl_state = int(planner.state[i])
        hl_active = hl_state in (FLYING, LANDING) and bool(self.commander.priority[i] == PRIORITY_HIGHLEVEL)
        armed, locked = bool(self.armed[i]), bool(self.locked[i])
        flying = bool(self.thrust_cmd_pwm[i] > 0.0) and not bool(self.body.on_ground[i])
        finished = hl_active and bool((self.t_s - planner.t_begin_s[i]) >= planner.duration_s[i])
        bits = ((armed << BIT_IS_ARMED) | ((not locked and not armed) << BIT_CAN_BE_ARMED)
                | (bool(self.auto_armed[i]) << BIT_AUTO_ARMED) | (self.can_fly(i) << BIT_CAN_FLY)
                | (flying << BIT_IS_FLYING) | (bool(self.tumbled[i]) << BIT_TUMBLED)
                | (locked << BIT_LOCKED) | (bool(self.crashed[i]) << BIT_CRASHED)
                | (hl_active << BIT_HL_ACTIVE) | (finished << BIT_HL_FINISHED)
                | ((hl_state == DISABLED) << BIT_HL_DISABLED))
        return int(bits)

    # ------------------------------------------------------------- commands (one drone each)
    def apply_setpoint(self, i: int, sp: Setpoint) -> bool:
        """A streamed setpoint arrives; it pre-empts the high-level commander.

        With a setpoint latency (:class:`~swarmtouch_sim.swarm.config.CommanderTiming`) it is
        queued and reaches the commander that much later; the return value is then True.
        """
        if self._setpoint_latency_s > 0.0:
            self._delayed_setpoints.append((self.t_s + self._setpoint_latency_s, i, sp))
            return True
        return self._commit_setpoint(i, sp)

    def _deliver_due_setpoints(self) -> None:
        queue = self._delayed_setpoints
        while queue and queue[0][0] <= self.t_s + 1e-9:
            _, i, item = queue.popleft()
            if isinstance(item, Setpoint):
                self._commit_setpoint(i, item)
            else:
                self._commit_setpoint_stop(i, item)

    def _commit_setpoint(self, i: int, sp: Setpoint) -> bool:
        accepted = self.commander.set_setpoint(i, sp, PRIORITY_CRTP, self.t_s)
        if accepted:
            self.planner.disable(i)
        return accepted

    def notify_setpoint_stop(self, i: int, remain_valid_s: float) -> None:
        """The host stops streaming; the high-level commander may take over.

        It travels the setpoint stream's path, so with a setpoint latency it is queued behind
        the setpoints sent before it.
        """
        if self._setpoint_latency_s > 0.0:
            self._delayed_setpoints.append((self.t_s + self._setpoint_latency_s, i, remain_valid_s))
            return
        self._commit_setpoint_stop(i, remain_valid_s)

    def _commit_setpoint_stop(self, i: int, remain_valid_s: float) -> None:
        self.commander.notify_setpoint_stop(i, remain_valid_s, self.t_s)
        self.planner.tell_state(i, self.est_pos_m[i], self.est_vel_mps[i],
                                float(np.radians(self.att_deg[i, 2])))

    def hl_takeoff(self, i: int, height_m: float, yaw_rad: float | None, duration_s: float) -> int:
        """High-level takeoff; returns the firmware's result code."""
        return self.planner.takeoff(i, height_m, yaw_rad, duration_s, self.t_s)

    def hl_land(self, i: int, height_m: float, yaw_rad: float | None, duration_s: float) -> int:
        """High-level land; returns the firmware's result code."""
        return self.planner.land(i, height_m, yaw_rad, duration_s, self.t_s)

    def hl_go_to(self, i: int, goal_m: np.ndarray, yaw_rad: float, duration_s: float, *,
                 relative: bool, linear: bool) -> int:
        """High-level go-to; returns the firmware's result code."""
        return self.planner.go_to(i, goal_m, yaw_rad, duration_s, self.t_s,
                                  relative=relative, linear=linear)

    def hl_stop(self, i: int) -> None:
        """High-level stop: the planner asks for motors off."""
        self.planner.stop(i)

    def extpos(self, i: int, pos_m: np.ndarray, quat_xyzw: np.ndarray | None = None) -> None:
        """An external position (and orientation) measurement arrives."""
        self.estimator.measure_extpos(i, np.asarray(pos_m, dtype=float), self.t_s)
        if quat_xyzw is not None:
            self.extpos_quat_xyzw[i] = quat_xyzw

    def emergency_stop(self, i: int) -> None:
        """Cut the motors and lock the drone until it is rebooted (:meth:`reboot`)."""
        self.locked[i] = True

    def feed_emergency_watchdog(self, i: int) -> None:
        """Arm or feed the emergency-stop watchdog: it stops the drone when not fed in time."""
        self.emergency_watchdog_deadline_s[i] = self.t_s + self.config.commander.emergency_watchdog_timeout_s

    def arm(self, i: int, do_arm: bool) -> bool:
        """Arm or disarm; returns whether the request succeeded (not while locked)."""
        if self.locked[i]:
            return False
        self.armed[i] = do_arm
        return True

    def recover(self, i: int) -> bool:
        """Crash recovery: clears crashed/tumbled when the drone rests on the floor."""
        if self.locked[i] or not self.body.on_ground[i]:
            return False
        self.crashed[i] = False
        self.tumbled[i] = False
        return True

    def set_stabilizer_stop(self, i: int, stop: bool) -> None:
        """The ``stabilizer.stop`` parameter: non-zero cuts the motors."""
        self.stabilizer_stopped[i] = stop

    def reset_estimator(self, i: int) -> None:
        """``kalman.resetEstimation`` was set."""
        self.estimator.reset(i, self.body.pos_m[i])

    def reboot(self, i: int) -> None:
        """Power-cycle drone ``i``: firmware state back to boot, the body stays where it is."""
        self._delayed_setpoints = deque(e for e in self._delayed_setpoints if e[1] != i)
        self.commander.active.clear(np.arange(self.n) == i)
        self.commander.priority[i] = PRIORITY_DISABLE
        self.commander.timestamp_s[i] = self.t_s
        self.planner.stop(i)
        self.planner.group_mask[i] = 0
        self.armed[i] = self.auto_armed[i]
        self.locked[i] = self.crashed[i] = self.tumbled[i] = self.stabilizer_stopped[i] = False
        self.emergency_watchdog_deadline_s[i] = np.inf
        self.estimator.reset(i, self.body.pos_m[i])

    # ------------------------------------------------------------------------ the step function
    def _motors_allowed(self) -> np.ndarray:
        return self.armed & ~self.locked & ~self.crashed & ~self.tumbled & ~self.stabilizer_stopped

    def _control_tick(self) -> None:
        t, dt = self.t_s, self.dt_control_s
        body = self.body
        body.att_deg[:, 2] = (body.att_deg[:, 2] + 180.0) % 360.0 - 180.0
        self.estimator.update(dt, t, body.pos_m, body.vel_mps, body.acc_mps2, body.on_ground)
        yaw_rad = np.radians(body.att_deg[:, 2])
        hl = self.planner.update(t, self.est_pos_m, self.est_vel_mps, yaw_rad)
        self.commander.set_high_level(hl.active, hl.pos_m, hl.vel_mps, hl.acc_mps2, hl.yaw_rad,
                                      hl.stopped, t)
        expired = t > self.emergency_watchdog_deadline_s
        self.locked |= expired
        self.emergency_watchdog_deadline_s[expired] = np.inf
        self.setpoint, self.levelled, self.shut_down = self.commander.effective(t)
        self.pid.reset_on_mode_change(self.setpoint, body.att_deg)
        self.pid.position_step(self.setpoint, self.est_pos_m, self.est_vel_mps, body.att_deg[:, 2])
        self.pid.prepare_attitude(self.setpoint)
        self._supervise(t)
        self._detect_collisions(t)
        self.batteries.step(dt, self.thrust_cmd_pwm / self.config.airframe.max_pwm, t)

    def _supervise(self, t: float) -> None:
        sup = self.config.supervisor
        roll, pitch = np.radians(self.body.att_deg[:, 0]), np.radians(self.body.att_deg[:, 1])
        up = np.cos(roll) * np.cos(pitch)
        tilted = up < np.cos(np.radians(sup.tumble_tilt_deg))
        upside_down = up < -0.2
        self._tilted_since_s = np.where(tilted, np.minimum(self._tilted_since_s, t), np.inf)
        self._upside_down_since_s = np.where(upside_down, np.minimum(self._upside_down_since_s, t), np.inf)
        newly = ((t - self._tilted_since_s) >= sup.tumble_tilt_time_s) | \
                ((t - self._upside_down_since_s) >= sup.upside_down_time_s)
        self.tumbled |= newly

    def _detect_collisions(self, t: float) -> None:
        if self.n < 2:
            return
        d2 = pairwise_distance2_m2(self.body.pos_m)
        self.min_distance_m = np.sqrt(d2.min(axis=1))
        close = d2 < self.config.collision_distance_m ** 2
        if not (close.any() or self._pair_close.any()):
            self.in_collision[:] = False
            return
        for a, b in np.argwhere(np.triu(close & ~self._pair_close, k=1)):
            self.collision_events.append(CollisionEvent(t, int(a), int(b), float(np.sqrt(d2[a, b]))))
            self.collision_count[[a, b]] += 1
        self._pair_close = close
        self.in_collision = close.any(axis=1)

    def _attitude_tick(self) -> None:
        cmd = self.pid.attitude_step(self.setpoint, self.body.att_deg)
        allowed = self._motors_allowed()
        if allowed.all():
            self.thrust_cmd_pwm, self.rate_cmd_dps = cmd.thrust_pwm, cmd.rate_dps
            return
        self.thrust_cmd_pwm = np.where(allowed, cmd.thrust_pwm, 0.0)
        self.rate_cmd_dps = np.where(allowed[:, None], cmd.rate_dps, 0.0)
        self.pid.reset(~allowed, self.body.att_deg)

    def _disturbance(self) -> np.ndarray | None:
        std = self.config.disturbance_force_std_n
        return self.rng.normal(0.0, std, (self.n, 3)) if std > 0.0 else None

    def step(self) -> None:
        """Advance the swarm by one physics step."""
        if self._delayed_setpoints:
            self._deliver_due_setpoints()
        if self.step_count % self._control_every == 0:
            self._control_tick()
        if self.step_count % self._attitude_every == 0:
            self._attitude_tick()
        bat = self.batteries
        max_pwm = self.config.airframe.max_pwm * np.clip(bat.vbat_v / self.config.airframe.nominal_battery_v, 0.0, 1.0)
        result = self.body.step(self.dt_s, self.rate_cmd_dps, self.thrust_cmd_pwm, max_pwm,
                                self._disturbance())
        hard = result.impact_speed_mps > self.config.supervisor.crash_impact_speed_mps
        self.crashed |= hard
        self.impact_speed_mps = np.where(result.landed, result.impact_speed_mps, self.impact_speed_mps)
        self.step_count += 1
        self.t_s = self.step_count * self.dt_s

    def is_control_boundary(self) -> bool:
        """True when the next :meth:`step` starts a control tick (log data is sampled here)."""
        return self.step_count % self._control_every == 0
