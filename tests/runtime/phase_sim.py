"""A simulated world for the phase machine, in simulated time: no process, no socket, no clock.

:class:`SimFlight` steps :class:`~swarmtouch.runtime.core.PhaseMachine` at the loop's rate and
carries out its orders on point-mass drones (take off, go to, follow setpoints with a lag, land
at 0.4 m/s, fall when cut or when their link dies), feeds it motion-capture frames of the drones
and of a sweeping hand, and records what the world saw (``truth``) and what the machine said
(events, faults, orders). Faults are injected by time (``at(t_s, action)``). With ``vbat_v`` set
(one voltage per drone, changed by an action to drain a battery) the machine gets telemetry every
``TELEMETRY_EVERY_TICKS`` ticks and on the tick the preflight ends, as the shell hands it in;
``hand_before_m`` puts the hand somewhere else until guidance starts; ``hand`` replaces the sweep by
another hand (a recorded one), held at its first pose until guidance starts as the demo's world does.

The drones' fate is judged the way the end-to-end fault matrix judges the simulated world's
record: landed (never faster than 1 m/s down), cut (faster than 2 m/s), down (on the ground).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from swarmtouch.mocap.frame import BodyPose, MocapFrame
from swarmtouch.runtime.config import load_runtime_config
from swarmtouch.runtime.core import (CutMotors, GoTo, Land, Phase, PhaseMachine, PlayPattern, StartPreflight,
                                     StopGlove, TakeOff, TickInputs)
from swarmtouch.runtime.core import TELEMETRY_EVERY_TICKS
from swarmtouch.runtime.core.io import DroneTelemetry, GloveNote, LinkLost, MocapInput
from swarmtouch.runtime.outcome import exit_code
from swarmtouch.runtime.timing import TickTimer

REPO = Path(__file__).resolve().parents[2]
DRONES = ("cf1", "cf2", "cf3", "cf4")
LAND_SPEED_MPS = 0.4  # the link's landing speed
LAG_S = 0.1  # a Crazyflie follows its position setpoint with about this time constant
G_MPS2 = 9.81
#: A drone whose link died: its firmware levels it, then stops its motors after this [s].
WATCHDOG_STOP_S = 2.0


def sim_config(*, guidance_s: float = 3.0, flight: dict | None = None, loop: dict | None = None, glove: bool = True,
               obstacles: list[dict] | None = None, safety: dict | None = None):
    """The paper lab's config with the demo's quicker flight (what the fault matrix flew);
    ``safety`` replaces its ``[controller.safety]`` table (``{}``: the defaults, the demo's)."""
    doc = tomllib.loads((REPO / "host/swarmtouch/configs/paper_lab.toml").read_text())
    if safety is not None:
        doc["controller"]["safety"] = safety
    if obstacles:
        doc["obstacles"] = obstacles
    doc["loop"].update({"guidance_s": guidance_s, **(loop or {})})
    doc["flight"].update({"takeoff_s": 1.0, "approach_s": 1.5, "max_speed_mps": 2.0, **(flight or {})})
    if not glove:
        doc.pop("glove")
    return load_runtime_config(doc)


def hand_at(t_s: float, guidance_from_s: float | None) -> np.ndarray:
    """The operator's hand: still at (0, 0, 1) m, then sweeping +-0.4 m in x (peak 0.84 m/s)."""
    if guidance_from_s is None or t_s < guidance_from_s:
        return np.array([0.0, 0.0, 1.0])
    return np.array([0.4 * math.sin(2.1 * (t_s - guidance_from_s)), 0.0, 1.0])


@dataclass(eq=False)
class SimDrone:
    pos: np.ndarray
    mode: str = "ground"  # ground, climb, goto, track, landing, falling, dead
    start: np.ndarray | None = None
    target: np.ndarray | None = None
    t0: float = 0.0
    duration: float = 1.0
    dead_since: float | None = None
    crashed: bool = False


@dataclass
class SimFlight:
    """One flight of the phase machine in a simulated world (see the module docstring)."""

    config: object
    dry_run: bool = False
    preflight_s: float = 0.3
    preflight_error: str | None = None
    max_s: float = 60.0
    actions: list[tuple[float, Callable]] = field(default_factory=list)
    vbat_v: list[float] | None = None
    hand_before_m: tuple[float, float, float] | None = None
    #: The hand ``t_s`` into guidance (None: not tracked); by default :func:`hand_at`'s sweep.
    hand: Callable[[float], np.ndarray | None] | None = None

    def __post_init__(self) -> None:
        cfg = self.config
        self.machine = PhaseMachine(cfg, dry_run=self.dry_run)
        self.period_s = cfg.loop.period_s
        nominal = np.asarray(cfg.formation.nominal_m, float)
        self.drones = [SimDrone(np.array([x, y, 0.0])) for x, y, _ in nominal + (0.0, 0.0, 1.0)]
        self.now = 0.0
        self.visible = {d.body: True for d in cfg.drones} | {cfg.hand_body: True}
        self.extra_bodies: dict[str, tuple[float, float, float]] = {}  # streamed as they are (obstacles)
        self.mocap = "on"  # on, paused, dead
        self.frame: MocapInput | None = None
        self.frame_number = 0
        self.notes_lost: list[LinkLost] = []
        self.notes_glove: list[GloveNote] = []
        self.commands: list = []
        self.preflight_started_s: float | None = None
        self.guidance_from_s: float | None = None
        self.events: list[tuple[float, str, dict]] = []
        self.orders: list[tuple[float, object]] = []
        self.rows: list = []
        self.states: list = []  # every tick's TickState (the controller's terms: impedance, safety)
        self.truth_t: list[float] = []
        self.truth_z: list[list[float]] = []
        self.timer = TickTimer(self.period_s)
        self.link_dead = [False] * len(self.drones)
        self._entered: set[Phase] = set()

    # ------------------------------------------------------------------ injection

    def at(self, t_s: float, action: Callable[["SimFlight"], None]) -> "SimFlight":
        """Run ``action(flight)`` at simulated time ``t_s`` (before that tick)."""
        self.actions.append((t_s, action))
        self.actions.sort(key=lambda a: a[0])
        return self

    def in_phase(self, phase: Phase, delay_s: float, action: Callable[["SimFlight"], None]) -> "SimFlight":
        """Run ``action`` ``delay_s`` after ``phase`` first starts."""
        self._phase_actions = getattr(self, "_phase_actions", []) + [(phase, delay_s, action)]
        return self

    def kill_link(self, i: int) -> None:
        self.link_dead[i] = True
        d = self.drones[i]
        d.mode, d.dead_since = "dead", self.now
        self.notes_lost.append(LinkLost(i, f"drone {i}: link lost"))

    # ------------------------------------------------------------------ running

    def run(self) -> "SimFlight":
        m = self.machine
        self._record(m.prepare(0.0))
        self._record(m.start(0.0))
        ticks = 0
        while not m.finished and self.now < self.max_s:
            while self.actions and self.actions[0][0] <= self.now:
                self.actions.pop(0)[1](self)
            self._mocap_frame()
            done = self.preflight_started_s is not None and self.now - self.preflight_started_s >= self.preflight_s
            ticks += 1
            read = self.vbat_v is not None and (ticks % TELEMETRY_EVERY_TICKS == 0 or (done and m.phase == Phase.PREFLIGHT))
            inputs = TickInputs(self.now, self.frame, tuple(self.notes_lost), tuple(self.notes_glove),
                                tuple(self.commands), preflight_done=done,
                                preflight_error=self.preflight_error if done else None,
                                telemetry=tuple(DroneTelemetry(i, v) for i, v in enumerate(self.vbat_v)) if read else None)
            self.notes_lost, self.notes_glove, self.commands = [], [], []
            out = m.step(inputs)
            if out.frame_arrival_s is not None:
                self.timer.frame(out.frame_arrival_s)
            self._record(out)
            if out.row is not None:
                self.states.append(out.row)
                self.rows.append((self.now, out.row.phase, None if out.row.goals_m is None else out.row.goals_m.copy(),
                                  out.row.pattern_sent))
                if out.setpoints is not None:
                    rows, goals = out.setpoints
                    for i, goal in zip(rows, goals):
                        self._setpoint(i, goal)
                self.timer.record(self.now, self.now, self.now, out.frame_arrival_s if out.setpoints else None)
            self._physics()
            self.now = round(self.now + self.period_s, 9)
        for command in self.commands:  # the shell hands the last commands over once the loop is over
            self._record(m.command(self.now, command))
        self._physics_until_still()
        return self

    def _record(self, out) -> None:
        for kind, fields in out.events:
            self.events.append((self.now, kind, fields))
        for phase in out.entered:
            if phase == Phase.GUIDANCE and self.guidance_from_s is None:
                self.guidance_from_s = self.now
            for p, delay, action in getattr(self, "_phase_actions", []):
                if p == phase and phase not in self._entered:
                    self.at(self.now + delay, action)
            self._entered.add(phase)
        for order in out.orders:
            self.orders.append((self.now, order))
            self._carry_out(order)

    def _carry_out(self, order) -> None:
        m = self.machine
        if isinstance(order, StartPreflight):
            self.preflight_started_s = self.now
        elif isinstance(order, TakeOff):
            for d in self._alive():
                self._move(d, "climb", d.pos + (0, 0, order.height_m - d.pos[2]), order.duration_s)
        elif isinstance(order, GoTo):
            for d, goal in zip(self.drones, order.goals_m):
                if d in self._alive():
                    self._move(d, "goto", np.asarray(goal, float), order.duration_s)
        elif isinstance(order, Land):
            indices = range(len(self.drones)) if order.indices is None else order.indices
            longest = 0.0
            for i in indices:
                d = self.drones[i]
                if d in self._alive() and d.mode != "landing" and d.pos[2] > 0.0:
                    d.mode = "landing"
                    longest = max(longest, d.pos[2] / LAND_SPEED_MPS)
            m.landing_started(self.now, order.indices, longest)
        elif isinstance(order, CutMotors):
            for d in self._alive():
                d.mode = "falling"
        elif not isinstance(order, (PlayPattern, StopGlove)):
            raise AssertionError(f"unknown order {order!r}")

    def _alive(self) -> list[SimDrone]:
        return [d for i, d in enumerate(self.drones) if not self.link_dead[i] and d.mode not in ("falling",)]

    def _move(self, d: SimDrone, mode: str, target: np.ndarray, duration: float) -> None:
        d.mode, d.start, d.target, d.t0, d.duration = mode, d.pos.copy(), np.asarray(target, float), self.now, duration

    def _setpoint(self, i: int, goal: np.ndarray) -> None:
        d = self.drones[i]
        if d in self._alive() and d.mode != "landing":
            d.mode, d.target = "track", np.asarray(goal, float)

    def _physics(self) -> None:
        dt = self.period_s
        for d in self.drones:
            if d.mode in ("climb", "goto"):
                s = min(1.0, (self.now + dt - d.t0) / d.duration)
                d.pos = d.start + (d.target - d.start) * s
            elif d.mode == "track":
                d.pos = d.pos + (d.target - d.pos) * min(1.0, dt / LAG_S)
            elif d.mode == "landing":
                d.pos[2] = max(0.0, d.pos[2] - LAND_SPEED_MPS * dt)
            elif d.mode == "falling" or (d.mode == "dead" and self.now - d.dead_since >= WATCHDOG_STOP_S):
                d.mode = "falling"
                v = getattr(d, "v", 0.0) + G_MPS2 * dt
                d.v = v
                if d.pos[2] > 0.0 and d.pos[2] - v * dt <= 0.0:
                    d.crashed = d.crashed or v > 2.0
                d.pos[2] = max(0.0, d.pos[2] - v * dt)
        self.truth_t.append(self.now)
        self.truth_z.append([d.pos[2] for d in self.drones])

    def _physics_until_still(self) -> None:
        for _ in range(int(5.0 / self.period_s)):
            self.now = round(self.now + self.period_s, 9)
            self._physics()

    def _mocap_frame(self) -> None:
        if self.mocap != "on":
            return
        cfg = self.config
        if self.hand is not None:
            hand = self.hand(0.0 if self.guidance_from_s is None else self.now - self.guidance_from_s)
        else:
            hand = hand_at(self.now, self.guidance_from_s)
        if self.hand_before_m is not None and self.guidance_from_s is None:
            hand = np.asarray(self.hand_before_m, float)
        bodies = {cfg.hand_body: BodyPose(tuple(hand))} if hand is not None else {}
        for d, drone in zip(self.drones, cfg.drones):
            bodies[drone.body] = BodyPose(tuple(d.pos))
        bodies.update({name: BodyPose(pos) for name, pos in self.extra_bodies.items()})
        bodies = {k: v for k, v in bodies.items() if self.visible.get(k, True)}
        self.frame_number += 1
        self.frame = MocapInput(MocapFrame(self.frame_number, self.now, bodies), self.now)

    # ------------------------------------------------------------------ reading the result

    @property
    def exit_code(self) -> int:
        return int(exit_code(self.machine.ended_by, self.machine.completed))

    def events_of(self, kind: str) -> list[dict]:
        return [{"t_s": t, **f} for t, k, f in self.events if k == kind]

    def event_lines(self) -> list[str]:
        return [f"{k}: " + " ".join(str(v) for v in f.values()) for _, k, f in self.events]

    def phases(self) -> list[str]:
        return [e["name"] for e in self.events_of("phase")]

    def z(self, i: int) -> np.ndarray:
        return np.array(self.truth_z)[:, i]

    def fastest_descent_mps(self, i: int, above_m: float = 0.0) -> float:
        z, t = self.z(i), np.array(self.truth_t)
        v = np.diff(z) / np.diff(t)
        v = v[z[:-1] > above_m]
        return float(-v.min()) if v.size else 0.0
