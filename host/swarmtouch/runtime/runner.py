"""The SwarmTouch runtime's shell: the 80 Hz loop, the links, the signals and the run log.

One loop at the configured rate (80 Hz) runs every phase of the pure phase machine
(:mod:`swarmtouch.runtime.core`)::

    PREFLIGHT -> TAKEOFF -> GUIDANCE (<-> HOLD) -> LANDING -> DONE

Each tick: the links' notes and the commands received, and the newest mocap frame, go into the
machine (:class:`~swarmtouch.runtime.core.io.TickInputs`); what it returns is carried out in
order: the link orders (takeoff, go_to, land, patterns), the setpoints to every flying drone,
extpos to every tracked one, the events and the tick's row in the run log. The machine decides;
this module only translates, and owns the threads, sockets, signals and files.

Faults (the machine's docstring and the README's fault table): Ctrl-C (or SIGTERM) lands
everything, a second Ctrl-C cuts the motors (at once, from the signal handler: a cut does not
wait for the tick); the hand lost holds the formation; a lost drone is landed and the others
hold; a lost glove is reported and the flight goes on. Keys in the terminal, per-type setup and
telemetry: :mod:`swarmtouch.runtime.flight_day`.

Callbacks from the links' threads and commands from other threads only queue notes; the loop
thread alone steps the machine and writes the log, so nothing needs a lock and nothing is lost.
"""

from __future__ import annotations

import collections
import gc
import math
import shutil
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from swarmtouch import provenance
from swarmtouch.foxglove.publisher import FoxglovePublisher, resolved_config, scene_for
from swarmtouch.runlog import RunLogWriter, new_run_dir
from swarmtouch.runtime import record
from swarmtouch.runtime.closing import CLOSE_WAIT_S, close_parts, glove_counters
from swarmtouch.runtime.config import RuntimeConfig
from swarmtouch.runtime.flight_day import FlightDayShell, swarm_setups, telemetry_input
from swarmtouch.runtime.live_state import LiveState, machine_state
from swarmtouch.runtime.core import (STOPPED_BY, TELEMETRY_EVERY_TICKS, Command, CutMotors, EmergencyStop, GloveNote, GoTo, Land, LandAll,
                                     LinkLost, MocapInput, Phase, PhaseMachine, PlayPattern, StartPreflight, StopGlove,
                                     TakeOff, TickInputs, TickOutput)
from swarmtouch.runtime.outcome import EndedBy, ExitCode, exit_code
from swarmtouch.runtime.summary import summarize
from swarmtouch.runtime.timing import TickTimer
from swarmtouch.signals import Interrupts

__all__ = ["CLOSE_WAIT_S", "Phase", "RunResult", "Runtime", "STOPPED_BY"]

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


def _glove_link(*args, **kwargs):
    from swarmtouch.links.glove.link import GloveLink

    return GloveLink(*args, **kwargs)


def _default_factories() -> dict[str, Callable]:
    from swarmtouch.links.crazyflie import open_swarm_link
    from swarmtouch.mocap import create_source

    return {"mocap": create_source, "swarm": open_swarm_link, "glove": _glove_link}


class Runtime(FlightDayShell):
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
    keys : bool
        Read single keys from the terminal on stdin while flying (land, emergency stop, hold,
        resume: :mod:`swarmtouch.runtime.keys`); without a terminal it says so once.
    publishers : sequence, optional
        Objects whose ``publish(runtime, t_s)`` the loop calls once per tick, after the tick's
        log row (and once more with ``force=True`` when the loop ends); each must return at
        once (the console's drops to <= 20 Hz and never waits).

    Attributes
    ----------
    core : PhaseMachine
        The run's phases and faults (read it between ticks, from the loop thread).
    """

    def __init__(self, config: RuntimeConfig, *, dry_run: bool = False, console: Callable[[str], None] | None = print,
                 on_phase: Callable[[Phase], None] | None = None, run_root: Path | None = None,
                 factories: dict[str, Callable] | None = None, foxglove: tuple[str, int] | None = None,
                 publishers: tuple = (), keys: bool = False) -> None:
        self.config = config
        self._keys = keys
        self.core = PhaseMachine(config, dry_run=dry_run)
        self.foxglove = FoxglovePublisher(len(config.drones), live=foxglove)
        self.dry_run = dry_run
        self._console = console
        self._on_phase = on_phase
        self._run_root = Path(run_root) if run_root is not None else config.log_dir
        self._factories = {**_default_factories(), **(factories or {})}
        self._notes: collections.deque = collections.deque()  # LinkLost, GloveNote, Command (any thread)
        self._publishers = tuple(publishers)
        self._t0 = 0.0
        self._cut = False  # the motors were cut (emergency_stop, any thread)
        self._preflight_thread: threading.Thread | None = None
        self._preflight_error: BaseException | None = None
        self._last_received = None
        self._ticks = 0
        self.mocap = self.swarm = self.glove = None
        self.log: RunLogWriter | None = None

    def _tracked(self) -> np.ndarray:
        return self.core.tracked(self._now())

    # ------------------------------------------------------------------ helpers

    def _say(self, text: str) -> None:
        if self._console is not None:
            self._console(text)

    def _now(self) -> float:
        return time.monotonic() - self._t0

    def _event(self, kind: str, **fields: Any) -> None:
        if self.log is not None:
            self.log.event(self._now(), kind, **fields)

    def _carry_out(self, out: TickOutput) -> None:
        """Write what the machine said, and carry out its link orders, in order."""
        now = self._now()
        for kind, fields in out.events:
            if self.log is not None:
                self.log.event(now, kind, **fields)
        for line in out.say:
            self._say(line)
        for phase in out.entered:
            if self._on_phase is not None:
                self._on_phase(phase)
        for order in out.orders:
            self._order(order)

    def _order(self, order) -> None:
        if isinstance(order, PlayPattern):
            if self.glove is not None:
                self.glove.play(order.pattern, repeat=1, priority=order.priority)
        elif isinstance(order, StopGlove):
            if self.glove is not None:
                self.glove.stop()
        elif self.swarm is None:  # nothing connected: nothing flies, nothing to wait for
            if isinstance(order, Land):
                self.core.landing_started(self._now(), order.indices, 0.0)
        elif isinstance(order, Land):
            try:
                if order.indices is None:
                    duration = self.swarm.land_all(wait=order.wait, reason=order.reason)
                else:
                    duration = self.swarm.land(indices=list(order.indices), wait=order.wait)
            except Exception as exc:
                self._carry_out(self.core.landing_failed(self._now(), order, str(exc)))
            else:
                self.core.landing_started(self._now(), order.indices, duration)
        elif isinstance(order, CutMotors):
            if not self._cut:
                self._cut = True
                self.swarm.emergency_stop()
        elif isinstance(order, TakeOff):
            self.swarm.takeoff(order.height_m, order.duration_s, wait=False)
        elif isinstance(order, GoTo):
            self.swarm.go_to(order.goals_m, order.duration_s, wait=False)
        elif isinstance(order, StartPreflight):
            self._preflight_thread = threading.Thread(target=self._run_preflight, name="preflight", daemon=True)
            self._preflight_thread.start()
        else:
            raise TypeError(f"not a runtime order: {order!r}")

    def _run_preflight(self) -> None:
        try:
            self.swarm.preflight()
        except BaseException as exc:  # reported by the loop thread
            self._preflight_error = exc

    # ------------------------------------------------------------------ link callbacks (other threads)

    def _on_drone_link_lost(self, event: Any) -> None:
        self._notes.append(LinkLost(getattr(event, "index", None), str(event)))

    def _on_glove_event(self, event: Any) -> None:
        self._notes.append(GloveNote("event", {"kind": event.kind, "pattern": event.pattern,
                                               "uptime_ms": event.uptime_ms}))

    def _on_glove_lost(self, reason: str) -> None:
        self._notes.append(GloveNote("lost", {"reason": reason}))

    def _on_glove_restored(self, identity: Any) -> None:
        self._notes.append(GloveNote("restored"))

    def _on_glove_restarted(self, identity: Any) -> None:
        self._notes.append(GloveNote("restarted"))

    def _on_glove_supply_low(self, supply_mv: int) -> None:
        self._notes.append(GloveNote("supply_low", {"supply_mv": supply_mv}))

    def _take_notes(self) -> tuple[tuple, tuple, tuple]:
        lost, glove, commands = [], [], []
        while self._notes:
            note = self._notes.popleft()
            (lost if isinstance(note, LinkLost) else glove if isinstance(note, GloveNote) else commands).append(note)
        return tuple(lost), tuple(glove), tuple(commands)

    # ------------------------------------------------------------------ opening and closing

    def _open(self) -> None:
        cfg = self.config
        self._say(f"SwarmTouch run '{cfg.name}': {len(cfg.drones)} drones in formation '{cfg.formation.name}'")
        self.mocap = self._factories["mocap"](cfg.mocap).start()
        self._say(f"  motion capture: {self.mocap.describe()}")
        self.swarm = self._factories["swarm"](cfg.uris, cfg.swarm_link, on_link_lost=self._on_drone_link_lost,
                                              **swarm_setups(cfg))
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
                self._carry_out(self.core.fault(self._now(), f"glove not connected ({exc}); flying without feedback "
                                                "(glove.required = false)"))

    def _close(self) -> None:
        if self.glove is not None:  # what the glove link rode through (retries, noise, restarts)
            self._event("glove_link", **glove_counters(self.glove))
        close_parts({"glove": self.glove, "swarm": self.swarm, "mocap": self.mocap}, self._event, self._say)

    # ------------------------------------------------------------------ commands (any thread)

    def _interrupt(self, count: int, name: str) -> None:
        if count == 1:
            self._say("\nCtrl-C: landing every drone (press Ctrl-C again to cut the motors)")
            self._notes.append(LandAll("terminal", name))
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

    def command(self, command: Command) -> None:
        """Hand ``command`` to the phase machine at the next tick (callable from any thread).

        :class:`~swarmtouch.runtime.core.io.HoldGuidance`, :class:`~swarmtouch.runtime.core.io.ResumeGuidance`,
        :class:`~swarmtouch.runtime.core.io.LandDrone` (and :class:`LandAll`, as :meth:`request_stop`);
        an emergency stop goes through :meth:`emergency_stop`, which cuts the motors at once.
        """
        if isinstance(command, EmergencyStop):
            self.emergency_stop(command.origin)
        else:
            self._notes.append(command)

    def request_stop(self, origin: str = "terminal") -> None:
        """Land and end the run, as the first Ctrl-C does (callable from any thread).

        ``origin`` (``terminal``, ``console``, ``foxglove``...) goes into the ``stop_requested`` event.
        """
        self._notes.append(LandAll(origin))

    def emergency_stop(self, origin: str = "terminal") -> bool:
        """Cut every drone's motors now, as the second Ctrl-C does (callable from any thread).

        Returns False when there is no swarm to stop yet; the loop then ends, and the run records
        a fault naming ``origin``.
        """
        if self.swarm is None:
            return False
        self._notes.append(EmergencyStop(origin))
        self._cut = True
        self.swarm.emergency_stop()
        return True

    def live_state(self, t_s: float | None = None) -> LiveState:
        """The run now, copied for a live view (call on the loop thread, e.g. from a publisher);
        ``t_s`` stamps it with a tick's run time [s] instead of now."""
        return machine_state(self.core, self._now() if t_s is None else t_s)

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
        switch_interval = sys.getswitchinterval()
        with Interrupts(self._interrupt):
            try:
                self._start_keys()
                self._open()
                self._carry_out(self.core.prepare(self._now()))
                # The loop shares the GIL with cflib's, natnet's and the glove link's threads: a 1 ms
                # switch interval (Python's default is 5 ms) bounds how long a frame's wake-up waits.
                # Objects made while connecting (TOCs, parameter tables) are frozen out of the cyclic
                # collector, so its full collections stay short during flight.
                sys.setswitchinterval(0.001)
                gc.freeze()
                self._carry_out(self.core.start(self._now()))
                self._loop(timer)
                for command in self._take_notes()[2]:  # an emergency stop that ended the loop
                    self._carry_out(self.core.command(self._now(), command))
            except Exception as exc:
                self._carry_out(self.core.abort(self._now(), str(exc), type(exc).__name__))
            finally:  # the signal handlers stay until the links are closed
                for publisher in self._publishers:  # the run's last state, e.g. the drones down
                    publisher.publish(self, self._now(), force=True)
                sys.setswitchinterval(switch_interval)
                gc.unfreeze()
                try:
                    self._close()
                finally:
                    self._close_keys()  # the terminal's modes back, whatever failed
        core = self.core
        completed = core.completed
        code = exit_code(core.ended_by, completed)
        ended_by = core.ended_by.value if core.ended_by else None
        self._event("end", ended_by=ended_by, completed=completed, exit_code=int(code))
        self.log.flush()
        self.foxglove.close()
        summary = summarize(run_dir, self.config, timer.summary(), core.faults, completed=completed,
                            ended_by=ended_by, exit_code=int(code))
        self.log.close(summary)
        return RunResult(run_dir, summary, completed, core.ended_by, code)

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

    def _inputs(self, start: float) -> TickInputs:
        lost, glove, commands = self._take_notes()
        received = self.mocap.latest()
        thread = self._preflight_thread
        done = thread is not None and not thread.is_alive()
        error = self._preflight_error
        self._ticks += 1
        read = self._ticks % TELEMETRY_EVERY_TICKS == 0 or (done and self.core.phase == Phase.PREFLIGHT)
        return TickInputs(
            now_s=start - self._t0,
            mocap=None if received is None else MocapInput(received.frame, received.arrival_s - self._t0),
            link_lost=lost, glove=glove, commands=commands, preflight_done=done,
            preflight_error=None if error is None or not done else str(error),
            telemetry=telemetry_input(self.swarm) if read and self.swarm is not None else None)

    def _loop(self, timer: TickTimer) -> None:
        cfg, core = self.config, self.core
        next_tick = time.monotonic()
        last_start = -math.inf
        next_status = 0.0
        while not core.finished and not self._cut:
            next_tick = self._wait_for_tick(last_start, next_tick)
            start = last_start = time.monotonic()
            out = core.step(self._inputs(start))
            if out.frame_arrival_s is not None:
                timer.frame(out.frame_arrival_s)
            self._carry_out(out)
            if out.row is None:
                break  # the tick ended the run before its row (an abort, an emergency stop)
            # One call for both streams: one message per link host per tick (issue 16); the
            # setpoints go first, and their latency ends once both are handed over.
            self.swarm.send_tick(None if out.setpoints is None else {"positions_m": out.setpoints[1], "indices": out.setpoints[0]},
                                 None if out.extpos is None else {"positions_m": out.extpos[1], "indices": out.extpos[0]})
            sent = end = time.monotonic()
            flying = out.setpoints is not None
            row = out.row
            row.latency_ms, row.period_ms, row.overrun = timer.record(start - self._t0, sent - self._t0,
                                                                      end - self._t0,
                                                                      out.frame_arrival_s if flying else None)
            self.log.tick(record.row(row, cfg.formation), self.foxglove.extra(self.swarm, core.drone_quat, core.hand_pose, core.obstacle_pos,
                                                   core.link_lost, core.vbat_v))
            for publisher in self._publishers:
                publisher.publish(self, start - self._t0)
            if cfg.loop.status_period_s and start - self._t0 >= next_status:
                next_status = start - self._t0 + cfg.loop.status_period_s
                self._status_line()
