"""The SwarmTouch runtime: motion capture in, formation out, tactile feedback, everything logged.

One loop at the configured rate (80 Hz) runs every phase::

    PREFLIGHT -> TAKEOFF -> GUIDANCE (-> HOLD) -> LANDING -> DONE

Each tick: newest mocap frame -> extpos to every tracked drone -> the phase's work (in
GUIDANCE: hand velocity -> impedance -> goals -> safety, then setpoints to every drone and the
pattern to the glove when the formation state changes) -> the tick's row in the run log.

Faults: Ctrl-C (or SIGTERM) lands everything, a second Ctrl-C cuts the motors; the hand lost for
longer than ``loop.hand_lost_hold_s`` holds the formation where it is until the hand is back; a
drone lost in the motion capture or on its link is landed (if it can still hear us) and the
others hold (during takeoff, every drone lands); once every drone is lost the run ends; a lost
glove is reported and the flight goes on. How the run ended (:mod:`swarmtouch.runtime.outcome`)
gives ``completed`` and the exit code.

Callbacks from the links' threads only queue notes; the loop thread alone touches the log and
the phase, so nothing needs a lock and nothing is lost.
"""

from __future__ import annotations

import collections
import dataclasses
import enum
import gc
import json
import math
import shutil
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from swarmtouch import provenance
from swarmtouch.controller.formation_controller import ControllerTick, FormationController
from swarmtouch.controller.hand_velocity import HandPose
from swarmtouch.links.glove.patterns import pattern_name
from swarmtouch.foxglove.publisher import FoxglovePublisher, resolved_config, scene_for
from swarmtouch.runlog import RunLogWriter, new_run_dir
from swarmtouch.runtime import record
from swarmtouch.runtime.config import RuntimeConfig
from swarmtouch.runtime.outcome import EndedBy, ExitCode, exit_code
from swarmtouch.runtime.summary import summarize
from swarmtouch.runtime.timing import MOCAP_SILENCE_S, TickTimer


#: A hand frame older than this [s] is not passed to the controller (it sees a gap instead).
HAND_FRAME_FRESH_S = 0.12

#: After the link's landing duration, how much longer [s] a drone the motion capture no longer
#: sees is given before it counts as down (the link stops its motors 0.3 s after the duration).
LANDING_MARGIN_S = 0.5

#: How long the run waits for its links to close [s] (a healthy close of the demo's links takes
#: 0.3-1.6 s).
CLOSE_WAIT_S = 4.0
#: Who cut the motors, by the origin of the emergency stop (the fault line names it).
STOPPED_BY = {"terminal": "a second Ctrl-C", "console": "the console", "foxglove": "Foxglove"}


class Phase(str, enum.Enum):
    """Where a run is."""

    PREFLIGHT = "preflight"
    TAKEOFF = "takeoff"
    GUIDANCE = "guidance"
    HOLD = "hold"
    LANDING = "landing"
    DONE = "done"


class RunAborted(RuntimeError):
    """The run could not start or had to stop; the message says why and what to do."""


@dataclass
class RunResult:
    """What a finished run left behind.

    Attributes
    ----------
    run_dir : Path
    summary : dict
        As written to ``summary.json``.
    ok : bool
        ``completed``: flew the plan and landed every drone on command.
    ended_by : EndedBy or None
    exit_code : ExitCode
        What ``swarmtouch run`` and ``demo`` exit with.
    """

    run_dir: Path
    summary: dict[str, Any]
    ok: bool
    ended_by: EndedBy | None = None
    exit_code: ExitCode = ExitCode.FAULT


@dataclass
class _Note:
    """Something a link thread told the loop."""

    kind: str
    fields: dict[str, Any] = field(default_factory=dict)


def _glove_counters(glove: Any) -> dict:
    """The glove link's counters as plain JSON (empty if the link cannot give them)."""
    try:
        counters = glove.counters()
        fields = {f.name: getattr(counters, f.name) for f in dataclasses.fields(counters)}
        return json.loads(json.dumps({k: dict(v) if hasattr(v, "items") else v for k, v in fields.items()}, default=str))
    except Exception as exc:  # a broken link still closes; the event says why it is empty
        return {"error": str(exc)}


def _glove_link(*args, **kwargs):
    from swarmtouch.links.glove.link import GloveLink

    return GloveLink(*args, **kwargs)


def _default_factories() -> dict[str, Callable]:
    from swarmtouch.links.crazyflie import open_swarm_link
    from swarmtouch.mocap import create_source

    return {"mocap": create_source, "swarm": open_swarm_link, "glove": _glove_link}


class Runtime:
    """One run of the system.

    Parameters
    ----------
    config : RuntimeConfig
        A validated config (:func:`swarmtouch.runtime.config.load_runtime_config`).
    dry_run : bool
        Do everything but take off: connect, check every body and the glove, run the preflight.
    console : callable, optional
        Where progress lines go (``print`` by default; ``None`` is quiet).
    on_phase : callable, optional
        ``on_phase(phase)`` when a phase starts (the demo starts its hand then).
    run_root : Path, optional
        Directory for the run directory (``config.log_dir`` by default).
    factories : dict, optional
        ``{"mocap": ..., "swarm": ..., "glove": ...}`` constructors, for tests.
    foxglove : (host, port), optional
        Serve the run live to Foxglove there (:mod:`swarmtouch.foxglove`).
    publishers : sequence, optional
        Objects whose ``publish(runtime, t_s)`` the loop calls once per tick, after the tick's
        log row (and once more with ``force=True`` when the loop ends); each must return at
        once (the console's drops to <= 20 Hz and never waits).
    """

    def __init__(self, config: RuntimeConfig, *, dry_run: bool = False, console: Callable[[str], None] | None = print,
                 on_phase: Callable[[Phase], None] | None = None, run_root: Path | None = None,
                 factories: dict[str, Callable] | None = None, foxglove: tuple[str, int] | None = None,
                 publishers: tuple = ()) -> None:
        self.config = config
        self.foxglove = FoxglovePublisher(len(config.drones), live=foxglove)
        self.dry_run = dry_run
        self._console = console
        self._on_phase = on_phase
        self._run_root = Path(run_root) if run_root is not None else config.log_dir
        self._factories = {**_default_factories(), **(factories or {})}
        self._notes: collections.deque[_Note] = collections.deque()
        self._interrupts = 0
        self._interrupt_signal = "request_stop"
        self._stop_origin = "terminal"  # who asked to land (terminal keys, console, api)
        self._emergency_origin = "terminal"
        self._publishers = tuple(publishers)
        self._phase = Phase.PREFLIGHT
        self._phase_started_s = 0.0
        self._t0 = 0.0
        n = len(config.drones)
        self._drone_pos = np.full((n, 3), np.nan)
        self._obstacle_pos: dict[str, tuple[float, float, float]] = {}
        self._obstacles_placed = False
        self._obstacles_warned = False
        self._drone_quat = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
        self._drone_seen_s = np.full(n, -math.inf)
        self._hand_seen_s = -math.inf
        self._hand_pose: HandPose | None = None
        self._active = np.ones(n, dtype=bool)  # drones still flying with the formation
        self._goals: np.ndarray | None = None
        self._controller: FormationController | None = None
        self._last_tick: ControllerTick | None = None
        self._hand_held = False
        self._preflight_thread: threading.Thread | None = None
        self._preflight_error: BaseException | None = None
        self._formation_goals: np.ndarray | None = None
        self._guidance_started_s = math.inf
        self._last_received = None
        self._last_arrival_s: float | None = None
        self._emergency = False
        self._ended_by: EndedBy | None = None
        self._drones_lost = 0
        self._land_timed_out = False
        self._landing_until_s = np.zeros(n)  # each drone's commanded landing is over by then (run clock)
        self._link_lost = np.zeros(n, dtype=bool)  # it cannot hear us: nothing to wait for
        self._faults: list[str] = []
        self._patterns_sent: list[tuple[float, str]] = []
        self.mocap = self.swarm = self.glove = None
        self.log: RunLogWriter | None = None

    # ------------------------------------------------------------------ helpers

    def _say(self, text: str) -> None:
        if self._console is not None:
            self._console(text)

    def _now(self) -> float:
        return time.monotonic() - self._t0

    def _event(self, kind: str, **fields: Any) -> None:
        if self.log is not None:
            self.log.event(self._now(), kind, **fields)

    def _enter(self, phase: Phase) -> None:
        self._phase = phase
        self._phase_started_s = self._now()
        self._event("phase", name=phase.value)
        self._say(f"[{self._now():6.2f} s] {phase.value}")
        if self._on_phase is not None:
            self._on_phase(phase)

    def _end(self, cause: EndedBy) -> None:
        """Record what ended the run: the first cause wins, an emergency stop overrides all."""
        if self._ended_by is None or cause == EndedBy.EMERGENCY_STOP:
            self._ended_by = cause

    def _fault(self, text: str, **fields: Any) -> None:
        self._faults.append(text)
        self._event("fault", text=text, **fields)
        self._say(f"[{self._now():6.2f} s] warning: {text}")

    # ------------------------------------------------------------------ link callbacks (other threads)

    def _on_drone_link_lost(self, event: Any) -> None:
        self._notes.append(_Note("drone_link_lost", {"index": getattr(event, "index", None), "reason": str(event)}))

    def _on_glove_event(self, event: Any) -> None:
        self._notes.append(_Note("glove_event", {"event": event}))

    def _on_glove_lost(self, reason: str) -> None:
        self._notes.append(_Note("glove_lost", {"reason": reason}))

    def _on_glove_restored(self, identity: Any) -> None:
        self._notes.append(_Note("glove_restored", {}))

    def _on_glove_restarted(self, identity: Any) -> None:
        self._notes.append(_Note("glove_restarted", {}))

    def _on_glove_supply_low(self, supply_mv: int) -> None:
        self._notes.append(_Note("glove_supply_low", {"supply_mv": supply_mv}))

    def _handle_notes(self) -> None:
        while self._notes:
            note = self._notes.popleft()
            if note.kind == "glove_event":
                from swarmtouch.protocol import EventKind

                e = note.fields["event"]
                self._event("glove_event", event=EventKind(e.kind).name, pattern=pattern_name(e.pattern),
                            glove_uptime_ms=e.uptime_ms)
            elif note.kind == "glove_lost":
                self._fault(f"glove link lost ({note.fields['reason']}); flight goes on without feedback")
            elif note.kind == "glove_restored":
                self._event("glove_restored")
                self._say(f"[{self._now():6.2f} s] glove link is back")
            elif note.kind == "glove_restarted":
                patterns = len(self.config.glove.link.custom_patterns)
                self._fault(f"the glove restarted (brown-out or reset): its calibration came back from EEPROM"
                            + (f", its {patterns} custom pattern(s) are defined again" if patterns else ""))
            elif note.kind == "glove_supply_low":
                threshold_mv = self.config.glove.link.supply_warning_mv
                self._event("glove_supply_low", supply_mv=note.fields["supply_mv"], threshold_mv=threshold_mv)
                self._say(f"[{self._now():6.2f} s] glove supply {note.fields['supply_mv']} mV, below {threshold_mv} mV")
            elif note.kind == "drone_link_lost":
                i = note.fields["index"]
                if i is not None:
                    self._link_lost[i] = True
                if i is not None and self._active[i]:
                    self._drone_lost(i, f"link lost: {note.fields['reason']}")

    # ------------------------------------------------------------------ opening and closing

    def _open(self) -> None:
        cfg = self.config
        self._say(f"SwarmTouch run '{cfg.name}': {len(cfg.drones)} drones in formation '{cfg.formation.name}'")
        self.mocap = self._factories["mocap"](cfg.mocap).start()
        self._say(f"  motion capture: {self.mocap.describe()}")
        self.swarm = self._factories["swarm"](cfg.uris, cfg.swarm_link, on_link_lost=self._on_drone_link_lost)
        report = self.swarm.connect()
        self._say(f"  drones: {report.summary()}")
        provenance.add_to_json(self.log.path / "versions.json", {"drones": provenance.swarm_firmware(self.swarm)})
        if cfg.glove is not None:
            self.glove = self._factories["glove"](cfg.glove.link, on_event=self._on_glove_event,
                                                  on_link_lost=self._on_glove_lost, on_link_restored=self._on_glove_restored,
                                                  on_restarted=self._on_glove_restarted,
                                                  on_supply_low=self._on_glove_supply_low)
            try:
                identity = self.glove.connect()
                self._say(f"  glove: schema 0x{identity.schema_hash:08X}, firmware "
                          f"{identity.fw_major}.{identity.fw_minor}.{identity.fw_patch}")
                provenance.add_to_json(self.log.path / "versions.json", {"glove": provenance.glove_identity(identity)})
            except Exception as exc:
                if cfg.glove.required:
                    raise
                self._fault(f"glove not connected ({exc}); flying without feedback (glove.required = false)")

    def _prepare_controller(self) -> None:
        """Build the controller before the loop runs, and warm up a scratch copy.

        Building it (discretisation, neighbour index) and its first steps (lazy imports, caches)
        take far longer than a tick; doing that here keeps the first guidance tick on time.
        """
        cfg = self.config
        scratch = FormationController(cfg.formation, cfg.controller, obstacles=cfg.obstacles)
        nominal = np.asarray(cfg.formation.nominal_m) + (0.0, 0.0, 1.0)
        for k in range(3):
            scratch.step(k * cfg.loop.period_s, HandPose(np.array([0.0, 0.0, 1.0]), stamp_s=k * cfg.loop.period_s), nominal)
        self._controller = FormationController(cfg.formation, cfg.controller, obstacles=cfg.obstacles)
        if cfg.obstacles:
            self._event("obstacles", obstacles=[
                {"name": o.name, "center_m": o.center_m, "body": o.body, "radius_m": o.radius_m, "height_m": o.height_m}
                for o in cfg.obstacles], margin_m=cfg.controller.obstacles.margin_m)

    def _close(self) -> None:
        """Close every part at once, waiting at most :data:`CLOSE_WAIT_S` for all.

        By now every drone is down (or the link's own close lands it first); what is left is
        tearing links down, which for dead links took up to 11 s (cflib joins its threads, each
        sender waits for its queue): a part still closing then finishes in the background.
        """
        if self.glove is not None:  # what the glove link rode through (retries, noise, restarts)
            self._event("glove_link", **_glove_counters(self.glove))
        closing = []
        for name in ("glove", "swarm", "mocap"):
            part = getattr(self, name)
            if part is not None:
                thread = threading.Thread(target=self._close_part, args=(name, part), name=f"close-{name}", daemon=True)
                thread.start()
                closing.append((name, thread))
        deadline = time.monotonic() + CLOSE_WAIT_S
        for name, thread in closing:
            thread.join(max(0.0, deadline - time.monotonic()))
            if thread.is_alive():
                self._event("close_slow", part=name, waited_s=CLOSE_WAIT_S)
                self._say(f"  closing {name} takes longer than {CLOSE_WAIT_S} s: left to finish in the background")

    def _close_part(self, name: str, part: Any) -> None:
        try:
            part.close()
        except Exception as exc:  # closing must reach every part
            self._say(f"  closing {name}: {exc}")

    # ------------------------------------------------------------------ per tick

    def _measure(self) -> float | None:
        """Read the newest frame; returns its arrival time on the run's clock (None before any)."""
        received = self.mocap.latest()
        if received is None:
            return None
        frame = received.frame
        now = self._now()
        arrival = received.arrival_s - self._t0
        hand = frame.tracked(self.config.hand_body)
        if hand is not None:
            self._hand_pose = HandPose(np.asarray(hand.pos_m, float), np.asarray(hand.quat_xyzw, float), frame.timestamp_s)
            self._hand_seen_s = arrival
        for body in self._controller.obstacle_field.bodies if self._controller is not None else ():
            pose = frame.tracked(body)
            if pose is not None:
                self._obstacle_pos[body] = pose.pos_m
        for i, body in enumerate(self.config.bodies):
            pose = frame.tracked(body)
            if pose is not None:
                self._drone_pos[i] = pose.pos_m
                self._drone_quat[i] = pose.quat_xyzw
                self._drone_seen_s[i] = arrival
            elif now - self._drone_seen_s[i] > self.config.loop.drone_lost_s:
                self._drone_pos[i] = np.nan
        return arrival

    def _tracked(self) -> np.ndarray:
        return (self._now() - self._drone_seen_s) <= self.config.loop.drone_lost_s

    def _send_extpos(self) -> None:
        rows = np.flatnonzero(self._tracked())
        if rows.size:
            self.swarm.send_extpos(self._drone_pos[rows], indices=rows.tolist())

    def _drone_lost(self, i: int, why: str) -> None:
        name = self.config.drones[i].name
        if self._phase == Phase.PREFLIGHT:
            raise RunAborted(f"drone {name} lost before takeoff ({why}); check it and run again")
        self._active[i] = False
        self._drones_lost += 1
        flying = self._phase in (Phase.TAKEOFF, Phase.GUIDANCE, Phase.HOLD)
        if not flying:
            self._fault(f"drone {name} lost ({why}) while {self._phase.value}: landing it", drone=name)
        elif not self._active.any():
            self._fault(f"drone {name} lost ({why}): every drone is lost, the run ends", drone=name)
        elif self._phase == Phase.TAKEOFF:
            self._fault(f"drone {name} lost ({why}) during takeoff: landing every drone", drone=name)
        else:
            self._fault(f"drone {name} lost ({why}): landing it; the others hold", drone=name)
        try:
            self._landed_by(self.swarm.land(indices=[i], wait=False), [i])
        except Exception as exc:
            self._say(f"  could not land {name}: {exc}")
        if flying and (self._phase == Phase.TAKEOFF or not self._active.any()):
            self._end(EndedBy.FAULT)
            self._land()
        elif self._phase == Phase.GUIDANCE:
            self._enter(Phase.HOLD)

    def _landed_by(self, duration_s: float, indices: list[int] | None = None) -> None:
        """Note a landing of ``indices`` (all drones by default) just commanded, lasting ``duration_s`` [s]."""
        rows = slice(None) if indices is None else indices
        until = self._now() + float(duration_s or 0.0) + LANDING_MARGIN_S
        self._landing_until_s[rows] = np.maximum(self._landing_until_s[rows], until)

    def _send_pattern(self, pattern: int) -> str:
        name = pattern_name(pattern)
        self._patterns_sent.append((self._now(), name))
        self._event("pattern", pattern=name)
        if self.glove is not None:
            self.glove.play(pattern, repeat=1, priority=self.config.glove.priority)
        return name

    def _guidance(self) -> str:
        """One guidance tick: the controller's goals, or the held ones while the hand is lost."""
        now = self._now()
        hand_lost = now - self._hand_seen_s > self.config.loop.hand_lost_hold_s
        if hand_lost != self._hand_held:
            self._hand_held = hand_lost
            if hand_lost:
                self._fault(f"hand not tracked for {self.config.loop.hand_lost_hold_s} s: formation holds position")
            else:
                self._event("hand_found")
                self._say(f"[{now:6.2f} s] hand tracked again: guidance resumes")
        if hand_lost:
            self._last_tick = None
            return ""
        # Only a fresh frame is the hand's pose now; an older one would look like a hand at rest.
        fresh = now - self._hand_seen_s <= HAND_FRAME_FRESH_S
        tick = self._controller.step(now, self._hand_pose if fresh else None, self._drone_pos, self._obstacle_pos)
        field = self._controller.obstacle_field
        if len(field) and not self._obstacles_placed:
            if not field.unknown:
                self._obstacles_placed = True  # where they are once all are known: for the plots
                self._event("obstacle_positions", centers_m=field.centers_m.round(4).tolist())
            elif not self._obstacles_warned:
                self._obstacles_warned = True
                self._fault(f"obstacles not seen by the motion capture yet, not avoided until they are: "
                            f"{', '.join(field.unknown)}; check their rigid-body names")
        self._last_tick = tick
        self._goals = tick.goals_m
        return self._send_pattern(tick.pattern) if tick.pattern is not None else ""

    def _step_phase(self) -> str:
        """The current phase's work for this tick; returns the pattern sent (by name) or ''."""
        cfg, now = self.config, self._now()
        in_phase = now - self._phase_started_s
        if self._interrupts and self._phase not in (Phase.LANDING, Phase.DONE):
            self._event("stop_requested", by="interrupt", signal=self._interrupt_signal, origin=self._stop_origin,
                        phase=self._phase.value)
            self._end(EndedBy.INTERRUPT)
            self._land()
            return ""
        if self._phase in (Phase.TAKEOFF, Phase.GUIDANCE, Phase.HOLD):
            for i in np.flatnonzero(self._active & ~self._tracked()):
                if self._phase not in (Phase.LANDING, Phase.DONE):
                    self._drone_lost(int(i), f"not tracked for {cfg.loop.drone_lost_s} s")
        if self._phase == Phase.PREFLIGHT:
            self._preflight_tick(in_phase)
        elif self._phase == Phase.TAKEOFF:
            self._takeoff_tick(in_phase)
        elif self._phase == Phase.GUIDANCE:
            pattern = self._guidance()
            if cfg.loop.guidance_s and in_phase >= cfg.loop.guidance_s:
                self._event("stop_requested", by="guidance_s")
                self._end(EndedBy.PLAN)
                self._land()
            return pattern
        elif self._phase == Phase.HOLD:
            if cfg.loop.guidance_s and now - self._guidance_started_s >= cfg.loop.guidance_s:
                self._event("stop_requested", by="guidance_s")
                self._end(EndedBy.PLAN)
                self._land()
        elif self._phase == Phase.LANDING:
            self._landing_tick(in_phase)
        return ""

    def _preflight_tick(self, in_phase: float) -> None:
        cfg = self.config
        if self._preflight_thread is None:
            missing = [b for b, seen in zip(cfg.bodies, self._tracked()) if not seen]
            if self._now() - self._hand_seen_s > cfg.loop.drone_lost_s:
                missing.insert(0, cfg.hand_body)
            if missing:
                if in_phase > cfg.loop.mocap_wait_s:
                    raise RunAborted(f"preflight: motion capture does not track {', '.join(missing)} after "
                                        f"{cfg.loop.mocap_wait_s} s; check the rigid bodies' names and that they "
                                        "are visible, then run again")
                return
            self._event("preflight", step="all bodies tracked")
            self._preflight_thread = threading.Thread(target=self._run_preflight, name="preflight", daemon=True)
            self._preflight_thread.start()
            return
        if self._preflight_thread.is_alive():
            return
        if self._preflight_error is not None:
            raise RunAborted(f"preflight failed: {self._preflight_error}")
        self._event("preflight", step="estimators settled")
        if self.dry_run:
            self._say("dry run: preflight passed; not taking off")
            self._end(EndedBy.PLAN)
            self._enter(Phase.DONE)
        else:
            self._enter(Phase.TAKEOFF)
            self.swarm.takeoff(self.config.flight.takeoff_height_m, self.config.flight.takeoff_s, wait=False)

    def _run_preflight(self) -> None:
        try:
            self.swarm.preflight()
        except BaseException as exc:  # reported by the loop thread
            self._preflight_error = exc

    def _formation_places(self) -> np.ndarray:
        """Where the formation wants the drones, from the hand's position, inside the geofence."""
        safety = self.config.controller.safety
        places = np.asarray(self._hand_pose.pos_m, float) + self.config.formation.nominal_m
        return np.clip(places, safety.geofence_min_m, safety.geofence_max_m)

    def _takeoff_tick(self, in_phase: float) -> None:
        flight = self.config.flight
        if self._formation_goals is None:
            if in_phase >= flight.takeoff_s:
                self._formation_goals = self._formation_places()
                self.swarm.go_to(self._formation_goals, flight.approach_s, wait=False)
                self._event("approach", goals_m=self._formation_goals.round(3).tolist())
            return
        error = np.linalg.norm(self._drone_pos - self._formation_goals, axis=1)
        arrived = np.all(error[self._active] <= flight.arrive_tolerance_m)
        if arrived and in_phase >= flight.takeoff_s + flight.approach_s:
            # The controller's goals start where the drones are, and move on from there.
            self._goals = self._formation_goals.copy()
            self._guidance_started_s = self._now()
            self._enter(Phase.GUIDANCE)
        elif in_phase > flight.takeoff_s + flight.approach_s + flight.arrive_timeout_s:
            worst = self.config.drones[int(np.nanargmax(error))].name
            self._fault(f"formation not reached after {flight.arrive_timeout_s} s (worst {worst}, "
                        f"{np.nanmax(error):.2f} m off): landing")
            self._end(EndedBy.FAULT)
            self._land()

    def _land(self) -> None:
        self._enter(Phase.LANDING)
        self._goals = None
        self._last_tick = None
        try:
            self._landed_by(self.swarm.land_all(wait=False, reason="run ended"))
        except Exception as exc:
            self._fault(f"landing command failed: {exc}")
        if self.glove is not None:
            self.glove.stop()

    def _landing_tick(self, in_phase: float) -> None:
        flight = self.config.flight
        heights = self._drone_pos[:, 2]
        tracked = self._tracked()
        # A drone the motion capture no longer sees is down once its commanded landing is over,
        # or at once if its link is dead (its own firmware stops it; no command can reach it).
        unseen_down = (self._now() >= self._landing_until_s) | self._link_lost
        landed = np.all(np.where(tracked, heights <= flight.landed_height_m, unseen_down))
        if landed and in_phase > 0.5:
            self._enter(Phase.DONE)
        elif in_phase > flight.land_timeout_s:
            up = [d.name for d, h, t in zip(self.config.drones, heights, tracked) if not t or h > flight.landed_height_m]
            self._fault(f"landing took longer than {flight.land_timeout_s} s ({', '.join(up)} not seen down)")
            self._land_timed_out = True
            self._enter(Phase.DONE)

    # ------------------------------------------------------------------ signals

    def _interrupt(self, signum, frame) -> None:
        self._interrupts += 1
        self._interrupt_signal = signal.Signals(signum).name
        if self._interrupts == 1:
            self._say("\nCtrl-C: landing every drone (press Ctrl-C again to cut the motors)")
        elif self.swarm is not None:
            self._say("\nCtrl-C again: emergency stop, motors cut")
            self.emergency_stop()

    def _remote_command(self, command: str, origin: str) -> str:
        """``land_all`` or ``emergency_stop`` from a remote panel, logged with its origin."""
        self._event("command", command=command, origin=origin)
        self._say(f"[{self._now():6.2f} s] {command} from {origin}")
        if self.swarm is None:
            self.request_stop(origin)  # the run ends before taking off
            return "no drone connected yet: the run stops before take-off"
        if command == "emergency_stop":
            self.emergency_stop(origin)
            return "emergency stop: motors cut"
        self.request_stop(origin)
        return "landing every drone"

    def request_stop(self, origin: str = "terminal") -> None:
        """Land and end the run, as the first Ctrl-C does (callable from any thread).

        ``origin`` (``terminal``, ``console``, ``foxglove``...) goes into the ``stop_requested`` event.
        """
        if not self._interrupts:
            self._stop_origin = origin
        self._interrupts = max(self._interrupts, 1)

    def emergency_stop(self, origin: str = "terminal") -> bool:
        """Cut every drone's motors now, as the second Ctrl-C does (callable from any thread).

        Returns False when there is no swarm to stop yet; the loop then ends, and the run records
        a fault naming ``origin``.
        """
        if self.swarm is None:
            return False
        if not self._emergency:
            self._emergency_origin = origin
        self._emergency = True
        self._end(EndedBy.EMERGENCY_STOP)
        self.swarm.emergency_stop()
        return True

    # ------------------------------------------------------------------ the loop

    def run(self) -> RunResult:
        """Run every phase; always lands and closes what it opened, and writes the run directory."""
        cfg = self.config
        self._t0 = time.monotonic()
        run_dir = new_run_dir(self._run_root, cfg.name)
        try:
            columns = record.columns(cfg.formation)
            self.log = RunLogWriter(run_dir, columns, cfg.text, scene=scene_for(cfg, columns),
                                    resolved_config=resolved_config(cfg))
            live = self.foxglove.start(self.log, on_land=lambda: self._remote_command("land_all", "foxglove"),
                                       on_emergency_stop=lambda: self._remote_command("emergency_stop", "foxglove"))
            if live:
                self._say(live)
        except BaseException:
            if self.log is not None:
                self.log.close()
            self.foxglove.close()
            shutil.rmtree(run_dir, ignore_errors=True)  # a run directory without a log helps nobody
            raise
        # Run times are seconds since this instant of CLOCK_MONOTONIC (shared by every process
        # on the machine, so the simulators' records line up with the run's).
        self._event("start", monotonic_s=self._t0)
        timer = TickTimer(cfg.loop.period_s)
        previous = {}
        in_main = threading.current_thread() is threading.main_thread()
        if in_main:
            for sig in (signal.SIGINT, signal.SIGTERM):
                previous[sig] = signal.signal(sig, self._interrupt)
        switch_interval = sys.getswitchinterval()
        try:
            self._open()
            self._prepare_controller()
            # The loop shares the GIL with cflib's, natnet's and the glove link's threads: a 1 ms
            # switch interval (Python's default is 5 ms) bounds how long a frame's wake-up waits.
            # Objects made while connecting (TOCs, parameter tables) are frozen out of the cyclic
            # collector, so its full collections stay short during flight.
            sys.setswitchinterval(0.001)
            gc.freeze()
            self._enter(Phase.PREFLIGHT)
            self._loop(timer)
            if self._emergency:
                by = STOPPED_BY.get(self._emergency_origin, self._emergency_origin)
                self._fault(f"emergency stop: motors cut by {by}", origin=self._emergency_origin)
        except Exception as exc:
            self._end(EndedBy.REFUSED if self._phase == Phase.PREFLIGHT else EndedBy.FAULT)
            self._fault(f"run stopped: {exc}", error=type(exc).__name__)
            self._say(f"error: {exc}")
            if self.swarm is not None and self._phase not in (Phase.PREFLIGHT, Phase.DONE):
                try:
                    self.swarm.land_all(wait=True, reason=str(exc))
                except Exception:
                    pass
        finally:
            try:
                for publisher in self._publishers:  # the run's last state, e.g. the drones down
                    publisher.publish(self, self._now(), force=True)
                sys.setswitchinterval(switch_interval)
                gc.unfreeze()
                self._close()
            finally:  # whatever failed above, the caller gets its own handlers back
                for sig, handler in previous.items():
                    signal.signal(sig, handler)
            completed = self._completed()
            code = exit_code(self._ended_by, completed)
            self._event("end", ended_by=self._ended_by.value if self._ended_by else None, completed=completed,
                        exit_code=int(code))
            self.log.flush()
            self.foxglove.close()
            summary = summarize(run_dir, self.config, timer.summary(), self._faults, completed=completed,
                                ended_by=self._ended_by.value if self._ended_by else None, exit_code=int(code))
            self.log.close(summary)
        return RunResult(run_dir, summary, completed, self._ended_by, code)

    def _completed(self) -> bool:
        """Flew the plan and landed every drone on command (see :mod:`swarmtouch.runtime.outcome`)."""
        return (self._ended_by == EndedBy.PLAN and self._phase == Phase.DONE and not self._emergency
                and self._drones_lost == 0 and not self._land_timed_out)

    def _wait_for_tick(self, last_start: float, next_tick: float) -> float:
        """Block until this tick should start; returns the next fixed-rate deadline."""
        period = self.config.loop.period_s
        if self.config.loop.sync_to_mocap:
            deadline = last_start + 1.5 * period
            while True:
                received = self.mocap.wait_for_frame(max(0.0, deadline - time.monotonic()), after=self._last_received)
                if received is None:
                    break  # no frame in time: tick anyway, so setpoints keep flowing
                self._last_received = received
                if time.monotonic() - last_start >= 0.75 * period:
                    break  # frames faster than the loop rate are thinned
            return time.monotonic() + period
        delay = next_tick - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        elif delay < -period:  # far behind (a stall): start a new schedule rather than rush
            next_tick = time.monotonic()
        return next_tick + period

    def _loop(self, timer: TickTimer) -> None:
        cfg = self.config
        next_tick = time.monotonic()
        last_start = -math.inf
        next_status = 0.0
        while self._phase != Phase.DONE and not self._emergency:
            next_tick = self._wait_for_tick(last_start, next_tick)
            start = last_start = time.monotonic()
            self._handle_notes()
            arrival = self._measure()
            fresh = arrival is not None and arrival != self._last_arrival_s
            if fresh:
                timer.frame(arrival)
                if self._last_arrival_s is not None and arrival - self._last_arrival_s > MOCAP_SILENCE_S:
                    self._event("mocap_silence", gap_ms=round((arrival - self._last_arrival_s) * 1e3, 1))
                self._last_arrival_s = arrival
            pattern = self._step_phase()
            flying = self._phase in (Phase.GUIDANCE, Phase.HOLD) and self._goals is not None
            if flying:
                rows = np.flatnonzero(self._active)
                self.swarm.send_setpoints(self._goals[rows], indices=rows.tolist())
            sent = time.monotonic()
            # After the setpoints: the estimators can take the measurement a millisecond later.
            self._send_extpos()
            end = time.monotonic()
            latency_ms, period_ms, overrun = timer.record(start - self._t0, sent - self._t0, end - self._t0,
                                                          arrival if flying and fresh else None)
            self.log.tick(record.row(record.TickState(
                t_s=start - self._t0, phase=self._phase.value,
                hand_pos_m=self._hand_pose.pos_m if self._hand_pose is not None else None,
                drone_pos_m=self._drone_pos, goals_m=self._goals if flying else None,
                controller=self._last_tick if self._phase == Phase.GUIDANCE else None,
                pattern_sent=pattern, latency_ms=latency_ms, period_ms=period_ms, overrun=overrun,
            ), cfg.formation), self.foxglove.extra(self.swarm, self._drone_quat, self._hand_pose, self._obstacle_pos,
                                                   self._link_lost))
            for publisher in self._publishers:
                publisher.publish(self, start - self._t0)
            if cfg.loop.status_period_s and start - self._t0 >= next_status:
                next_status = start - self._t0 + cfg.loop.status_period_s
                self._status_line()

    def _status_line(self) -> None:
        tick = self._last_tick
        parts = [f"[{self._now():6.2f} s] {self._phase.value:9s}"]
        if tick is not None:
            speed = float(np.linalg.norm(tick.hand.vel_mps))
            f = tick.formation
            parts.append(f"hand {speed:4.2f} m/s  stretch {f.deviation_pct:+5.1f} %  {f.shape.value}/{f.trend.value}")
        if self._patterns_sent:
            parts.append(f"last pattern {self._patterns_sent[-1][1]}")
        tracked = int(self._tracked().sum())
        parts.append(f"tracked {tracked}/{len(self.config.drones)}")
        self._say("  ".join(parts))
