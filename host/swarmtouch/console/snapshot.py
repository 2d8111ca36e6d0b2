"""One snapshot of a run for the console: plain JSON-ready data read from the runtime's tick state.

Called on the loop thread (by :class:`~swarmtouch.console.publisher.ConsolePublisher`) between
ticks, so it reads the runtime's state without locks; it only reads, and copies what it takes.
Measured: building one costs ~0.1 ms at 4 drones (bench/console_bench.py), 20 times a second.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from swarmtouch.console.glove_levels import levels_at, pattern_steps
from swarmtouch.links.glove_patterns import pattern_id


def _vec(values) -> list[float] | None:
    """A position as a rounded list, or None if any component is not finite."""
    if values is None:
        return None
    arr = np.asarray(values, float)
    if not np.all(np.isfinite(arr)):
        return None
    return [round(float(v), 4) for v in arr]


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


def _drones(runtime: Any, tracked: np.ndarray) -> list[dict[str, Any]]:
    links = {d.index: d for d in runtime.swarm.drones} if runtime.swarm is not None else {}
    goals = runtime._goals
    out = []
    for i, drone in enumerate(runtime.config.drones):
        link = links.get(i)
        vbat = link.telemetry().vbat_v if link is not None else None
        out.append({
            "pos_m": _vec(runtime._drone_pos[i]),
            "goal_m": _vec(goals[i]) if goals is not None else None,
            "tracked": bool(tracked[i]),
            "link": "up" if link is not None and link.active and not runtime._link_lost[i] else "down",
            "link_phase": link.phase if link is not None else "not connected",
            "vbat_v": _num(vbat),
            "active": bool(runtime._active[i]),
        })
    return out


def _glove(runtime: Any, now_s: float) -> dict[str, Any] | None:
    if runtime.config.glove is None:
        return None
    glove = runtime.glove
    state = glove.state.name.lower() if glove is not None and hasattr(glove, "state") else "not connected"
    sent = runtime._patterns_sent
    name, levels = "", [0] * 5
    if sent:
        # From the host's send time: the glove starts it one radio hop (~10-30 ms) later.
        t_sent, name = sent[-1]
        try:
            pattern = pattern_id(name)
        except ValueError:
            pattern = 0
        levels = list(levels_at(pattern_steps(pattern), (now_s - t_sent) * 1e3))
    return {"link": state, "pattern": name, "levels": levels}


def build(runtime: Any, now_s: float) -> dict[str, Any]:
    """The snapshot at run time ``now_s`` [s] (see the module doc for the thread it runs on)."""
    tracked = runtime._tracked()
    tick = runtime._last_tick
    hand = None
    if runtime._hand_pose is not None:
        hand = {"pos_m": _vec(runtime._hand_pose.pos_m),
                "vel_mps": _vec(tick.hand.vel_mps) if tick is not None else None,
                "tracked": bool(now_s - runtime._hand_seen_s <= runtime.config.loop.hand_lost_hold_s)}
    formation = None
    if tick is not None:
        f = tick.formation
        formation = {"stretch_pct": _num(f.deviation_pct), "shape": f.shape.value, "trend": f.trend.value}
    return {
        "type": "snapshot",
        "t_s": round(now_s, 3),
        "phase": runtime._phase.value,
        "phase_s": round(now_s - runtime._phase_started_s, 2),
        "guidance_s": round(now_s - runtime._guidance_started_s, 2) if math.isfinite(runtime._guidance_started_s) else None,
        "drones": _drones(runtime, tracked),
        "hand": hand,
        "hand_speed_mps": _num(np.linalg.norm(tick.hand.vel_mps)) if tick is not None else None,
        "formation": formation,
        "obstacles_m": {name: _vec(pos) for name, pos in runtime._obstacle_pos.items()},
        "glove": _glove(runtime, now_s),
        "faults": runtime._faults[-3:],
    }
