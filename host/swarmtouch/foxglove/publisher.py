"""What the runtime hands the Foxglove channels: the scene builder for its run, each tick's
:class:`~swarmtouch.foxglove.scene.TickExtra`, and (with ``--foxglove``) the live server.

The runtime calls :meth:`FoxglovePublisher.extra` once per tick: it copies a few small arrays
(at 4 drones +1 us median, +0.02 ms p99 over queueing the tick alone: bench/bench_foxglove.py);
every message is built and encoded on the
run log's writer thread, never in the loop.
"""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any, Callable

import numpy as np

from swarmtouch.foxglove.scene import SceneBuilder, TickExtra

#: Battery and link state are read from the swarm link every this many ticks (10 Hz at 80 Hz):
#: cflib's telemetry arrives at 20 Hz by default, and each read takes a lock per drone.
STATE_EVERY_TICKS = 8


#: Up to this many drones ``/scene`` is sent every tick; above, at :data:`LARGE_SWARM_SCENE_HZ`.
FULL_RATE_SCENE_MAX_DRONES = 16
#: ``/scene``'s rate for larger swarms [Hz]. Building the SceneUpdate is most of the Foxglove
#: channels' cost (0.64 ms a tick at 50 drones, about 5 % of a core at 80 Hz, on the run log's
#: writer thread that shares the loop's GIL: bench/bench_foxglove.py --sizes 4,50); 20 Hz is
#: still smooth in the 3D panel. ``/tf``, the poses, ``/drones/state``, ``/formation``,
#: ``ticks.csv`` and ``/swarmtouch/tick`` stay at the tick rate.
LARGE_SWARM_SCENE_HZ = 20.0


def scene_every_ticks(n_drones: int, rate_hz: float) -> int:
    """Every how many ticks ``/scene`` is sent for a swarm of ``n_drones`` at ``rate_hz``."""
    if n_drones <= FULL_RATE_SCENE_MAX_DRONES:
        return 1
    return max(1, round(rate_hz / LARGE_SWARM_SCENE_HZ))


def scene_for(config: Any, columns: list[str]) -> SceneBuilder:
    """The scene builder for a :class:`~swarmtouch.runtime.config.RuntimeConfig`."""
    formation = config.formation
    safety = config.controller.safety
    return SceneBuilder(columns, formation.drones, [(link.child, link.parent) for link in formation.links],
                        (safety.geofence_min_m, safety.geofence_max_m), config.obstacles,
                        scene_every_ticks=scene_every_ticks(len(formation.drones), config.loop.rate_hz))


def resolved_config(config: Any) -> str:
    """The config as the run uses it, every default filled in (JSON; its TOML text left out)."""
    resolved = {k: v for k, v in dataclasses.asdict(config).items() if k != "text"}
    return json.dumps(resolved, default=str, indent=1)


class FoxglovePublisher:
    """Per-tick extras for the Foxglove channels, and the live server when asked for.

    Parameters
    ----------
    n_drones : int
    live : (host, port) or None
        Serve the channels over WebSocket there (``swarmtouch run/demo --foxglove``).
    """

    def __init__(self, n_drones: int, live: tuple[str, int] | None = None) -> None:
        self._n = n_drones
        self._live_at = live
        self._ticks = 0
        self._no_vbat = (math.nan,) * n_drones
        self._link = ["unknown"] * n_drones
        self.server = None

    def start(self, log: Any, *, on_land: Callable[[], str], on_emergency_stop: Callable[[], str]) -> str | None:
        """Start the live server (if asked for) and feed it from ``log``'s writer thread; returns
        the line telling the user where to connect (None without a server)."""
        if self._live_at is None:
            return None
        from swarmtouch.foxglove.live import LiveServer

        host, port = self._live_at
        self.server = LiveServer(host, port, on_land=on_land, on_emergency_stop=on_emergency_stop)
        self._log = log
        log.live = self.server
        return f"  Foxglove: Open connection -> ws://{host}:{self.server.port} (services /land_all, /emergency_stop)"

    def extra(self, swarm: Any, drone_quat: np.ndarray, hand_pose: Any, obstacle_pos: dict,
              link_lost: np.ndarray, vbat_v: np.ndarray | None = None) -> TickExtra:
        """This tick's extras (copies: the loop goes on changing its arrays). ``vbat_v`` is the
        runtime's own newest battery reading per drone [V] (the loop reads the links' telemetry
        once, for the battery watch; this does not read it again)."""
        if self._ticks % STATE_EVERY_TICKS == 0 and swarm is not None:
            self._read_phases(swarm, link_lost)
        self._ticks += 1
        quat = getattr(hand_pose, "quat_xyzw", None) if hand_pose is not None else None
        vbat = self._no_vbat if vbat_v is None else tuple(vbat_v.tolist())
        return TickExtra(drone_quat.tolist(), None if quat is None else tuple(quat), dict(obstacle_pos),
                         tuple(self._link), vbat)

    def _read_phases(self, swarm: Any, link_lost: np.ndarray) -> None:
        drones = getattr(swarm, "drones", None) or []
        for d in drones:
            i = getattr(d, "index", None)
            if i is not None and 0 <= i < self._n:
                self._link[i] = str(getattr(d, "phase", "unknown"))
        for i in np.flatnonzero(link_lost).tolist():
            self._link[i] = "lost"

    def close(self) -> None:
        """Stop the live server (the run log goes on writing run.mcap alone)."""
        if self.server is not None:
            self._log.live = None
            self.server.close()
            self.server = None
