"""The runtime's phase machine: no threads, no sockets, no signals, no files, no clock.

::

    PREFLIGHT -> TAKEOFF -> GUIDANCE (<-> HOLD) -> LANDING -> DONE

Each call of :meth:`PhaseMachine.step` takes one tick's :class:`~swarmtouch.runtime.core.io.TickInputs`
(the run clock among them) and returns a :class:`~swarmtouch.runtime.core.io.TickOutput`: the
orders for the links, the setpoints and extpos, the log row, events and progress lines. The
shell (:mod:`swarmtouch.runtime.runner`) carries them out; tests step the machine in simulated
time (``tests/runtime/test_phase_machine.py``).

Faults, as the README's fault table says: a land request lands everything; an emergency stop ends
the loop (the shell has cut the motors); the hand lost (:mod:`~swarmtouch.runtime.core.hand`)
holds the formation until it is back; a drone lost in the motion capture or on its link is landed
and the others hold (during takeoff every drone lands; once every drone is lost the run ends); a
drone landed on command (:class:`~swarmtouch.runtime.core.io.LandDrone`, a critical battery) lands
while the others hold, go on or land (``flight.on_drone_land``); preflight refuses a drone or the
hand outside the geofence, a drone away from its ``initial_position_m`` and a low battery, and the
approach flies the plan of :mod:`swarmtouch.runtime.approach` (:mod:`~swarmtouch.runtime.core.flight_day`); a lost glove is reported and the flight goes on; a
landing that takes longer than ``flight.land_timeout_s`` ends the run. How the run ended
(:mod:`swarmtouch.runtime.outcome`) gives ``completed`` and the exit code.
"""

from __future__ import annotations

import math

import numpy as np

from swarmtouch.controller.formation_controller import ControllerTick, FormationController
from swarmtouch.controller.hand_velocity import HandPose
from swarmtouch.links.glove.patterns import pattern_name
from swarmtouch.runtime.core.faults import FaultsMixin
from swarmtouch.runtime.core.flight_day import FlightDayMixin
from swarmtouch.runtime.core.hand import HandRule
from swarmtouch.runtime.core.io import (CutMotors, EmergencyStop, GoTo, HoldGuidance, Land, LandAll, LandDrone, MocapInput,
                                        Phase, PlayPattern, ResumeGuidance, StartPreflight, StopGlove, TakeOff,
                                        TickInputs, TickOutput)
from swarmtouch.runtime.outcome import EndedBy
from swarmtouch.runtime.record import TickState
from swarmtouch.runtime.timing import MOCAP_SILENCE_S

#: After the link's landing duration, how much longer [s] a drone the motion capture no longer
#: sees is given before it counts as down (the link stops its motors 0.3 s after the duration).
LANDING_MARGIN_S = 0.5

#: Who cut the motors, by the origin of the emergency stop (the fault line names it).
STOPPED_BY = {"terminal": "a second Ctrl-C", "console": "the console", "foxglove": "Foxglove",
              "keys": "the e key pressed twice"}


class PhaseMachine(FaultsMixin, FlightDayMixin):
    """One run's phases and faults.

    Parameters
    ----------
    config : RuntimeConfig
        The run's validated config.
    dry_run : bool
        End after the preflight (nothing takes off).

    Attributes
    ----------
    phase : Phase
    ended_by : EndedBy or None
        What ended the run (the first cause wins; an emergency stop overrides every other).
    faults : list of str
        Every fault line, in order (``summary.json``'s ``faults``).
    finished : bool
        The loop is over (``done``, an emergency stop, or an abort).
    """

    def __init__(self, config, *, dry_run: bool = False) -> None:
        self.config = config
        self.dry_run = dry_run
        self.hand_rule = HandRule.from_config(config)
        n = len(config.drones)
        self.phase = Phase.PREFLIGHT
        self.phase_started_s = 0.0
        self.guidance_started_s = math.inf
        self.drone_pos = np.full((n, 3), np.nan)
        self.drone_quat = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
        self.drone_seen_s = np.full(n, -math.inf)
        self.hand_seen_s = -math.inf
        self.hand_pose: HandPose | None = None
        self.obstacle_pos: dict[str, tuple[float, float, float]] = {}
        self.active = np.ones(n, dtype=bool)  # drones still flying with the formation
        self.link_lost = np.zeros(n, dtype=bool)  # it cannot hear us: nothing to wait for
        self.landing_until_s = np.zeros(n)  # each drone's commanded landing is over by then
        self.landing_pending = np.zeros(n, dtype=bool)  # ordered; the link has not said how long yet
        self.goals: np.ndarray | None = None
        self.controller: FormationController | None = None
        self.last_tick: ControllerTick | None = None
        self.patterns_sent: list[tuple[float, str]] = []
        self.faults: list[str] = []
        self.ended_by: EndedBy | None = None
        self.emergency_origin: str | None = None
        self.aborted = False
        self.drones_lost = 0
        self.drones_landed = 0  # landed on command (LandDrone) before the run's end
        self.land_timed_out = False
        self._stop: LandAll | None = None
        self._hold_origin: str | None = None  # who holds guidance (None: not held by a command)
        self._hand_held = False
        self._preflight_started = False
        self._formation_goals: np.ndarray | None = None
        self._last_arrival_s: float | None = None
        self._obstacles_placed = False
        self._obstacles_warned = False
        self._out = TickOutput()
        self._now = 0.0
        self._init_flight_day()

    # ------------------------------------------------------------------ state others read

    @property
    def finished(self) -> bool:
        return self.phase == Phase.DONE or self.emergency_origin is not None or self.aborted

    @property
    def completed(self) -> bool:
        """Flew the plan and landed every drone on command (see :mod:`swarmtouch.runtime.outcome`)."""
        return (self.ended_by == EndedBy.PLAN and self.phase == Phase.DONE and self.emergency_origin is None
                and self.drones_lost == 0 and self.drones_landed == 0 and not self.land_timed_out)

    def tracked(self, now_s: float) -> np.ndarray:
        """Which drones the motion capture tracks at ``now_s`` (seen within ``loop.drone_lost_s``)."""
        return (now_s - self.drone_seen_s) <= self.config.loop.drone_lost_s

    @property
    def operator_hold(self) -> bool:
        """Held by a command (resumable), not by a fault."""
        return self.phase == Phase.HOLD and self._hold_origin is not None

    def hand_tracked(self, now_s: float) -> bool:
        return not self.hand_rule.lost(now_s - self.hand_seen_s)

    # ------------------------------------------------------------------ calls

    def prepare(self, now_s: float) -> TickOutput:
        """Build the controller and warm up a scratch copy (before the loop: building it and its
        first steps take far longer than a tick, so the first guidance tick stays on time)."""
        out = self._begin(now_s)
        cfg = self.config
        scratch = FormationController(cfg.formation, cfg.controller, obstacles=cfg.obstacles)
        nominal = np.asarray(cfg.formation.nominal_m) + (0.0, 0.0, 1.0)
        for k in range(3):
            scratch.step(k * cfg.loop.period_s, HandPose(np.array([0.0, 0.0, 1.0]), stamp_s=k * cfg.loop.period_s), nominal)
        self.controller = FormationController(cfg.formation, cfg.controller, obstacles=cfg.obstacles)
        if cfg.obstacles:
            out.event("obstacles", obstacles=[
                {"name": o.name, "center_m": o.center_m, "body": o.body, "radius_m": o.radius_m, "height_m": o.height_m}
                for o in cfg.obstacles], margin_m=cfg.controller.obstacles.margin_m)
        return out

    def start(self, now_s: float) -> TickOutput:
        """Enter the preflight (the loop is about to run)."""
        out = self._begin(now_s)
        self._enter(Phase.PREFLIGHT)
        return out

    def step(self, inputs: TickInputs) -> TickOutput:
        """One tick."""
        out = self._begin(inputs.now_s)
        for note in inputs.glove:
            self._glove_note(note)
        for lost in inputs.link_lost:
            if lost.index is not None:
                self.link_lost[lost.index] = True
                if self.active[lost.index]:
                    self._drone_lost(lost.index, f"link lost: {lost.reason}")
            if self.finished:
                return out
        for command in inputs.commands:
            self._command(command)
            if self.finished:
                return out
        self._take_telemetry(inputs)
        if self.finished:
            return out
        out.frame_arrival_s = self._measure(inputs.mocap)
        pattern = self._step_phase(inputs)
        if self.aborted:
            return out
        flying = self.phase in (Phase.GUIDANCE, Phase.HOLD) and self.goals is not None
        if flying:
            rows = np.flatnonzero(self.active)
            out.setpoints = (rows.tolist(), self.goals[rows])
        rows = np.flatnonzero(self.tracked(self._now))
        if rows.size:
            out.extpos = (rows.tolist(), self.drone_pos[rows])
        out.row = TickState(self._now, self.phase.value, self.hand_pose.pos_m if self.hand_pose is not None else None,
                            self.drone_pos, self.goals if flying else None,
                            self.last_tick if self.phase == Phase.GUIDANCE else None, pattern,
                            vbat_v=self.vbat_v.copy(), supervisor_bits=list(self.supervisor_bits))
        return out

    def command(self, now_s: float, command) -> TickOutput:
        """Take one command between ticks (the shell's last commands once the loop has ended)."""
        out = self._begin(now_s)
        self._command(command)
        return out

    def abort(self, now_s: float, error: str, error_type: str = "RunAborted") -> TickOutput:
        """The run cannot go on (an exception in the shell, or the machine's own refusal): record
        it, and land every drone (waiting) if any may be flying."""
        out = self._begin(now_s)
        self._abort(error, error_type)
        return out

    def fault(self, now_s: float, text: str, **fields) -> TickOutput:
        """A fault the shell found that the flight rides through (the glove did not connect)."""
        out = self._begin(now_s)
        self._fault(text, **fields)
        return out

    def landing_started(self, now_s: float, indices, duration_s: float | None) -> None:
        """The link took a landing of ``indices`` (None: all) lasting ``duration_s`` [s]."""
        rows = slice(None) if indices is None else list(indices)
        until = now_s + float(duration_s or 0.0) + LANDING_MARGIN_S
        self.landing_until_s[rows] = np.maximum(self.landing_until_s[rows], until)
        self.landing_pending[rows] = False

    def landing_failed(self, now_s: float, order: Land, error: str) -> TickOutput:
        """The link refused a landing order: the one place such a failure is reported."""
        out = self._begin(now_s)
        self.landing_pending[slice(None) if order.indices is None else list(order.indices)] = False
        if order.indices is None:
            self._fault(f"landing command failed: {error}")
        else:
            names = ", ".join(self.config.drones[i].name for i in order.indices)
            self._say(f"  could not land {names}: {error}", stamp=False)
        return out

    # ------------------------------------------------------------------ helpers

    def _begin(self, now_s: float) -> TickOutput:
        self._now = float(now_s)
        self._out = TickOutput()
        return self._out

    def _say(self, text: str, *, stamp: bool = True) -> None:
        self._out.say.append(f"[{self._now:6.2f} s] {text}" if stamp else text)

    def _event(self, kind: str, **fields) -> None:
        self._out.event(kind, **fields)

    def _order(self, order) -> None:
        if isinstance(order, Land):  # not down before the link says how long the landing takes
            self.landing_pending[slice(None) if order.indices is None else list(order.indices)] = True
        self._out.orders.append(order)

    def _enter(self, phase: Phase) -> None:
        self.phase = phase
        self.phase_started_s = self._now
        self._event("phase", name=phase.value)
        self._say(phase.value)
        self._out.entered.append(phase)

    def _end(self, cause: EndedBy) -> None:
        """Record what ended the run: the first cause wins, an emergency stop overrides all."""
        if self.ended_by is None or cause == EndedBy.EMERGENCY_STOP:
            self.ended_by = cause

    def _fault(self, text: str, **fields) -> None:
        self.faults.append(text)
        self._event("fault", text=text, **fields)
        self._say(f"warning: {text}")

    def _abort(self, error: str, error_type: str = "RunAborted") -> None:
        self._end(EndedBy.REFUSED if self.phase == Phase.PREFLIGHT else EndedBy.FAULT)
        self._fault(f"run stopped: {error}", error=error_type)
        self._say(f"error: {error}", stamp=False)
        if self.phase not in (Phase.PREFLIGHT, Phase.DONE):
            self._order(Land(None, reason=error, wait=True))
        self.aborted = True

    def _land(self) -> None:
        self._enter(Phase.LANDING)
        self.goals = None
        self.last_tick = None
        self._order(Land(None))
        self._order(StopGlove())

    def _plan_over(self) -> None:
        self._event("stop_requested", by="guidance_s")
        self._end(EndedBy.PLAN)
        self._land()

    # ------------------------------------------------------------------ inputs

    def _measure(self, mocap: MocapInput | None) -> float | None:
        """Take the newest frame; returns its arrival if no earlier tick used it."""
        if mocap is None:
            return None
        frame, arrival, cfg = mocap.frame, mocap.arrival_s, self.config
        hand = frame.tracked(cfg.hand_body)
        if hand is not None:
            self.hand_pose = HandPose(np.asarray(hand.pos_m, float), np.asarray(hand.quat_xyzw, float), frame.timestamp_s)
            self.hand_seen_s = arrival
        for body in self.controller.obstacle_field.bodies if self.controller is not None else ():
            pose = frame.tracked(body)
            if pose is not None:
                self.obstacle_pos[body] = pose.pos_m
        for i, body in enumerate(cfg.bodies):
            pose = frame.tracked(body)
            if pose is not None:
                self.drone_pos[i] = pose.pos_m
                self.drone_quat[i] = pose.quat_xyzw
                self.drone_seen_s[i] = arrival
            elif self._now - self.drone_seen_s[i] > cfg.loop.drone_lost_s:
                self.drone_pos[i] = np.nan
        if arrival == self._last_arrival_s:
            return None
        if self._last_arrival_s is not None and arrival - self._last_arrival_s > MOCAP_SILENCE_S:
            self._event("mocap_silence", gap_ms=round((arrival - self._last_arrival_s) * 1e3, 1))
        self._last_arrival_s = arrival
        return arrival

    def _command(self, command) -> None:
        if isinstance(command, EmergencyStop):
            if self.emergency_origin is None:
                self.emergency_origin = command.origin
                self._end(EndedBy.EMERGENCY_STOP)
                by = STOPPED_BY.get(command.origin, command.origin)
                self._fault(f"emergency stop: motors cut by {by}", origin=command.origin)
                self._order(CutMotors())  # the shell has cut them already if it was asked directly
        elif isinstance(command, LandAll):
            if self._stop is None:
                self._stop = command  # acted on by the next tick's phase work
        elif isinstance(command, HoldGuidance):
            self._hold(command)
        elif isinstance(command, ResumeGuidance):
            self._resume(command)
        elif isinstance(command, LandDrone):
            self._land_drone(command)
        else:
            raise TypeError(f"not a runtime command: {command!r}")

    def _hold(self, command: HoldGuidance) -> None:
        if self.phase != Phase.GUIDANCE:
            self._event("command", command="hold", origin=command.origin, ignored=f"in {self.phase.value}")
            return
        self._event("command", command="hold", origin=command.origin)
        self._say(f"hold from {command.origin}: the drones keep their goals")
        self._hold_origin = command.origin
        self._enter(Phase.HOLD)

    def _resume(self, command: ResumeGuidance) -> None:
        if self.phase != Phase.HOLD or self._hold_origin is None:
            why = "a fault holds the drones" if self.phase == Phase.HOLD else f"in {self.phase.value}"
            self._event("command", command="resume", origin=command.origin, ignored=why)
            if self.phase == Phase.HOLD:
                self._say(f"resume from {command.origin} refused: {why} until the plan's end")
            return
        self._event("command", command="resume", origin=command.origin)
        self._say(f"resume from {command.origin}: guidance goes on")
        self._hold_origin = None
        self._enter(Phase.GUIDANCE)

    # ------------------------------------------------------------------ phases

    def _step_phase(self, inputs: TickInputs) -> str:
        """The current phase's work for this tick; returns the pattern sent (by name) or ''."""
        cfg, now = self.config, self._now
        in_phase = now - self.phase_started_s
        if self._stop is not None and self.phase not in (Phase.LANDING, Phase.DONE):
            self._event("stop_requested", by="interrupt", signal=self._stop.signal, origin=self._stop.origin,
                        phase=self.phase.value)
            self._end(EndedBy.INTERRUPT)
            self._land()
            return ""
        if self.phase in (Phase.TAKEOFF, Phase.GUIDANCE, Phase.HOLD):
            for i in np.flatnonzero(self.active & ~self.tracked(now)):
                if self.phase not in (Phase.LANDING, Phase.DONE):
                    self._drone_lost(int(i), f"not tracked for {cfg.loop.drone_lost_s} s")
        if self.phase == Phase.PREFLIGHT:
            self._preflight_tick(in_phase, inputs)
        elif self.phase == Phase.TAKEOFF:
            self._takeoff_tick(in_phase)
        elif self.phase == Phase.GUIDANCE:
            pattern = self._guidance()
            if cfg.loop.guidance_s and now - self.guidance_started_s >= cfg.loop.guidance_s:
                self._plan_over()
            return pattern
        elif self.phase == Phase.HOLD:
            if cfg.loop.guidance_s and now - self.guidance_started_s >= cfg.loop.guidance_s:
                self._plan_over()
        elif self.phase == Phase.LANDING:
            self._landing_tick(in_phase)
        return ""

    def _preflight_tick(self, in_phase: float, inputs: TickInputs) -> None:
        cfg = self.config
        if not self._preflight_started:
            missing = [b for b, seen in zip(cfg.bodies, self.tracked(self._now)) if not seen]
            if not self.hand_tracked(self._now):
                missing.insert(0, cfg.hand_body)
            if missing:
                if in_phase > cfg.loop.mocap_wait_s:
                    self._abort(f"preflight: motion capture does not track {', '.join(missing)} after "
                                f"{cfg.loop.mocap_wait_s} s; check the rigid bodies' names and that they "
                                "are visible, then run again")
                return
            self._event("preflight", step="all bodies tracked")
            if not self._check_positions():  # the geofence and each drone's initial_position_m
                return
            self._preflight_started = True
            self._order(StartPreflight())
            return
        if not inputs.preflight_done:
            return
        if inputs.preflight_error is not None:
            self._abort(f"preflight failed: {inputs.preflight_error}")
            return
        self._event("preflight", step="estimators settled")
        if not self._check_batteries():
            return
        if self.dry_run:
            self._say("dry run: preflight passed; not taking off", stamp=False)
            self._end(EndedBy.PLAN)
            self._enter(Phase.DONE)
        else:
            self._enter(Phase.TAKEOFF)
            self._order(TakeOff(cfg.flight.takeoff_height_m, cfg.flight.takeoff_s))

    def _guidance(self) -> str:
        """One guidance tick: the controller's goals, or the held ones while the hand is lost."""
        now, rule = self._now, self.hand_rule
        age = now - self.hand_seen_s
        hand_lost = rule.lost(age)
        if hand_lost != self._hand_held:
            self._hand_held = hand_lost
            if hand_lost:
                self._fault(f"hand not tracked for {rule.lost_after_s} s: formation holds position")
            else:
                self._event("hand_found")
                self._say("hand tracked again: guidance resumes")
        if hand_lost:
            self.last_tick = None
            return ""
        positions = self.drone_pos
        if not self.active.all():
            # A drone landed on command is no longer the formation's: its last goal stands in.
            positions = np.where(self.active[:, None], positions, np.nan)
        tick = self.controller.step(now, self.hand_pose if rule.fresh(age) else None, positions, self.obstacle_pos)
        self._note_obstacles()
        self.last_tick = tick
        self.goals = tick.goals_m
        return self._send_pattern(tick.pattern) if tick.pattern is not None else ""

    def _note_obstacles(self) -> None:
        field = self.controller.obstacle_field
        if len(field) and not self._obstacles_placed:
            if not field.unknown:
                self._obstacles_placed = True  # where they are once all are known: for the plots
                self._event("obstacle_positions", centers_m=field.centers_m.round(4).tolist())
            elif not self._obstacles_warned:
                self._obstacles_warned = True
                self._fault(f"obstacles not seen by the motion capture yet, not avoided until they are: "
                            f"{', '.join(field.unknown)}; check their rigid-body names")

    def _send_pattern(self, pattern: int) -> str:
        name = pattern_name(pattern)
        self.patterns_sent.append((self._now, name))
        self._event("pattern", pattern=name)
        if self.config.glove is not None:
            self._order(PlayPattern(pattern, self.config.glove.priority))
        return name

    def _landing_tick(self, in_phase: float) -> None:
        flight = self.config.flight
        heights = self.drone_pos[:, 2]
        tracked = self.tracked(self._now)
        # A drone the motion capture no longer sees is down once its commanded landing is over,
        # or at once if its link is dead (its own firmware stops it; no command can reach it).
        unseen_down = ((self._now >= self.landing_until_s) & ~self.landing_pending) | self.link_lost
        landed = np.all(np.where(tracked, heights <= flight.landed_height_m, unseen_down))
        if landed and in_phase > 0.5:
            self._enter(Phase.DONE)
        elif in_phase > flight.land_timeout_s:
            up = [d.name for d, h, t in zip(self.config.drones, heights, tracked) if not t or h > flight.landed_height_m]
            self._fault(f"landing took longer than {flight.land_timeout_s} s ({', '.join(up)} not seen down)")
            self.land_timed_out = True
            self._enter(Phase.DONE)
