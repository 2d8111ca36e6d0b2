"""Battery of every drone: charge drains with motor power, voltage sags under load."""

from __future__ import annotations

import numpy as np

from swarmtouch_sim.swarm.config import BatteryParams

POWER_BATTERY, POWER_CHARGING, POWER_CHARGED, POWER_LOW, POWER_SHUTDOWN = range(5)


class Batteries:
    """State of charge and terminal voltage (``pm.vbat``) per drone."""

    def __init__(self, n: int, params: BatteryParams) -> None:
        self.p = params
        self.charge = np.full(n, float(params.initial_charge))
        self._ocv_soc = np.array([row[0] for row in params.ocv_table])
        self._ocv_v = np.array([row[1] for row in params.ocv_table])
        self.current_a = np.full(n, params.idle_current_a)
        self.vbat_v = self.open_circuit_v()
        self.low_since_s = np.full(n, np.inf)

    def open_circuit_v(self) -> np.ndarray:
        """Open-circuit voltage from the state of charge."""
        return np.interp(self.charge, self._ocv_soc, self._ocv_v)

    def step(self, dt_s: float, motor_duty: np.ndarray, t_s: float) -> None:
        """Drain by the current the motors draw at ``motor_duty`` (0..1 of full PWM)."""
        self.current_a = self.p.idle_current_a + self.p.full_power_current_a * motor_duty ** 2
        self.charge = np.maximum(self.charge - self.current_a * dt_s / (self.p.capacity_mah * 3.6), 0.0)
        self.vbat_v = self.open_circuit_v() - self.current_a * self.p.internal_resistance_ohm
        low = self.vbat_v < self.p.low_voltage_v
        self.low_since_s = np.where(low, np.minimum(self.low_since_s, t_s), np.inf)

    def level_pct(self) -> np.ndarray:
        """Charge as the firmware's ``pm.batteryLevel`` percentage."""
        return np.round(self.charge * 100.0)

    def power_state_of(self, i: int, t_s: float, low_duration_s: float = 5.0) -> int:
        """:meth:`power_state` of drone ``i`` alone (a log packet reads one drone's, 10 times a
        second per drone: the whole-swarm arrays cost 10x as much at 100 drones)."""
        if self.vbat_v[i] < self.p.critical_voltage_v:
            return POWER_SHUTDOWN
        return POWER_LOW if (t_s - self.low_since_s[i]) >= low_duration_s else POWER_BATTERY

    def power_state(self, t_s: float, low_duration_s: float = 5.0) -> np.ndarray:
        """``pm.state`` per drone: battery, or low power after 5 s under the low voltage."""
        state = np.full(self.charge.shape, POWER_BATTERY)
        state[(t_s - self.low_since_s) >= low_duration_s] = POWER_LOW
        state[self.vbat_v < self.p.critical_voltage_v] = POWER_SHUTDOWN
        return state
