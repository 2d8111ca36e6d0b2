"""Parameters of the simulated Crazyflie swarm, as frozen dataclasses.

Every number here has a source: the Crazyflie 2.1 firmware's ``platform_defaults_cf2.h`` and
``position_controller_pid.c`` (controller gains and limits), the commander's watchdog
(``COMMANDER_WDT_TIMEOUT_*``), and published system identification of the Crazyflie 2.0/2.1
(mass, PWM-to-thrust curve). Where the simulator replaces a part of the firmware by a model the
docstring says so.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: CrazySim's cflib-side convention: drone ``i`` listens on UDP port ``BASE_PORT + i``.
CRAZYSIM_BASE_PORT = 19850
GRAVITY_MPS2 = 9.81


@dataclass(frozen=True)
class AirframeParams:
    """Physical constants of one Crazyflie 2.1 with stock (legacy) propellers.

    Attributes
    ----------
    mass_kg
        Take-off mass, firmware ``CF_MASS`` (0.029 kg with a small marker deck).
    pwm_to_thrust_n
        Quadratic coefficients ``(a2, a1, a0)`` of one motor's thrust in newtons for a 16-bit
        PWM value ``u``: ``F = a2 u^2 + a1 u + a0`` (system identification of the Crazyflie 2.0,
        Förster 2015). At the firmware's ``thrustBase`` of 36000 four motors give 0.26 N, a hover
        at 0.0267 kg, which is why that base works.
    motor_time_constant_s
        First-order lag from commanded to produced thrust (brushed motors and propellers).
    drag_n_per_mps
        Linear aerodynamic drag on translation, per axis.
    max_pwm
        Full-scale motor command (``UINT16_MAX``).
    nominal_battery_v
        Voltage the firmware's battery compensation scales PWM to; below it full thrust sags.
    """

    mass_kg: float = 0.027
    pwm_to_thrust_n: tuple[float, float, float] = (2.130295e-11, 1.032633e-6, 5.484560e-4)
    motor_time_constant_s: float = 0.025
    drag_n_per_mps: tuple[float, float, float] = (0.01, 0.01, 0.015)
    max_pwm: float = 65535.0
    nominal_battery_v: float = 4.2


@dataclass(frozen=True)
class PidGains:
    """One PID axis as the firmware's ``pid.c`` runs it (derivative on the measurement)."""

    kp: float
    ki: float
    kd: float = 0.0
    integration_limit: float = 5000.0
    output_limit: float = 0.0


@dataclass(frozen=True)
class MellingerParams:
    """``controller_mellinger.c`` defaults (the firmware of 2018, as the shared flights flew).

    Force gains are N per m, N per m/s and N per m s; ``mass_kg`` is the firmware's assumed
    mass and ``mass_thrust`` its newton-to-PWM factor.
    """

    mass_kg: float = 0.032
    mass_thrust: float = 132000.0
    kp_xy: float = 0.4
    kd_xy: float = 0.2
    ki_xy: float = 0.05
    i_range_xy: float = 2.0
    kp_z: float = 1.25
    kd_z: float = 0.4
    ki_z: float = 0.05
    i_range_z: float = 0.4


@dataclass(frozen=True)
class ControllerParams:
    """The firmware's default PID cascade (``controller_pid.c``) with its limits.

    The position and velocity loops run at ``position_rate_hz``, the attitude loop at
    ``attitude_rate_hz``, exactly as the firmware schedules them. The innermost body-rate loop and
    the motors are replaced by a first-order response of time constant ``rate_time_constant_s``:
    with the firmware's rate gains (250, 500, 2.5) that loop settles in a few milliseconds, an
    order of magnitude faster than the attitude loop above it, so it shapes the lag very little.

    Angles are in degrees and rates in degrees per second, as in the firmware.
    """

    pos_xy: PidGains = PidGains(kp=2.0, ki=0.0, output_limit=1.0 * 1.1)
    pos_z: PidGains = PidGains(kp=2.0, ki=0.5, output_limit=1.0 * 1.1)
    vel_xy: PidGains = PidGains(kp=25.0, ki=1.0, output_limit=20.0 * 1.1)
    vel_z: PidGains = PidGains(kp=25.0, ki=15.0, output_limit=65535.0 / 2.0 / 1000.0)
    attitude_rp: PidGains = PidGains(kp=6.0, ki=3.0, integration_limit=20.0)
    attitude_yaw: PidGains = PidGains(kp=6.0, ki=1.0, kd=0.35, integration_limit=360.0)
    roll_pitch_limit_deg: float = 20.0
    thrust_base_pwm: float = 36000.0
    thrust_min_pwm: float = 20000.0
    thrust_scale: float = 1000.0
    rate_time_constant_s: float = 0.02
    max_rate_dps: float = 720.0
    position_rate_hz: float = 100.0
    attitude_rate_hz: float = 500.0
    kind: str = "pid"
    mellinger: MellingerParams = MellingerParams()


@dataclass(frozen=True)
class CommanderTiming:
    """Watchdog of the firmware's commander, and the high-level commander's rate.

    A streamed setpoint older than ``stabilize_timeout_s`` is replaced by a levelled one (roll and
    pitch zero, height held); older than ``shutdown_timeout_s`` by the null setpoint, which stops
    the motors. The high-level commander refreshes its own setpoints, so it never times out.

    ``setpoint_latency_s`` delays streamed setpoints and ``notify_setpoint_stop`` on their way
    to the commander (the host's stack and the radio; crazyflie_ros + Crazyradio in the shared
    flights). Default 0: the shared flights cannot tell 0 from 30 ms (worst sim/lag-model ratio
    0.644-0.660) and 60 ms is clearly worse (0.83), so it is below 30 ms there; and high-level
    commands, which answer at once, do not take this path, so a non-zero value reorders them
    against a stream. The flight replay uses 10 ms, a Crazyradio's order of magnitude.
    """

    stabilize_timeout_s: float = 0.5
    shutdown_timeout_s: float = 2.0
    high_level_rate_hz: float = 100.0
    emergency_watchdog_timeout_s: float = 1.0
    setpoint_latency_s: float = 0.0


@dataclass(frozen=True)
class SupervisorParams:
    """Safety checks of the firmware's supervisor, and the simulator's crash rules.

    ``tumble_*`` follow ``SUPERVISOR_TUMBLE_CHECK_*`` (60 degrees for 1 s, upside down for
    0.1 s). A ground impact faster than ``crash_impact_speed_mps`` marks the drone crashed; the
    real firmware cannot see that, but a test or a user wants to know.
    """

    tumble_tilt_deg: float = 60.0
    tumble_tilt_time_s: float = 1.0
    upside_down_time_s: float = 0.1
    crash_impact_speed_mps: float = 2.5
    auto_arm: bool = True


@dataclass(frozen=True)
class BatteryParams:
    """A 250 mAh single-cell LiPo with internal resistance.

    Current is ``idle_current_a + full_power_current_a * mean_motor_duty^2`` (about 2 A at hover,
    the Crazyflie's usual 6-7 minute flight). Open-circuit voltage follows ``ocv_table``.
    """

    capacity_mah: float = 250.0
    initial_charge: float = 1.0
    internal_resistance_ohm: float = 0.15
    idle_current_a: float = 0.12
    full_power_current_a: float = 7.0
    low_voltage_v: float = 3.2
    critical_voltage_v: float = 3.0
    ocv_table: tuple[tuple[float, float], ...] = (
        (0.00, 3.00), (0.05, 3.40), (0.10, 3.60), (0.20, 3.70),
        (0.50, 3.80), (0.80, 3.95), (1.00, 4.20),
    )


@dataclass(frozen=True)
class EstimatorParams:
    """How the simulated onboard estimator sees the drone.

    ``position_source="onboard"`` stands for an onboard absolute positioning system
    (Lighthouse, LPS): the estimate is the true state plus ``position_noise_std_m``.
    ``position_source="extpos"`` uses only the external positions the host sends
    (``extpos``/``extpose``, as with motion capture): the estimate is propagated with the
    true acceleration and pulled towards each measurement; without measurements it drifts
    with ``accel_bias_std_mps2``, like the real Kalman filter with a biased accelerometer.

    The reported Kalman position variance comes from a position/velocity covariance per axis
    driven by acceleration noise ``accel_noise_psd``: without measurements it grows ever faster,
    each measurement of variance ``measurement_std_m**2`` shrinks it, and a reset
    (``kalman.resetEstimation``) sets it back to ``initial_variance_m2``.

    With ``position_source="onboard"`` the position the controller flies on is the true one
    sampled at ``measurement_rate_hz`` and ``measurement_latency_s`` old: the tracking chain
    (camera exposure to estimate). 30 ms is measured on the shared flights' ROS bag (Vicon
    message record time minus header stamp: median 30.1 ms, min 24.5 ms); the replayed flights
    fit equally well with 0-30 ms and worse with 60 ms. An estimate that lags the truth makes
    the drone lead its own estimate, so the latency shortens the apparent setpoint lag.
    """

    position_source: str = "onboard"
    position_noise_std_m: float = 0.0
    measurement_rate_hz: float = 100.0
    measurement_latency_s: float = 0.03
    measurement_std_m: float = 0.01
    accel_noise_psd: float = 0.25
    initial_variance_m2: float = 1.0
    initial_velocity_variance_m2ps2: float = 0.01
    extpos_gain: float = 0.25
    extpos_velocity_gain: float = 2.0
    accel_bias_std_mps2: float = 0.05


@dataclass(frozen=True)
class SwarmConfig:
    """Everything that defines one simulated swarm.

    Attributes
    ----------
    n_drones
        Number of Crazyflies; drone ``i`` answers on UDP ``host:base_port + i``.
    host, base_port
        Where the drones listen. ``base_port=0`` picks a free block of ports.
    initial_positions_m
        ``(n_drones, 3)`` start positions on the floor, or ``None`` for a grid of
        ``grid_spacing_m`` around the origin.
    physics_rate_hz
        Integration rate of the rigid-body model (at least 500 Hz).
    collision_distance_m
        Two drones closer than this (centre to centre) are flagged as colliding.
    disturbance_force_std_n
        Standard deviation of a random force on each drone (gusts, wake), per axis.
    seed
        Seed of every random draw, so runs repeat exactly.
    arming_required
        Per drone, or None for none: the firmware is built with ``CONFIG_MOTORS_REQUIRE_ARMING``
        (the Crazyflie 2.1 Brushless): it boots disarmed, runs no motor until a client's arming
        request (supervisor ``CMD_ARM_SYSTEM``, or the legacy platform command), reports
        "auto armed" clear in ``supervisor.info``, and disarms itself after landing.
    """

    n_drones: int = 4
    host: str = "127.0.0.1"
    base_port: int = CRAZYSIM_BASE_PORT
    initial_positions_m: tuple[tuple[float, float, float], ...] | None = None
    grid_spacing_m: float = 0.6
    physics_rate_hz: float = 500.0
    collision_distance_m: float = 0.10
    disturbance_force_std_n: float = 0.0
    seed: int = 0
    arming_required: tuple[bool, ...] | None = None
    airframe: AirframeParams = field(default_factory=AirframeParams)
    controller: ControllerParams = field(default_factory=ControllerParams)
    commander: CommanderTiming = field(default_factory=CommanderTiming)
    supervisor: SupervisorParams = field(default_factory=SupervisorParams)
    battery: BatteryParams = field(default_factory=BatteryParams)
    estimator: EstimatorParams = field(default_factory=EstimatorParams)

    def __post_init__(self) -> None:
        if self.n_drones < 1:
            raise ValueError(f"n_drones must be at least 1, got {self.n_drones}")
        if self.physics_rate_hz < 500.0:
            raise ValueError(f"physics_rate_hz must be >= 500 Hz to resolve the attitude loop, "
                             f"got {self.physics_rate_hz}")
        for loop, rate_hz in (("position", self.controller.position_rate_hz),
                              ("attitude", self.controller.attitude_rate_hz)):
            ratio = self.physics_rate_hz / rate_hz
            if ratio < 1.0 or abs(ratio - round(ratio)) > 1e-9:
                raise ValueError(f"physics_rate_hz must be a whole multiple of the {loop} loop's "
                                 f"{rate_hz} Hz, got {self.physics_rate_hz}")
        if self.controller.kind not in ("pid", "mellinger"):
            raise ValueError(f"controller.kind must be 'pid' or 'mellinger' (stabilizer.controller 1 or 2), "
                             f"got {self.controller.kind!r}")
        if self.estimator.position_source not in ("onboard", "extpos"):
            raise ValueError("estimator.position_source must be 'onboard' or 'extpos', got "
                             f"{self.estimator.position_source!r}")
        if self.initial_positions_m is not None and len(self.initial_positions_m) != self.n_drones:
            raise ValueError(f"initial_positions_m has {len(self.initial_positions_m)} rows for "
                             f"{self.n_drones} drones")
        if self.arming_required is not None and len(self.arming_required) != self.n_drones:
            raise ValueError(f"arming_required has {len(self.arming_required)} entries for {self.n_drones} drones")
        if not 0 <= self.base_port <= 65535 - self.n_drones:
            raise ValueError(f"base_port {self.base_port} leaves no room for {self.n_drones} ports")

    def start_positions_m(self) -> np.ndarray:
        """Return the ``(n_drones, 3)`` start positions, on the floor unless given otherwise."""
        if self.initial_positions_m is not None:
            return np.array(self.initial_positions_m, dtype=float).reshape(self.n_drones, 3)
        cols = int(np.ceil(np.sqrt(self.n_drones)))
        idx = np.arange(self.n_drones)
        grid = np.stack([idx % cols, idx // cols], axis=1).astype(float) * self.grid_spacing_m
        grid -= grid.mean(axis=0) if self.n_drones > 1 else 0.0
        return np.column_stack([grid, np.zeros(self.n_drones)])
