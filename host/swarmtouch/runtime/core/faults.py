"""The phase machine's handling of a drone going out of the flight and of the glove's reports.

A mixin of :class:`~swarmtouch.runtime.core.machine.PhaseMachine` (it uses the machine's state and
helpers), kept apart so each module has one job.
"""

from __future__ import annotations

from swarmtouch.runtime.core.io import GloveNote, Land, LandDrone, Phase
from swarmtouch.runtime.outcome import EndedBy


class FaultsMixin:
    """Drone lost, drone landed on command, glove notes."""

    def _drone_lost(self, i: int, why: str) -> None:
        name = self.config.drones[i].name
        if self.phase == Phase.PREFLIGHT:
            self._abort(f"drone {name} lost before takeoff ({why}); check it and run again")
            return
        self.active[i] = False
        self.drones_lost += 1
        flying = self.phase in (Phase.TAKEOFF, Phase.GUIDANCE, Phase.HOLD)
        if not flying:
            self._fault(f"drone {name} lost ({why}) while {self.phase.value}: landing it", drone=name)
        elif not self.active.any():
            self._fault(f"drone {name} lost ({why}): every drone is lost, the run ends", drone=name)
        elif self.phase == Phase.TAKEOFF:
            self._fault(f"drone {name} lost ({why}) during takeoff: landing every drone", drone=name)
        else:
            self._fault(f"drone {name} lost ({why}): landing it; the others hold", drone=name)
        self._order(Land((i,), reason="drone lost"))
        if flying and (self.phase == Phase.TAKEOFF or not self.active.any()):
            self._end(EndedBy.FAULT)
            self._land()
        elif self.phase == Phase.GUIDANCE:
            self._hold_origin = None  # a fault's hold: no resume
            self._enter(Phase.HOLD)
        elif self.phase == Phase.HOLD:
            self._hold_origin = None

    def _land_drone(self, command: LandDrone) -> None:
        """A drone landed on command: it lands; the others hold, go on or land (``flight.on_drone_land``;
        ``hold``, the default, because the formation's children would follow a drone on its way
        to the floor; a hold the operator cannot resume, as after a lost drone)."""
        i = command.index
        if not 0 <= i < len(self.config.drones):
            self._event("command", command="land_drone", origin=command.origin, index=i,
                        ignored=f"no drone {i} (there are {len(self.config.drones)})")
            return
        name = self.config.drones[i].name
        self._event("command", command="land_drone", origin=command.origin, drone=name, reason=command.reason)
        if self.phase == Phase.PREFLIGHT:
            self._abort(f"drone {name} must land before takeoff ({command.reason}); check it and run again")
            return
        if not self.active[i] or self.phase in (Phase.LANDING, Phase.DONE):
            return  # already landing (or lost)
        self.active[i] = False
        self.drones_landed += 1
        policy = self.config.flight.on_drone_land
        every = self.phase == Phase.TAKEOFF or not self.active.any() or policy == "land_all"
        then = "landing every drone" if every else "the others hold" if policy == "hold" else "the others go on"
        self._fault(f"drone {name} landed ({command.reason}, from {command.origin}): {then}", drone=name,
                    origin=command.origin)
        self._order(Land((i,), reason=command.reason))
        if every:
            self._end(EndedBy.FAULT)
            self._land()
        elif policy == "hold":
            self._hold_origin = None  # a fault's hold: no resume
            if self.phase == Phase.GUIDANCE:
                self._enter(Phase.HOLD)

    def _glove_note(self, note: GloveNote) -> None:
        f = note.fields
        if note.kind == "event":
            from swarmtouch.protocol import EventKind
            from swarmtouch.links.glove.patterns import pattern_name

            self._event("glove_event", event=EventKind(f["kind"]).name, pattern=pattern_name(f["pattern"]),
                        glove_uptime_ms=f["uptime_ms"])
        elif note.kind == "lost":
            self._fault(f"glove link lost ({f['reason']}); flight goes on without feedback")
        elif note.kind == "restored":
            self._event("glove_restored")
            self._say("glove link is back")
        elif note.kind == "restarted":
            patterns = len(self.config.glove.link.custom_patterns)
            self._fault("the glove restarted (brown-out or reset): its calibration came back from EEPROM"
                        + (f", its {patterns} custom pattern(s) are defined again" if patterns else ""))
        elif note.kind == "supply_low":
            threshold_mv = self.config.glove.link.supply_warning_mv
            self._event("glove_supply_low", supply_mv=f["supply_mv"], threshold_mv=threshold_mv)
            self._say(f"glove supply {f['supply_mv']} mV, below {threshold_mv} mV")
        else:
            raise ValueError(f"not a glove note: {note.kind!r}")

