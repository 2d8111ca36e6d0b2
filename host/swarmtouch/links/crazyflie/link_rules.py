"""What every swarm link does the same way, in process or over link hosts: drone selection,
per-tick input checks, which drones land_all lands, how a lost drone is answered, reading."""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from swarmtouch.links.crazyflie.drone import AIRBORNE, LANDING, DroneCounters, Telemetry

logger = logging.getLogger("swarmtouch.links.crazyflie.swarm_link")


@dataclass(frozen=True)
class LinkLostEvent:
    """A drone's link was declared lost.

    Attributes
    ----------
    index, uri
        Which drone.
    reason
        Why: silence longer than the timeout, or cflib's own link error.
    silent_s
        How long nothing had arrived from it.
    """

    index: int
    uri: str
    reason: str
    silent_s: float


def _yaw_quaternion(yaw_deg: float) -> list[float]:
    half = math.radians(yaw_deg) / 2.0
    return [0.0, 0.0, math.sin(half), math.cos(half)]


class SwarmLinkRules:
    """Shared by :class:`CrazyflieSwarmLink` and :class:`HostedSwarmLink`; subclasses provide
    ``uris``, ``config``, ``report``, ``connect``, ``close``, ``drones``, ``land`` and ``_on_link_lost``."""

    uris: tuple[str, ...]
    config: Any
    _on_link_lost: Any

    def __enter__(self):  # noqa: ANN204 - returns the subclass
        if self.report is None:
            self.connect()
        return self

    def __exit__(self, exc_type: type | None, exc: BaseException | None, tb: object) -> None:
        if exc_type is not None:
            logger.warning("leaving the swarm link on %s: landing every drone",
                           exc_type.__name__)
        try:
            self.land_all(reason=f"exit ({exc_type.__name__})" if exc_type else "exit")
        finally:
            self.close()

    @staticmethod
    def _checked_uris(uris: Sequence[str]) -> tuple[str, ...]:
        if not uris:
            raise ValueError("give at least one URI")
        if len(set(uris)) != len(uris):
            raise ValueError(f"URIs must be distinct, got {list(uris)}")
        return tuple(uris)

    def send_tick(self, setpoints: dict[str, Any] | None = None,
                  extpos: dict[str, Any] | None = None) -> tuple[int, int]:
        """One tick's stream: ``send_setpoints(**setpoints)``, then ``send_extpos(**extpos)``.

        The same as the two calls, but a link may carry both together: link hosts get one Zenoh
        message per host per tick instead of two, and in-process senders wake once. Either may be
        None. Returns how many drones each was queued for.
        """
        posted_setpoints = self.send_setpoints(**setpoints) if setpoints is not None else 0
        posted_extpos = self.send_extpos(**extpos) if extpos is not None else 0
        return posted_setpoints, posted_extpos

    def _selected(self, indices: Sequence[int] | None) -> list[int]:
        if indices is None:
            return list(range(len(self.uris)))
        bad = [i for i in indices if not 0 <= i < len(self.uris)]
        if bad:
            raise ValueError(f"drone indices {bad} out of range 0..{len(self.uris) - 1}")
        return list(indices)

    def _setpoint_rows(self, positions_m, yaw_deg, velocities_mps, accelerations_mps2, indices):
        """Checked per-tick setpoint arrays: (selected indices, positions, yaw, velocities, accelerations)."""
        sel = self._selected(indices)
        pos = _rows(positions_m, len(sel), "positions_m")
        yaw = _per_drone(yaw_deg, len(sel), "yaw_deg")
        vel = None if velocities_mps is None else _rows(velocities_mps, len(sel), "velocities_mps")
        acc = None if accelerations_mps2 is None else _rows(accelerations_mps2, len(sel), "accelerations_mps2")
        return sel, pos, yaw, vel, acc

    def _extpos_rows(self, positions_m, quaternions_xyzw, indices):
        """Checked per-tick pose arrays: (selected indices, positions, quaternions or None)."""
        sel = self._selected(indices)
        pos = _rows(positions_m, len(sel), "positions_m")
        quat = None if quaternions_xyzw is None else _rows(quaternions_xyzw, len(sel), "quaternions_xyzw", width=4)
        return sel, pos, quat

    def land_all(self, *, wait: bool = True, reason: str = "") -> float:
        """Land every drone that is in the air or streaming; see :meth:`land`."""
        if reason:
            logger.warning("landing all drones: %s", reason)
        airborne = [d.index for d in self.drones if d.active and d.phase != LANDING and (
            d.phase == AIRBORNE or d.streaming or _telemetry_says_flying(d.telemetry()))]
        if not airborne:
            return 0.0
        return self.land(indices=airborne, wait=wait)

    def _react_to_loss(self, event: LinkLostEvent) -> None:
        if self.config.on_link_lost == "land_all":
            self.land_all(wait=False, reason=f"drone {event.index} lost ({event.reason})")
        if self._on_link_lost is not None:
            try:
                self._on_link_lost(event)
            except Exception:  # noqa: BLE001 - a failing user callback must not stop the watchdog
                logger.exception("on_link_lost callback failed")

    def counters(self) -> list[DroneCounters]:
        """Per-drone traffic counters of the connected drones."""
        return [d.counters() for d in self.drones]

    def telemetry(self) -> dict[int, Telemetry]:
        """Latest telemetry per connected drone index."""
        return {d.index: d.telemetry() for d in self.drones}


def _telemetry_says_flying(t: Telemetry) -> bool:
    return t.supervisor_bits is not None and bool(t.supervisor_bits & (1 << 4))


#: How long after a high-level takeoff or go_to's planned end its goal still bounds the firmware's
#: setpoint from above [s]: the drone lags its plan by about 1 / posCtlPid.zKp = 0.5 s.
HL_GOAL_SETTLE_S = 1.0


def note_high_level_goal(drone: Any, z_m: float, duration_s: float) -> None:
    """Remember a high-level takeoff's or go_to's goal height for the landing duration."""
    drone.hl_goal_z_m = float(z_m)
    drone.hl_goal_until_s = time.monotonic() + float(duration_s) + HL_GOAL_SETTLE_S


def landing_duration_s(measured_z_m: float, height_m: float, speed_mps: float, min_s: float,
                       plan_z_m: float = math.nan) -> float:
    """How long a high-level landing to ``height_m`` must take for the drone to reach the floor.

    The firmware plans the landing from its current setpoint, at rest, and stops the motors the
    moment the plan ends, wherever the drone is (``planner.c``: a finished landing is IDLE, and
    IDLE asks for motors off). Mid-takeoff the setpoint (at most the takeoff's goal,
    ``plan_z_m``) is well above the drone, which still climbs towards it: the drone first has to
    make up that gap, so it counts twice. The minimum covers the drone's lag behind a short plan
    (in the simulator's firmware PID a 1.0 s landing from 0.5 m ends 21 cm up, a 2.5 s one
    below 4 cm: ``tests/crazyflie/test_land_during_takeoff.py``).

    Parameters
    ----------
    measured_z_m : float
        The drone's height [m] (NaN: unknown, taken as 1 m).
    height_m, speed_mps, min_s : float
        The landing's target height [m], average speed [m/s] and shortest duration [s].
    plan_z_m : float
        Where the firmware's setpoint may be [m] (a high-level goal still being flown), or NaN.
    """
    z = measured_z_m if math.isfinite(measured_z_m) else 1.0
    distance = z - height_m
    if math.isfinite(plan_z_m) and plan_z_m > z:
        distance = (plan_z_m - height_m) + (plan_z_m - z)
    return max(distance / speed_mps, min_s)


def _check_positive(**values: float) -> None:
    for name, v in values.items():
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a positive number, got {v!r}")


def _rows(values: np.ndarray, n: int, name: str, width: int = 3) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.shape != (n, width):
        raise ValueError(f"{name} must have shape ({n}, {width}) (one row per drone), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = sorted(set(np.argwhere(~np.isfinite(arr))[:, 0].tolist()))
        raise ValueError(f"{name} has non-finite values in rows {bad}; nothing was sent")
    return arr


def _per_drone(value: np.ndarray | float | None, n: int, name: str) -> np.ndarray:
    if value is None:
        return np.zeros(n)
    arr = np.broadcast_to(np.asarray(value, dtype=float), (n,))
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} has non-finite values; nothing was sent")
    return arr
