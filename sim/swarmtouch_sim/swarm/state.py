"""Snapshots of the simulated swarm's true state, for motion capture and tests.

These are the physical truth, not what the drones estimate: a simulated motion-capture system
samples :class:`SwarmState` and adds its own noise and latency.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DroneState:
    """True state of one drone at one instant.

    Attributes
    ----------
    index, uri
        Drone number and the URI cflib reaches it at.
    t_s
        Simulated time since start.
    pos_m, vel_mps, acc_mps2
        World frame (x forward, y left, z up), metres, m/s, m/s^2.
    rpy_rad
        Right-handed roll, pitch, yaw (ZYX); positive pitch tilts the nose down.
    quat_xyzw
        The same attitude as a unit quaternion ``[x, y, z, w]``.
    est_pos_m
        What the drone's own estimator believes.
    thrust_n, thrust_cmd_pwm, vbat_v
        Produced collective thrust, motor command, battery terminal voltage.
    armed, motors_on, flying, on_ground, crashed, tumbled, locked, in_collision
        Supervisor and simulator flags (``flying`` = motors on and off the floor).
    levelled, shut_down
        The commander's watchdog is levelling the drone / has cut its motors.
    high_level_state
        ``"idle"``, ``"disabled"``, ``"flying"`` or ``"landing"``.
    responding
        False while the simulator ignores this drone's link (simulated radio loss).
    collision_count, min_distance_m
        Approaches closer than the collision distance so far; distance to the nearest drone.
    """

    index: int
    uri: str
    t_s: float
    pos_m: tuple[float, float, float]
    vel_mps: tuple[float, float, float]
    acc_mps2: tuple[float, float, float]
    rpy_rad: tuple[float, float, float]
    quat_xyzw: tuple[float, float, float, float]
    est_pos_m: tuple[float, float, float]
    thrust_n: float
    thrust_cmd_pwm: float
    vbat_v: float
    armed: bool
    motors_on: bool
    flying: bool
    on_ground: bool
    crashed: bool
    tumbled: bool
    locked: bool
    in_collision: bool
    levelled: bool
    shut_down: bool
    high_level_state: str
    responding: bool
    collision_count: int
    min_distance_m: float


@dataclass(frozen=True)
class SwarmState:
    """True state of every drone at one instant, as read-only arrays (first axis = drone).

    Fields have the meaning of :class:`DroneState`'s; :meth:`drone` gives one drone's view.
    """

    t_s: float
    uris: tuple[str, ...]
    pos_m: np.ndarray
    vel_mps: np.ndarray
    acc_mps2: np.ndarray
    rpy_rad: np.ndarray
    quat_xyzw: np.ndarray
    est_pos_m: np.ndarray
    thrust_n: np.ndarray
    thrust_cmd_pwm: np.ndarray
    vbat_v: np.ndarray
    armed: np.ndarray
    motors_on: np.ndarray
    flying: np.ndarray
    on_ground: np.ndarray
    crashed: np.ndarray
    tumbled: np.ndarray
    locked: np.ndarray
    in_collision: np.ndarray
    levelled: np.ndarray
    shut_down: np.ndarray
    high_level_state: tuple[str, ...]
    responding: np.ndarray
    collision_count: np.ndarray
    min_distance_m: np.ndarray

    def __post_init__(self) -> None:
        for value in vars(self).values():
            if isinstance(value, np.ndarray):
                value.setflags(write=False)

    @property
    def n_drones(self) -> int:
        """Number of drones."""
        return len(self.uris)

    def drone(self, i: int) -> DroneState:
        """One drone's state as plain Python values."""
        def vec(a: np.ndarray) -> tuple[float, ...]:
            return tuple(float(v) for v in a[i])
        return DroneState(
            index=i, uri=self.uris[i], t_s=self.t_s, pos_m=vec(self.pos_m),
            vel_mps=vec(self.vel_mps), acc_mps2=vec(self.acc_mps2), rpy_rad=vec(self.rpy_rad),
            quat_xyzw=vec(self.quat_xyzw), est_pos_m=vec(self.est_pos_m),
            thrust_n=float(self.thrust_n[i]), thrust_cmd_pwm=float(self.thrust_cmd_pwm[i]),
            vbat_v=float(self.vbat_v[i]), armed=bool(self.armed[i]),
            motors_on=bool(self.motors_on[i]), flying=bool(self.flying[i]),
            on_ground=bool(self.on_ground[i]), crashed=bool(self.crashed[i]),
            tumbled=bool(self.tumbled[i]), locked=bool(self.locked[i]),
            in_collision=bool(self.in_collision[i]), levelled=bool(self.levelled[i]),
            shut_down=bool(self.shut_down[i]), high_level_state=self.high_level_state[i],
            responding=bool(self.responding[i]), collision_count=int(self.collision_count[i]),
            min_distance_m=float(self.min_distance_m[i]))
