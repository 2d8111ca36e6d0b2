""":class:`SimulatedSwarm`: N simulated Crazyflies that real cflib connects to over UDP.

Two clocks:

``clock="realtime"`` (default)
    A thread advances the physics with the wall clock (times ``speed``), so cflib scripts that
    sleep, like ``PositionHlCommander``, fly as they would with real drones.
``clock="lockstep"``
    Nothing moves until the caller runs :meth:`SimulatedSwarm.advance`; log data is produced in
    simulated time. Packets are still answered at once, so cflib connects without stepping.
    Tests use it for fast, repeatable runs.

Thread safety: every public method may be called from any thread.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from typing import Callable

import numpy as np

from swarmtouch_sim.swarm import crtp
from swarmtouch_sim.swarm.config import SwarmConfig
from swarmtouch_sim.swarm.firmware import DroneFirmware
from swarmtouch_sim.swarm.model import CollisionEvent, SwarmModel
from swarmtouch_sim.swarm.planner import STATE_NAMES
from swarmtouch_sim.swarm.state import DroneState, SwarmState
from swarmtouch_sim.swarm.udp import UdpFrontEnd

logger = logging.getLogger(__name__)

CLOCKS = ("realtime", "lockstep")
#: How far the realtime loop may fall behind before it gives up catching up (and says so).
_MAX_LAG_S = 0.25


@dataclasses.dataclass(frozen=True)
class DroneCounters:
    """What one simulated drone has received and sent."""

    datagrams_received: int
    dropped_while_silent: int
    setpoints_received: int
    extpos_received: int
    high_level_commands: int
    unknown_packets: int
    malformed_packets: int
    replies_sent: int
    log_packets_sent: int
    param_writes: int
    rx_by_port: dict[str, int]


class SimulatedSwarm:
    """A swarm of simulated Crazyflies behind real UDP sockets.

    Parameters
    ----------
    config
        The swarm; ``SwarmConfig(n_drones=..., base_port=0)`` picks free ports.
    clock
        ``"realtime"`` or ``"lockstep"`` (see the module docstring).
    speed
        Simulated seconds per wall-clock second in realtime mode.

    Examples
    --------
    >>> with SimulatedSwarm(SwarmConfig(n_drones=4, base_port=0), clock="lockstep") as swarm:
    ...     uris = swarm.uris            # give these to cflib
    ...     swarm.advance(1.0)
    ...     swarm.states().pos_m.shape
    (4, 3)
    """

    def __init__(self, config: SwarmConfig | None = None, *, clock: str = "realtime",
                 speed: float = 1.0) -> None:
        if clock not in CLOCKS:
            raise ValueError(f"clock must be one of {CLOCKS}, got {clock!r}")
        if speed <= 0:
            raise ValueError(f"speed must be positive, got {speed}")
        self.config = config or SwarmConfig()
        self.clock = clock
        self.speed = speed
        self._lock = threading.RLock()
        self._model = SwarmModel(self.config)
        n = self.config.n_drones
        self._firmware = [DroneFirmware(i, self._model) for i in range(n)]
        self._responding = np.ones(n, dtype=bool)
        # Plain lists: incremented per datagram (16 000 a second at 100 drones), where a numpy
        # element update costs several times a list's.
        self._datagrams = [0] * n
        self._dropped = [0] * n
        # Per drone, when its earliest started log block falls due: the control tick asks only
        # the drones that have something due (at 100 drones, asking all 100 every 10 ms was
        # 5 % of the simulator's CPU).
        self._log_due_ms = np.full(n, np.inf)
        self._front = UdpFrontEnd(self.config.host, self.config.base_port, n, self._on_datagram)
        self.base_port = self._front.base_port
        self.uris: tuple[str, ...] = tuple(f"udp://{self.config.host}:{self.base_port + i}"
                                           for i in range(n))
        self._listeners: list[list] = []  # [callback, period_s, next_due_s]
        self._stop = threading.Event()
        self._physics: threading.Thread | None = None
        self._started = False
        self.overruns = 0

    # --------------------------------------------------------------------------- lifecycle
    def start(self) -> "SimulatedSwarm":
        """Open the sockets for traffic and, in realtime mode, start the physics thread."""
        if self._started:
            return self
        self._started = True
        self._front.start()
        if self.clock == "realtime":
            self._physics = threading.Thread(target=self._run_realtime, name="swarm-sim-physics",
                                             daemon=True)
            self._physics.start()
        return self

    def close(self) -> None:
        """Stop the threads and release the ports."""
        self._stop.set()
        if self._physics is not None:
            self._physics.join(timeout=2.0)
        self._front.close()

    def __enter__(self) -> "SimulatedSwarm":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------------------- time
    @property
    def time_s(self) -> float:
        """Simulated time since start."""
        return self._model.t_s

    @property
    def physics_dt_s(self) -> float:
        """Length of one physics step."""
        return self._model.dt_s

    def advance(self, duration_s: float) -> None:
        """Lockstep only: advance simulated time by ``duration_s`` (rounded to whole steps)."""
        if self.clock != "lockstep":
            raise RuntimeError("advance() drives a lockstep simulator; this one runs in real time")
        self.step(int(round(duration_s / self._model.dt_s)))

    def step(self, n_steps: int = 1) -> None:
        """Lockstep only: advance by ``n_steps`` physics steps, sending log data as it falls due."""
        if self.clock != "lockstep":
            raise RuntimeError("step() drives a lockstep simulator; this one runs in real time")
        for _ in range(n_steps):
            self._step_once()

    def run_until(self, predicate: Callable[[SwarmState], bool], timeout_s: float) -> bool:
        """Lockstep only: step until ``predicate(states())`` holds or ``timeout_s`` simulated."""
        steps = int(round(timeout_s / self._model.dt_s))
        for _ in range(steps):
            if predicate(self.states()):
                return True
            self._step_once()
        return predicate(self.states())

    def _step_once(self) -> None:
        with self._lock:
            if self._model.is_control_boundary():
                # Log blocks are sampled on the 10 ms control grid, as the firmware's log task.
                due = np.flatnonzero(self._log_due_ms <= self._model.t_s * 1000.0 + 1e-6)
                for i in due.tolist():
                    if self._responding[i] and self._front.has_peer(i):
                        fw = self._firmware[i]
                        packets = fw.due_log_packets()
                        if packets:
                            self._front.send(i, packets)
                        self._log_due_ms[i] = fw.log.next_due_ms()
            self._model.step()
            if self._listeners:
                self._notify_listeners()

    def _notify_listeners(self) -> None:
        now = self._model.t_s
        due = [entry for entry in self._listeners if now + 1e-9 >= entry[2]]
        if not due:
            return
        state = self.states()
        for entry in due:
            entry[2] += entry[1]
            if entry[2] <= now:
                entry[2] = now + entry[1]
            try:
                entry[0](state)
            except Exception:  # noqa: BLE001 - a listener's bug must not stop the physics
                logger.exception("state listener %r failed", entry[0])

    def add_state_listener(self, callback: Callable[[SwarmState], None],
                           period_s: float) -> Callable[[], None]:
        """Call ``callback(states())`` every ``period_s`` of simulated time.

        It runs on the physics thread (in lockstep: inside :meth:`advance`), at exact simulated
        times, so keep it short. A simulated motion-capture system samples the truth this way.

        Returns
        -------
        Callable[[], None]
            Call it to remove the listener.
        """
        if not period_s > 0:
            raise ValueError(f"period_s must be positive, got {period_s}")
        with self._lock:
            entry = [callback, float(period_s), self._model.t_s + period_s]
            self._listeners.append(entry)

        def remove() -> None:
            with self._lock:
                if entry in self._listeners:
                    self._listeners.remove(entry)
        return remove

    def _run_realtime(self) -> None:
        dt = self._model.dt_s
        wall0 = time.monotonic()
        sim0 = self._model.t_s
        while not self._stop.is_set():
            target = sim0 + (time.monotonic() - wall0) * self.speed
            if target - self._model.t_s > _MAX_LAG_S:
                self.overruns += 1
                logger.warning("swarm simulator fell %.0f ms behind real time; skipping ahead",
                               (target - self._model.t_s) * 1000)
                wall0, sim0 = time.monotonic(), self._model.t_s
                continue
            while self._model.t_s + dt <= target + 1e-9:
                self._step_once()
            next_wall = wall0 + (self._model.t_s + dt - sim0) / self.speed
            delay = next_wall - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)

    # ----------------------------------------------------------------------------- network
    def _on_datagram(self, i: int, raw: bytes) -> list[bytes]:
        with self._lock:
            self._datagrams[i] += 1
            if not self._responding[i]:
                self._dropped[i] += 1
                return []
            fw = self._firmware[i]
            replies = fw.handle(raw)
            if raw and (raw[0] >> 4) & 0x0F == crtp.PORT_LOG:
                self._log_due_ms[i] = fw.log.next_due_ms()
            return replies

    def inject(self, i: int, raw: bytes) -> list[bytes]:
        """Process a datagram for drone ``i`` as if it had arrived over UDP; returns the replies.

        For deterministic tests of the protocol and the dynamics without sockets.
        """
        return self._on_datagram(i, raw)

    def set_responding(self, i: int, responding: bool) -> None:
        """Make drone ``i`` ignore (or answer again) its link, like a radio out of range.

        The drone keeps flying on whatever it last received; its firmware's watchdog acts.
        """
        with self._lock:
            self._responding[i] = responding

    def reboot(self, i: int) -> None:
        """Power-cycle drone ``i``'s firmware (clears an emergency-stop lock)."""
        with self._lock:
            self._model.reboot(i)
            self._firmware[i] = DroneFirmware(i, self._model)
            self._log_due_ms[i] = np.inf

    # ------------------------------------------------------------------------------ state
    def states(self) -> SwarmState:
        """True state of every drone now (a consistent snapshot)."""
        with self._lock:
            m = self._model
            rpy = np.radians(m.att_deg)
            rpy[:, 1] = -rpy[:, 1]
            return SwarmState(
                t_s=m.t_s, uris=self.uris, pos_m=m.body.pos_m.copy(), vel_mps=m.body.vel_mps.copy(),
                acc_mps2=m.body.acc_mps2.copy(), rpy_rad=rpy, quat_xyzw=m.quaternion_xyzw(),
                est_pos_m=m.est_pos_m.copy(), thrust_n=m.body.thrust_n.copy(),
                thrust_cmd_pwm=m.thrust_cmd_pwm.copy(), vbat_v=m.vbat_v.copy(),
                armed=m.armed.copy(), motors_on=m.motors_on.copy(), flying=m.flying.copy(),
                on_ground=m.body.on_ground.copy(), crashed=m.crashed.copy(),
                tumbled=m.tumbled.copy(), locked=m.locked.copy(),
                in_collision=m.in_collision.copy(), levelled=m.levelled.copy(),
                shut_down=m.shut_down.copy(),
                high_level_state=tuple(STATE_NAMES[int(s)] for s in m.planner.state),
                responding=self._responding.copy(), collision_count=m.collision_count.copy(),
                min_distance_m=m.min_distance_m.copy())

    def state(self, i: int) -> DroneState:
        """True state of drone ``i`` now."""
        return self.states().drone(i)

    def body_poses(self, names: tuple[str, ...] | None = None
                   ) -> dict[str, tuple[tuple[float, float, float], tuple[float, float, float, float]]]:
        """True poses keyed by rigid-body name, as a motion-capture scene's body feed wants them.

        Parameters
        ----------
        names
            One name per drone; default ``cf1, cf2, ...``.

        Returns
        -------
        dict
            ``{name: (pos_m, quat_xyzw)}`` with plain float tuples (z up, metres).
        """
        # The fake Motive server asks for this every frame: read the two arrays it needs, not a
        # whole snapshot, and convert each with one tolist() (4.5 % of the simulator's CPU at
        # 100 drones went to converting element by element).
        with self._lock:
            pos = self._model.body.pos_m.tolist()
            quat = self._model.quaternion_xyzw().tolist()
        n = len(pos)
        names = names or tuple(f"cf{i + 1}" for i in range(n))
        if len(names) != n:
            raise ValueError(f"{len(names)} names for {n} drones")
        return {name: (tuple(p), tuple(q)) for name, p, q in zip(names, pos, quat)}

    def collision_events(self) -> list[CollisionEvent]:
        """Every approach closer than the collision distance so far."""
        with self._lock:
            return list(self._model.collision_events)

    def param(self, i: int, name: str) -> float:
        """Current value of parameter ``name`` (``group.name``) on drone ``i``."""
        with self._lock:
            return self._firmware[i].params.value(name)

    def counters(self, i: int) -> DroneCounters:
        """Traffic counters of drone ``i``."""
        with self._lock:
            fw = self._firmware[i]
            return DroneCounters(
                datagrams_received=int(self._datagrams[i]),
                dropped_while_silent=int(self._dropped[i]),
                setpoints_received=fw.setpoints_received, extpos_received=fw.extpos_received,
                high_level_commands=fw.high_level_commands, unknown_packets=fw.unknown_packets,
                malformed_packets=fw.malformed_packets, replies_sent=fw.replies_sent,
                log_packets_sent=fw.log.data_packets_sent, param_writes=fw.params.writes,
                rx_by_port=dict(fw.rx_by_port))

    def set_battery_charge(self, i: int, charge: float) -> None:
        """Set drone ``i``'s state of charge (0..1), e.g. to test low-battery handling."""
        with self._lock:
            self._model.batteries.charge[i] = min(max(charge, 0.0), 1.0)
