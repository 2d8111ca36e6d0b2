"""The phase machine's flight-day steps (issue 12): where everything stands before takeoff, the
batteries before and during flight, and the approach plan's legs.

A mixin of :class:`~swarmtouch.runtime.core.machine.PhaseMachine` (it uses the machine's state and
helpers), kept apart so each module has one job. Pure, as the machine: the preflight checks and
the plan come from :mod:`swarmtouch.runtime.approach`, the battery rules from
:class:`swarmtouch.runtime.battery.BatteryWatch`; the shell only hands in the drones' telemetry
(:class:`~swarmtouch.runtime.core.io.DroneTelemetry`, every ``TELEMETRY_EVERY_TICKS`` ticks).
"""

from __future__ import annotations

import math

import numpy as np

from swarmtouch.runtime.approach import ApproachError, plan_approach, preflight_position_problems
from swarmtouch.runtime.battery import BatteryWatch
from swarmtouch.runtime.core.io import GoTo, LandDrone, Phase, TickInputs
from swarmtouch.runtime.outcome import EndedBy

#: The shell reads the batteries and supervisor bits every this many ticks (10 Hz at 80 Hz; the
#: link's telemetry comes at 10 Hz by default, swarm_link.telemetry_period_ms).
TELEMETRY_EVERY_TICKS = 8


class FlightDayMixin:
    """Position and battery checks, the battery watch in flight, the approach legs."""

    def _init_flight_day(self) -> None:
        cfg, n = self.config, len(self.config.drones)
        self.battery = BatteryWatch([d.name for d in cfg.drones], [cfg.drone_type(i) for i in range(n)])
        self.vbat_v = np.full(n, np.nan)
        self.supervisor_bits: list[int | None] = [None] * n
        self.pm_state: list[int | None] = [None] * n
        self._telemetry_seen = False  # the link reports telemetry at all
        self.approach = None  # the ApproachPlan, once planned
        self._approach_leg, self._approach_leg_due_s = 0, 0.0

    # ------------------------------------------------------------------ telemetry

    def _take_telemetry(self, inputs: TickInputs) -> None:
        """The drones' newest battery and supervisor readings; in flight, the battery watch."""
        if inputs.telemetry is None:
            return
        self._telemetry_seen = True
        for sample in inputs.telemetry:
            if 0 <= sample.index < len(self.vbat_v):
                self.vbat_v[sample.index] = sample.vbat_v
                self.supervisor_bits[sample.index] = sample.supervisor_bits
                self.pm_state[sample.index] = sample.pm_state
        flying = self.phase in (Phase.TAKEOFF, Phase.GUIDANCE, Phase.HOLD)
        active = self.active if flying else np.zeros(len(self.active), dtype=bool)
        for action in self.battery.step(self._now, self.vbat_v, self.pm_state, active):
            if action.kind == "warn":
                self._event("battery_warning", drone=self.config.drones[action.index].name,
                            vbat_v=round(action.vbat_v, 3))
                self._say(f"warning: {action.text}")
            else:
                self._land_drone(LandDrone(action.index, action.text, origin="battery"))
            if self.finished:
                return

    # ------------------------------------------------------------------ preflight

    def _check_positions(self) -> bool:
        """Every drone and the hand inside the geofence, every drone where its config says; False
        (and the run refused) when not."""
        cfg, safety = self.config, self.config.controller.safety
        problems = preflight_position_problems(
            [d.name for d in cfg.drones], self.drone_pos, cfg.hand_body,
            self.hand_pose.pos_m if self.hand_pose is not None else None,
            safety.geofence_min_m, safety.geofence_max_m, [d.initial_position_m for d in cfg.drones])
        if problems:
            self._abort("preflight: " + "; ".join(problems))
        return not problems

    def _check_batteries(self) -> bool:
        """No battery below its warning voltage; False (and the run refused) when one is."""
        problems = self.battery.preflight(self.vbat_v)
        self._event("preflight", step="batteries",
                    vbat_v=[None if math.isnan(v) else round(float(v), 3) for v in self.vbat_v])
        if problems:
            self._abort("preflight: " + "; ".join(problems))
            return False
        unread = self.battery.unread(self.vbat_v)
        if unread and self._telemetry_seen:
            self._fault(f"no battery reading from {', '.join(unread)} (telemetry off?): batteries not checked")
        return True

    # ------------------------------------------------------------------ takeoff

    def _plan_approach(self):
        cfg, safety = self.config, self.config.controller.safety
        plan = plan_approach(self.hand_pose.pos_m, cfg.formation.nominal_m, self.drone_pos, safety.geofence_min_m,
                             safety.geofence_max_m, min_separation_m=safety.min_separation_m,
                             approach_s=cfg.flight.approach_s, names=tuple(d.name for d in cfg.drones))
        self._event("approach", goals_m=plan.goals_m.round(3).tolist(), shift_m=plan.shift_m.round(3).tolist(),
                    layered=plan.layered, legs_s=[round(v, 3) for v in plan.legs_s],
                    closest_m=round(plan.closest_m, 3), advice=plan.advice)
        if plan.advice:
            self._say(f"approach: {plan.advice}" + ("; flying in layers" if plan.layered else ""))
        return plan

    def _takeoff_tick(self, in_phase: float) -> None:
        """After the takeoff, the approach plan's legs one after the other (each sent when the one
        before is flown), then guidance once every drone is on its place."""
        flight = self.config.flight
        if self.approach is None:
            if in_phase < flight.takeoff_s:
                return
            try:
                self.approach = self._plan_approach()
            except ApproachError as exc:
                self._fault(f"approach: {exc}: landing")
                self._end(EndedBy.FAULT)
                self._land()
                return
            self._formation_goals = self.approach.goals_m
            self._approach_leg, self._approach_leg_due_s = 0, in_phase
        plan = self.approach
        if self._approach_leg < len(plan.legs_m):
            if in_phase >= self._approach_leg_due_s:
                k = self._approach_leg
                self._order(GoTo(np.array(plan.legs_m[k], float), plan.legs_s[k]))
                self._approach_leg, self._approach_leg_due_s = k + 1, in_phase + plan.legs_s[k]
            if self._approach_leg < len(plan.legs_m):
                return
        error = np.linalg.norm(self.drone_pos - self._formation_goals, axis=1)
        arrived = np.all(error[self.active] <= flight.arrive_tolerance_m)
        if arrived and in_phase >= flight.takeoff_s + plan.duration_s:
            # The controller's goals start where the drones are, and move on from there.
            self.goals = self._formation_goals.copy()
            self.guidance_started_s = self._now
            self._enter(Phase.GUIDANCE)
        elif in_phase > flight.takeoff_s + plan.duration_s + flight.arrive_timeout_s:
            worst = self.config.drones[int(np.nanargmax(error))].name
            self._fault(f"formation not reached after {flight.arrive_timeout_s} s (worst {worst}, "
                        f"{np.nanmax(error):.2f} m off): landing")
            self._end(EndedBy.FAULT)
            self._land()
