""":class:`CrazyflieSwarmLink`: fly N Crazyflies through cflib, safely, from one control loop.

The same code flies real drones (``radio://0/80/2M/E7E7E7E701``), CrazySim's SITL drones and
SwarmTouch's simulated swarm (``udp://127.0.0.1:19850``); only the URIs differ.

Arrays passed to the per-tick methods have one row per URI given at construction, in that
order; rows of drones that are missing, lost, landing or stopped are ignored, so the control
loop never has to track which drones are still up.
"""

from __future__ import annotations

import atexit
import contextlib
import logging
import math
import threading
import time
import weakref
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from typing import Callable, Iterator, Sequence

import cflib.crtp
import numpy as np
from cflib.crazyflie import Crazyflie

from swarmtouch.links.crazyflie.config import (PreflightError, SwarmConnectError, SwarmLinkConfig,
                                               SwarmLinkError)
from swarmtouch.links.crazyflie.connect import ConnectReport, close_quietly, connect_all
from swarmtouch.links.crazyflie.drone import (AIRBORNE, CLOSED, EMERGENCY, GROUNDED, LANDED,
                                              LANDING, LOST, DroneLink, stop_cflib_pings)
from swarmtouch.links.crazyflie.link_rules import (LinkLostEvent, SwarmLinkRules, _check_positive, _rows,
                                                   _yaw_quaternion, landing_duration_s, note_high_level_goal)
from swarmtouch.links.crazyflie.preflight import PreflightFailed, preflight_drone
from swarmtouch.links.crazyflie.sender import DroneSender, SendWorker, worker_key
from swarmtouch.links.crazyflie.toc_cache import install_toc_cache, open_toc_cache

logger = logging.getLogger(__name__)

_drivers_ready = threading.Lock()
_drivers_initialised = False


def init_cflib_drivers() -> None:
    """Initialise cflib's link drivers once per process (radio, USB, UDP, ...)."""
    global _drivers_initialised
    with _drivers_ready:
        if not _drivers_initialised:
            cflib.crtp.init_drivers()
            _drivers_initialised = True


class CrazyflieSwarmLink(SwarmLinkRules):
    """Connect, check, command and safely land a swarm of Crazyflies over cflib.

    Parameters
    ----------
    uris
        One cflib URI per drone; their order defines the drone indices.
    config
        Timeouts and safety policy.
    on_link_lost
        Called (on a helper thread) with a :class:`LinkLostEvent` when a drone goes silent.
    setups
        One :class:`~swarmtouch.links.crazyflie.setup.DroneSetup` (or None) per URI: firmware
        parameters written at the start of :meth:`preflight`, and the arming request at its end.

    Examples
    --------
    >>> with CrazyflieSwarmLink(["udp://127.0.0.1:19850", "udp://127.0.0.1:19851"]) as link:
    ...     link.preflight()
    ...     link.takeoff(0.5, 2.0)
    ...     for _ in range(800):                      # 10 s at 80 Hz
    ...         link.send_extpos(mocap_positions)      # (2, 3) arrays
    ...         link.send_setpoints(goal_positions)
    ...         time.sleep(1 / 80)
    ...     link.land()
    """

    def __init__(self, uris: Sequence[str], config: SwarmLinkConfig | None = None, *,
                 on_link_lost: Callable[[LinkLostEvent], None] | None = None, setups: Sequence | None = None) -> None:
        self.uris: tuple[str, ...] = self._checked_uris(uris)
        self.config = config or SwarmLinkConfig()
        self._on_link_lost = on_link_lost
        # flightday hook: per-drone setup (firmware params, arming) from the drone types, run by preflight
        self.setups = tuple(setups) if setups is not None else (None,) * len(self.uris)
        self._drones: list[DroneLink | None] = [None] * len(self.uris)
        self._workers: dict[str, SendWorker] = {}
        self._lock = threading.RLock()
        self._watchdog: threading.Thread | None = None
        self._stop = threading.Event()
        self._landing_timers: list[threading.Thread] = []
        self._closers: list[threading.Thread] = []  # links of missing drones, closing
        self.report: ConnectReport | None = None
        self.lost_events: list[LinkLostEvent] = []
        self._atexit = None

    # ------------------------------------------------------------------------ connection
    def connect(self) -> ConnectReport:
        """Connect every drone in parallel, within ``config.connect_timeout_s``.

        Returns
        -------
        ConnectReport
            Which drones connected and, for the others, why not.

        Raises
        ------
        SwarmConnectError
            When a drone is missing and ``config.on_missing == "abort"`` (all links closed).
        TocCacheRefused
            When ``config.toc_cache_dir`` may be written by other users (nothing connected).
        """
        if self.report is not None:
            raise SwarmLinkError("connect() was already called; make a new link to reconnect")
        start = time.monotonic()
        init_cflib_drivers()
        # Our cache, never cflib's: cflib eval()s a string from each cache file (toc_cache.py).
        cache = open_toc_cache(self.config.toc_cache_dir) if self.config.toc_cache_dir else None
        abort = self.config.on_missing == "abort"
        cfs, report = connect_all(self.uris, self.config.connect_timeout_s,
                                  lambda: install_toc_cache(Crazyflie(), cache) if cache else Crazyflie(),
                                  abort_on_missing=abort, closers=self._closers)
        # The whole call, as the caller waited for it (not only the wait for the callbacks).
        report = self.report = replace(report, elapsed_s=time.monotonic() - start)
        if report.missing and abort:
            raise SwarmConnectError(report.summary() + "\nAll links closed (on_missing='abort'); "
                                    "fix or remove the missing drones, or use "
                                    "on_missing='continue'.", report)
        if not report.connected:
            raise SwarmConnectError(report.summary() + "\nNo drone connected.", report)
        for k, cf in enumerate(cfs):
            if cf is not None:
                key = worker_key(self.uris[k], k)
                if key not in self._workers:
                    self._workers[key] = SendWorker(key)
                drone = DroneLink(k, self.uris[k], cf, DroneSender(self._workers[key]))
                if self.config.telemetry_period_ms:
                    drone.start_telemetry(self.config.telemetry_period_ms)
                self._drones[k] = drone
        stop_cflib_pings([d.cf for d in self.drones])
        self._stop.clear()
        self._watchdog = threading.Thread(target=self._watch, name="swarm-link-watchdog",
                                          daemon=True)
        self._watchdog.start()
        self._atexit = _register_exit_landing(self)
        logger.info(report.summary())
        return report

    @property
    def drones(self) -> list[DroneLink]:
        """The connected drones (lost ones included), in URI order."""
        return [d for d in self._drones if d is not None]

    def drone(self, index: int) -> DroneLink:
        """The connected drone with URI index ``index``."""
        d = self._drones[index] if 0 <= index < len(self._drones) else None
        if d is None:
            raise SwarmLinkError(f"drone {index} is not connected "
                                 f"({self.uris[index] if 0 <= index < len(self.uris) else 'no such index'})")
        return d

    # -------------------------------------------------------------------------- preflight
    def preflight(self, *, reset_estimator: bool = True, indices: Sequence[int] | None = None) -> None:
        """Check every drone before takeoff, in parallel.

        Parameters are readable, the high-level commander is enabled, the Kalman estimator is
        selected and (if ``reset_estimator``) reset, and its position variance has settled.
        With motion capture, stream :meth:`send_extpos` before calling this.

        Raises
        ------
        PreflightError
            Naming each drone that failed and why; nothing has taken off.
        """
        targets = [self._drones[i] for i in self._selected(indices)]
        targets = [d for d in targets if d is not None and d.active]
        if not targets:
            raise PreflightError("no connected drone to check", {})
        failures: dict[int, str] = {}

        def check(drone: DroneLink) -> None:
            try:
                preflight_drone(drone.cf, self.config, reset_estimator=reset_estimator,
                                setup=self.setups[drone.index])
            except PreflightFailed as exc:
                failures[drone.index] = str(exc)
            except Exception as exc:  # noqa: BLE001 - report, never leave a thread dying silently
                failures[drone.index] = f"{type(exc).__name__}: {exc}"

        with ThreadPoolExecutor(max_workers=len(targets)) as pool:
            list(pool.map(check, targets))
        if failures:
            lines = [f"  drone {i} ({self.uris[i]}): {why}" for i, why in sorted(failures.items())]
            raise PreflightError("preflight failed; do not take off:\n" + "\n".join(lines), failures)

    # ------------------------------------------------------------------- high-level moves
    def _active(self, indices: Sequence[int] | None) -> list[DroneLink]:
        out = []
        for i in self._selected(indices):
            d = self._drones[i]
            if d is not None and d.active and d.phase != EMERGENCY:
                out.append(d)
        return out

    def takeoff(self, height_m: float = 0.5, duration_s: float = 2.0, *,
                indices: Sequence[int] | None = None, wait: bool = True) -> None:
        """Take off vertically to ``height_m`` with the high-level commander.

        Also re-arms streaming for drones the link has landed.
        """
        _check_positive(duration_s=duration_s, height_m=height_m)
        drones = [d for d in self._active(indices) if d.phase in (GROUNDED, LANDED, AIRBORNE)]
        for d in drones:
            d.phase = AIRBORNE
            d.streaming = False
            hl = d.cf.high_level_commander
            d.sender.post_command("takeoff", lambda hl=hl: hl.takeoff(height_m, duration_s))
            note_high_level_goal(d, height_m, duration_s)
        if wait:
            self._sleep(duration_s)

    def go_to(self, positions_m: np.ndarray, duration_s: float, *, yaw_rad: float = 0.0,
              relative: bool = False, linear: bool = False,
              indices: Sequence[int] | None = None, wait: bool = True) -> None:
        """Fly each drone to its row of ``positions_m`` with the high-level commander."""
        _check_positive(duration_s=duration_s)
        sel = self._selected(indices)
        pos = _rows(positions_m, len(sel), "positions_m")
        for row, i in enumerate(sel):
            d = self._drones[i]
            if d is None or not d.active or d.phase != AIRBORNE:
                continue
            self._hand_to_high_level(d)
            x, y, z = (float(v) for v in pos[row])
            hl = d.cf.high_level_commander
            d.sender.post_command("go_to", lambda hl=hl, x=x, y=y, z=z: hl.go_to(
                x, y, z, yaw_rad, duration_s, relative=relative, linear=linear))
            if not relative:
                note_high_level_goal(d, z, duration_s)
        if wait:
            self._sleep(duration_s)

    def _hand_to_high_level(self, d: DroneLink) -> None:
        if d.streaming:
            remain = self.config.notify_stop_remain_valid_ms
            cmd = d.cf.commander
            d.sender.post_command("notify_stop", lambda: cmd.send_notify_setpoint_stop(remain))
            d.streaming = False

    def _landing_duration(self, d: DroneLink, height_m: float) -> float:
        plan_z = d.hl_goal_z_m if time.monotonic() < d.hl_goal_until_s else math.nan
        return landing_duration_s(d.telemetry().pos_m[2], height_m, self.config.landing_speed_mps,
                                  self.config.min_landing_duration_s, plan_z)

    def land(self, duration_s: float | None = None, height_m: float = 0.0, *,
             indices: Sequence[int] | None = None, wait: bool = True) -> float:
        """Land drones with the high-level commander, then stop their motors.

        Streaming is handed back first (``send_notify_setpoint_stop``), and further setpoints
        for these drones are ignored. ``duration_s=None`` derives it from each drone's height.

        Returns
        -------
        float
            The longest landing duration used.
        """
        drones = [d for d in self._active(indices)
                  if d.phase == AIRBORNE or (d.phase == GROUNDED and d.streaming)]
        longest = 0.0
        for d in drones:
            d.phase = LANDING
            self._hand_to_high_level(d)
            dur = duration_s if duration_s is not None else self._landing_duration(d, height_m)
            longest = max(longest, dur)
            hl = d.cf.high_level_commander
            d.sender.post_command("land", lambda hl=hl, dur=dur: hl.land(height_m, dur))
        if not drones:
            return 0.0
        finisher = threading.Thread(target=self._finish_landing, args=(drones, longest),
                                    name="swarm-link-land", daemon=True)
        self._landing_timers.append(finisher)
        finisher.start()
        if wait:
            try:
                finisher.join()
            except KeyboardInterrupt:
                logger.error("interrupted while landing: emergency stop")
                self.emergency_stop([d.index for d in drones])
                raise
        return longest

    def _finish_landing(self, drones: list[DroneLink], duration_s: float) -> None:
        if self._stop.wait(duration_s + 0.3):
            return
        for d in drones:
            if d.phase == LANDING:
                hl = d.cf.high_level_commander
                d.sender.post_command("hl_stop", hl.stop)
                d.phase = LANDED
        for d in drones:
            d.sender.flush(1.0)

    # ------------------------------------------------------------------------ streaming
    def send_setpoints(self, positions_m: np.ndarray, *, yaw_deg: np.ndarray | float | None = None,
                       velocities_mps: np.ndarray | None = None,
                       accelerations_mps2: np.ndarray | None = None,
                       indices: Sequence[int] | None = None) -> int:
        """Stream one position setpoint per drone; never blocks on a link.

        Drones that are landing, landed by the link (until :meth:`takeoff`), stopped or lost
        are skipped.

        Plain position setpoints by default; with ``velocities_mps`` (and optionally
        ``accelerations_mps2``) full-state setpoints carrying the feed-forward, which the
        firmware's Mellinger/INDI controllers use (its default PID controller ignores it).

        Returns
        -------
        int
            How many drones the setpoint was queued for.
        """
        sel, pos, yaw, vel, acc = self._setpoint_rows(positions_m, yaw_deg, velocities_mps, accelerations_mps2, indices)
        with self._batch():
            return self._post_setpoints(sel, pos, yaw, vel, acc)

    def send_tick(self, setpoints: dict | None = None, extpos: dict | None = None) -> tuple[int, int]:
        """Setpoints then extpos (see :meth:`SwarmLinkRules.send_tick`), waking each sender once."""
        with self._batch():
            return super().send_tick(setpoints, extpos)

    def _batch(self) -> contextlib.ExitStack:
        """Hold every sender thread's wake-up until the block ends (one per tick, measured in bench/)."""
        stack = contextlib.ExitStack()
        for worker in list(self._workers.values()):
            stack.enter_context(worker.batch())
        return stack

    def _post_setpoints(self, sel: list[int], pos: np.ndarray, yaw: np.ndarray, vel: np.ndarray | None,
                        acc: np.ndarray | None) -> int:
        posted = 0
        # Python floats once per call (tolist), not per element: numpy scalars cost ~1 us each here.
        pos_l, yaw_l = pos.tolist(), yaw.tolist()
        vel_l = None if vel is None else vel.tolist()
        acc_l = None if acc is None else acc.tolist()
        for row, d in self._streamable(sel, setpoints=True):
            d.streaming = True
            d.phase = AIRBORNE
            cmd = d.stream_commander
            x, y, z = pos_l[row]
            w = yaw_l[row]
            if vel_l is None:
                d.sender.post_stream("setpoint", lambda cmd=cmd, x=x, y=y, z=z, w=w:
                                     cmd.send_position_setpoint(x, y, z, w))
            else:
                v = vel_l[row]
                a = [0.0, 0.0, 0.0] if acc_l is None else acc_l[row]
                q = _yaw_quaternion(w)
                d.sender.post_stream("setpoint", lambda cmd=cmd, p=[x, y, z], v=v, a=a, q=q:
                                     cmd.send_full_state_setpoint(p, v, a, q, 0.0, 0.0, 0.0))
            posted += 1
        return posted

    def send_extpos(self, positions_m: np.ndarray, *, quaternions_xyzw: np.ndarray | None = None,
                    indices: Sequence[int] | None = None) -> int:
        """Stream each drone's measured position (and orientation) to its estimator.

        Keeps going while drones land: the estimator needs it until they are down.

        Returns
        -------
        int
            How many drones the measurement was queued for.
        """
        sel, pos, quat = self._extpos_rows(positions_m, quaternions_xyzw, indices)
        with self._batch():
            return self._post_extpos(sel, pos, quat)

    def _post_extpos(self, sel: list[int], pos: np.ndarray, quat: np.ndarray | None) -> int:
        posted = 0
        pos_l = pos.tolist()
        quat_l = None if quat is None else quat.tolist()
        for row, d in self._streamable(sel, setpoints=False):
            loc = d.stream_localization
            p = pos_l[row]
            if quat_l is None:
                d.sender.post_stream("extpos", lambda loc=loc, p=p: loc.send_extpos(p))
            else:
                q = quat_l[row]
                d.sender.post_stream("extpos", lambda loc=loc, p=p, q=q: loc.send_extpose(p, q))
            posted += 1
        return posted

    def _streamable(self, sel: list[int], *, setpoints: bool) -> Iterator[tuple[int, DroneLink]]:
        """(row, drone) of the selected drones that take stream packets now."""
        for row, i in enumerate(sel):
            d = self._drones[i]
            if d is not None and d.active and (d.accepts_setpoints or not setpoints):
                yield row, d

    def stop_streaming(self, indices: Sequence[int] | None = None) -> None:
        """Hand streamed drones back to the high-level commander (they hover briefly)."""
        for d in self._active(indices):
            self._hand_to_high_level(d)

    # --------------------------------------------------------------------------- safety
    def emergency_stop(self, indices: Sequence[int] | None = None) -> None:
        """Cut the motors now (they fall). The firmware locks until the drone is rebooted."""
        for i in self._selected(indices):
            d = self._drones[i]
            if d is None or d.phase == CLOSED:
                continue
            d.phase = EMERGENCY if d.phase != LOST else LOST
            sup, cmd = d.cf.supervisor, d.cf.commander

            def stop(sup=sup, cmd=cmd) -> None:
                for _ in range(self.config.emergency_stop_repeats):
                    sup.send_emergency_stop()
                cmd.send_stop_setpoint()

            d.sender.post_urgent("emergency_stop", stop)

    def _watch(self) -> None:
        period = self.config.watchdog_period_s
        # Three pings into a silence before it counts as a loss (cflib's own 10 Hz pings gave five).
        ping_after_s = self.config.lost_link_timeout_s / 3
        while not self._stop.wait(period):
            now = time.monotonic()
            for d in self.drones:
                if not d.active:
                    continue
                d.ping_if_due(now, ping_after_s)
                silent = now - d.last_contact_s
                if d.connection_lost.is_set():
                    self._declare_lost(d, d.lost_reason or "cflib reported the link lost", silent)
                elif silent > self.config.lost_link_timeout_s:
                    self._declare_lost(d, f"nothing received for {silent:.2f} s "
                                       f"(timeout {self.config.lost_link_timeout_s:.2f} s)", silent)

    def _declare_lost(self, d: DroneLink, reason: str, silent_s: float) -> None:
        with self._lock:
            if d.phase in (LOST, CLOSED):
                return
            d.phase = LOST
        event = LinkLostEvent(d.index, d.uri, reason, silent_s)
        self.lost_events.append(event)
        logger.error("drone %d (%s) lost: %s", d.index, d.uri, reason)
        threading.Thread(target=self._react_to_loss, args=(event,), name="swarm-link-lost",
                         daemon=True).start()

    # -------------------------------------------------------------------------- reading
    def flush(self, timeout_s: float = 1.0) -> bool:
        """Wait until every drone's queued packets have been sent."""
        deadline = time.monotonic() + timeout_s
        return all(d.sender.flush(max(deadline - time.monotonic(), 0.0)) for d in self.drones)

    # -------------------------------------------------------------------------- closing
    def close(self) -> None:
        """Land anything still flying, then close every link (idempotent)."""
        if self.report is None or self._stop.is_set() and not self.drones:
            return
        if any(d.active and (d.phase == AIRBORNE or d.streaming) for d in self.drones):
            self.land_all(reason="close() while flying")
        for t in self._landing_timers:
            t.join(timeout=5.0)
        self._stop.set()
        if self._watchdog is not None:
            self._watchdog.join(timeout=1.0)
        drones = self.drones
        for d in drones:
            d.sender.close()
            d.phase = CLOSED
        for worker in self._workers.values():
            worker.close()
        self._workers.clear()
        close_quietly([d.cf for d in drones])
        deadline = time.monotonic() + 3.0
        for t in self._closers:
            t.join(max(deadline - time.monotonic(), 0.0))
        self._closers.clear()
        self._drones = [None] * len(self.uris)
        if self._atexit is not None:
            atexit.unregister(self._atexit)
            self._atexit = None

    def _sleep(self, duration_s: float) -> None:
        self._stop.wait(duration_s)


def _register_exit_landing(link: CrazyflieSwarmLink) -> Callable[[], None]:
    ref = weakref.ref(link)

    def land_at_exit() -> None:
        live = ref()
        if live is not None:
            live.close()

    atexit.register(land_at_exit)
    return land_at_exit
