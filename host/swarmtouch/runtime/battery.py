"""Battery checks of every drone: refuse a low one before takeoff, warn once and land it in flight.

A pure core: :class:`BatteryWatch` takes the drones' telemetry (``pm.vbat``, ``pm.state``) and the
run's clock and returns what to do; the runtime does it. Thresholds come from each drone's type
(:class:`swarmtouch.runtime.fleet.DroneType`; Crazyswarm2's ``voltage_warning`` 3.8 V and
``voltage_critical`` 3.7 V by default).

The thresholds are resting voltages (Crazyswarm's battery check is made on the ground). Under
load a LiPo's terminal voltage sags (the simulated 250 mAh cell drops about 0.3 V at hover,
0.5 V at full thrust: 0.15 ohm and 2-3.5 A), so in flight both thresholds are lowered by the
type's ``battery_flight_sag_v`` and count only once the voltage has stayed below them for its
``battery_hold_s``. The firmware's
own verdict counts at once: ``pm.state`` 3 (low power: below ``pm.lowVoltage`` for 5 s) or
4 (shut down) is critical.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

#: ``pm.state`` values (the firmware's ``PMStates``).
PM_BATTERY, PM_CHARGING, PM_CHARGED, PM_LOW_POWER, PM_SHUTDOWN = range(5)


@dataclass(frozen=True)
class BatteryAction:
    """One thing to do about one drone's battery.

    Attributes
    ----------
    kind : str
        ``"warn"`` (say it, once) or ``"land"`` (land this drone now).
    index : int
        The drone's row.
    vbat_v : float
        Its voltage then [V].
    text : str
        What to tell the operator.
    """

    kind: str
    index: int
    vbat_v: float
    text: str


class BatteryWatch:
    """Battery thresholds of every drone, and what has been said and done about them.

    Parameters
    ----------
    names : sequence of str
        Drone names, in row order.
    types : sequence of DroneType
        Each drone's type (thresholds), in row order.
    """

    def __init__(self, names: Sequence[str], types: Sequence) -> None:
        self.names = tuple(names)
        self.warning_v = tuple(t.battery_warning_v for t in types)
        self.critical_v = tuple(t.battery_critical_v for t in types)
        self.hold_s = tuple(t.battery_hold_s for t in types)
        self.sag_v = tuple(t.battery_flight_sag_v for t in types)
        n = len(self.names)
        self.min_v = [math.inf] * n
        self._below_warning_since = [math.inf] * n
        self._below_critical_since = [math.inf] * n
        self._warned = [False] * n
        self._landed = [False] * n

    def preflight(self, vbat_v: Sequence[float]) -> list[str]:
        """Why takeoff must be refused (empty when every battery is fine).

        A drone without a reading (NaN: telemetry off or not yet in) is not judged here.
        """
        low = [f"{name} {v:.2f} V (warning {warn:.2f} V)"
               for name, v, warn in zip(self.names, vbat_v, self.warning_v) if math.isfinite(v) and v < warn]
        if not low:
            return []
        return [f"battery low: {', '.join(low)}; charge or swap the batteries, then run again"]

    def unread(self, vbat_v: Sequence[float]) -> list[str]:
        """Drones without a battery reading."""
        return [name for name, v in zip(self.names, vbat_v) if not math.isfinite(v)]

    def step(self, now_s: float, vbat_v: Sequence[float], pm_state: Sequence[int | None] | None = None,
             active: Sequence[bool] | None = None) -> list[BatteryAction]:
        """One look at the flying drones' batteries at ``now_s`` [s]; returns what to do.

        ``active``: the drones still flying (the others are only recorded).
        """
        actions = []
        for i, v in enumerate(vbat_v):
            if math.isfinite(v):
                self.min_v[i] = min(self.min_v[i], float(v))
            if (active is not None and not active[i]) or self._landed[i]:
                continue
            state = pm_state[i] if pm_state is not None else None
            warning_v, critical_v = self.warning_v[i] - self.sag_v[i], self.critical_v[i] - self.sag_v[i]
            below_w = math.isfinite(v) and v < warning_v
            below_c = math.isfinite(v) and v < critical_v
            self._below_warning_since[i] = min(self._below_warning_since[i], now_s) if below_w else math.inf
            self._below_critical_since[i] = min(self._below_critical_since[i], now_s) if below_c else math.inf
            name = self.names[i]
            if state in (PM_LOW_POWER, PM_SHUTDOWN) or now_s - self._below_critical_since[i] >= self.hold_s[i]:
                self._landed[i] = True
                why = (f"the firmware reports low power (pm.state {state})" if state in (PM_LOW_POWER, PM_SHUTDOWN)
                       else f"{v:.2f} V under load, below critical {critical_v:.2f} V for {self.hold_s[i]:g} s")
                actions.append(BatteryAction("land", i, float(v), f"battery of {name} critical ({why})"))
            elif not self._warned[i] and now_s - self._below_warning_since[i] >= self.hold_s[i]:
                self._warned[i] = True
                actions.append(BatteryAction("warn", i, float(v), f"battery of {name} low: {v:.2f} V under load, "
                                             f"below warning {warning_v:.2f} V; land soon"))
        return actions
