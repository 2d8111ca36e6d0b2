"""The runtime shell's flight-day parts (issue 12): the terminal keys and status line, the drones' per-type setup
at connect, and their telemetry handed to the phase machine.

A mixin of :class:`swarmtouch.runtime.runner.Runtime` (the shell), kept apart so the runner stays
one job: the decisions (hold, resume, the battery rules) are the pure core's
(:mod:`swarmtouch.runtime.core`); this only reads the terminal and the link and queues.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from swarmtouch.runtime.core import DroneTelemetry, HoldGuidance, Phase, ResumeGuidance


def swarm_setups(config) -> dict[str, Any]:
    """``setups=`` for the swarm factory when any drone type writes firmware params or arms
    (:class:`swarmtouch.links.crazyflie.setup.DroneSetup`); ``{}`` when none does."""
    from swarmtouch.links.crazyflie.setup import DroneSetup

    setups = [DroneSetup(config.drone_type(i).arming_required, config.drone_type(i).params)
              for i in range(len(config.drones))]
    return {"setups": setups} if any(setups) else {}


def telemetry_input(swarm: Any) -> tuple[DroneTelemetry, ...] | None:
    """The swarm's newest telemetry per drone (None: the link has none)."""
    telemetry = getattr(swarm, "telemetry", None)
    if not callable(telemetry):
        return None
    return tuple(DroneTelemetry(i, float(s.vbat_v), getattr(s, "pm_state", None), s.supervisor_bits)
                 for i, s in telemetry().items())


class FlightDayShell:
    """The keys (:mod:`swarmtouch.runtime.keys`), the status line, and hold / resume from any thread."""

    _key_shell = None

    def _start_keys(self) -> None:
        if self._keys:
            from swarmtouch.runtime.keys import KeyShell

            self._key_shell = KeyShell(self, say=self._say).start()

    def _close_keys(self) -> None:
        """Stop reading keys and give the terminal its modes back."""
        if self._key_shell is not None:
            self._key_shell.close()

    def _keys_hint(self) -> list[str]:
        """The status line's keys hint while the keys are read."""
        if self._key_shell is None or not self._key_shell.active:
            return []
        from swarmtouch.runtime.keys import KEYS_HINT

        return [f"[{KEYS_HINT}]"]

    def _status_line(self) -> None:
        """The terminal's status line (every ``loop.status_period_s``), with the keys while they are read."""
        core = self.core
        tick = core.last_tick
        parts = [f"[{self._now():6.2f} s] {core.phase.value:9s}"]
        if tick is not None:
            speed = float(np.linalg.norm(tick.hand.vel_mps))
            f = tick.formation
            parts.append(f"hand {speed:4.2f} m/s  stretch {f.deviation_pct:+5.1f} %  {f.shape.value}/{f.trend.value}")
        if core.patterns_sent:
            parts.append(f"last pattern {core.patterns_sent[-1][1]}")
        tracked = int(self._tracked().sum())
        parts.append(f"tracked {tracked}/{len(self.config.drones)}")
        self._say("  ".join(parts + self._keys_hint()))

    def request_hold(self, origin: str = "terminal") -> str | None:
        """Hold the formation where it is (callable from any thread); returns a refusal or None.

        The phase machine decides at the next tick (:class:`~swarmtouch.runtime.core.io.HoldGuidance`);
        this answers the caller at once from the phase it sees now.
        """
        phase = self.core.phase
        if phase != Phase.GUIDANCE:
            return f"hold: only during guidance (now {phase.value})"
        self.command(HoldGuidance(origin))
        return None

    def request_resume(self, origin: str = "terminal") -> str | None:
        """Resume guidance after :meth:`request_hold` (callable from any thread); returns a refusal or None."""
        phase = self.core.phase
        if phase != Phase.HOLD:
            return f"resume: nothing is held (now {phase.value})"
        if not self.core.operator_hold:
            return "resume: the formation holds because a drone left it; land (l)"
        self.command(ResumeGuidance(origin))
        return None
