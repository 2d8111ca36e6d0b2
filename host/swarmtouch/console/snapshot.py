"""One snapshot of a run for the console: plain JSON-ready data read from the runtime's tick state.

:func:`capture` runs on the loop thread (called by
:class:`~swarmtouch.console.publisher.ConsolePublisher` between ticks, so it reads the runtime's
state without locks) and only copies; :meth:`Capture.render` formats it on the server thread.
Formatting on the loop thread cost it 0.3 ms a snapshot, and up to 5 ms at p99 when other threads
took the GIL mid-way (bench/bench_console.py); a capture is a handful of array copies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from swarmtouch.console.glove_levels import levels_at, pattern_steps
from swarmtouch.links.glove.patterns import pattern_id


def _vec(values) -> list[float] | None:
    """A position as a rounded list, or None if any component is not finite."""
    # Plain floats, not numpy: numpy's per-call overhead on 3-vectors was most of a snapshot's cost.
    if values is None:
        return None
    vals = values.tolist() if hasattr(values, "tolist") else list(values)
    if not all(math.isfinite(v) for v in vals):
        return None
    return [round(v, 4) for v in vals]


def _num(value) -> float | None:
    return round(float(value), 4) if value is not None and math.isfinite(float(value)) else None


def static_layout(runtime: Any) -> dict[str, Any]:
    """What does not change during a run: names, links, geofence, thresholds."""
    cfg = runtime.config
    names = [d.name for d in cfg.drones]
    index = {name: i for i, name in enumerate(names)}
    links = [[index.get(link.parent, -1), index[link.child]] for link in cfg.formation.links if link.child in index]
    safety = cfg.controller.safety
    classifier = cfg.controller.classifier
    return {
        "name": cfg.name,
        "drones": names,
        "links": links,  # [parent, child]; parent -1 = the hand
        "geofence_min_m": list(safety.geofence_min_m),
        "geofence_max_m": list(safety.geofence_max_m),
        "contracted_below_pct": classifier.contracted_below_pct,
        "extended_above_pct": classifier.extended_above_pct,
        "obstacles": [{"name": o.name, "body": o.body, "center_m": list(o.center_m) if o.center_m else None,
                       "radius_m": o.radius_m, "height_m": o.height_m} for o in cfg.obstacles],
    }


@dataclass(frozen=True)
class Capture:
    """The loop's state at one tick, copied on the loop thread (a few microseconds); :meth:`render`
    turns it into the snapshot on the server thread, so formatting never runs on the loop.

    It holds copies of the arrays the loop rewrites, the values of its scalars, and references
    only to objects the loop replaces rather than changes (the hand pose) or that are safe to
    read from any thread (the links' telemetry and state).
    """

    runtime: Any
    t_s: float
    phase: str
    phase_started_s: float
    guidance_started_s: float
    drone_pos_m: np.ndarray
    goals_m: np.ndarray | None
    tracked: np.ndarray
    active: np.ndarray
    link_lost: np.ndarray
    hand_pos_m: Any
    hand_tracked: bool
    hand_vel_mps: list | None
    formation: tuple | None  # (deviation_pct, shape, trend)
    obstacles_m: dict
    last_patterns: list  # the last two (t_s, name) sent: "none" (a stop) after a pattern names both
    faults: list

    def render(self) -> dict[str, Any]:
        """The snapshot as plain data (any thread)."""
        return _render(self)


def capture(runtime: Any, now_s: float) -> Capture:
    """Copy what a snapshot needs from ``runtime`` at run time ``now_s`` [s] (loop thread only)."""
    tick = runtime._last_tick
    pose = runtime._hand_pose
    f = tick.formation if tick is not None else None
    return Capture(
        runtime=runtime, t_s=now_s, phase=runtime._phase.value, phase_started_s=runtime._phase_started_s,
        guidance_started_s=runtime._guidance_started_s, drone_pos_m=runtime._drone_pos.copy(),
        goals_m=None if runtime._goals is None else runtime._goals.copy(), tracked=runtime._tracked(),
        active=runtime._active.copy(), link_lost=runtime._link_lost.copy(),
        hand_pos_m=None if pose is None else pose.pos_m,
        hand_tracked=runtime.core.hand_tracked(now_s),  # the runtime's one hand rule
        hand_vel_mps=tick.hand.vel_mps.tolist() if tick is not None else None,
        formation=(f.deviation_pct, f.shape.value, f.trend.value) if f is not None else None,
        obstacles_m=dict(runtime._obstacle_pos),
        last_patterns=runtime._patterns_sent[-2:],
        faults=runtime._faults[-3:])


def _drones(c: Capture) -> list[dict[str, Any]]:
    runtime = c.runtime
    links = {d.index: d for d in runtime.swarm.drones} if runtime.swarm is not None else {}
    out = []
    for i in range(len(runtime.config.drones)):
        link = links.get(i)
        vbat = link.telemetry().vbat_v if link is not None else None
        out.append({
            "pos_m": _vec(c.drone_pos_m[i]),
            "goal_m": _vec(c.goals_m[i]) if c.goals_m is not None else None,
            "tracked": bool(c.tracked[i]),
            "link": "up" if link is not None and link.active and not c.link_lost[i] else "down",
            "link_phase": link.phase if link is not None else "not connected",
            "vbat_v": _num(vbat),
            "active": bool(c.active[i]),
        })
    return out


def _glove(c: Capture) -> dict[str, Any] | None:
    runtime = c.runtime
    if runtime.config.glove is None:
        return None
    glove = runtime.glove
    state = glove.state.name.lower() if glove is not None and hasattr(glove, "state") else "not connected"
    name, levels, stopped = "", [0] * 5, False
    if c.last_patterns:
        # From the host's send time: the glove starts it one radio hop (~10-30 ms) later.
        t_sent, name = c.last_patterns[-1]
        try:
            pattern = pattern_id(name)
        except ValueError:
            pattern = 0
        levels = list(levels_at(pattern_steps(pattern), (c.t_s - t_sent) * 1e3))
        if name == "none" and len(c.last_patterns) > 1:  # a stop: name what it stopped
            name, stopped = c.last_patterns[0][1], True
    return {"link": state, "pattern": name, "stopped": stopped, "levels": levels}


def _render(c: Capture) -> dict[str, Any]:
    hand = None
    if c.hand_pos_m is not None:
        hand = {"pos_m": _vec(c.hand_pos_m), "vel_mps": _vec(c.hand_vel_mps), "tracked": bool(c.hand_tracked)}
    formation = None
    if c.formation is not None:
        formation = {"stretch_pct": _num(c.formation[0]), "shape": c.formation[1], "trend": c.formation[2]}
    return {
        "type": "snapshot",
        "t_s": round(c.t_s, 3),
        "phase": c.phase,
        "phase_s": round(c.t_s - c.phase_started_s, 2),
        "guidance_s": round(c.t_s - c.guidance_started_s, 2) if math.isfinite(c.guidance_started_s) else None,
        "drones": _drones(c),
        "hand": hand,
        "hand_speed_mps": _num(math.hypot(*c.hand_vel_mps)) if c.hand_vel_mps is not None else None,
        "formation": formation,
        "obstacles_m": {name: _vec(pos) for name, pos in c.obstacles_m.items()},
        "glove": _glove(c),
        "faults": c.faults,
    }


def build(runtime: Any, now_s: float) -> dict[str, Any]:
    """The snapshot at run time ``now_s`` [s], captured and rendered at once (tests, one thread)."""
    return capture(runtime, now_s).render()
