"""One snapshot of a run for the console: plain JSON-ready data from the runtime's public live state.

:func:`capture` runs on the loop thread (called by
:class:`~swarmtouch.console.publisher.ConsolePublisher` between ticks) and only takes
:meth:`Runtime.live_state <swarmtouch.runtime.runner.Runtime.live_state>`, a copy; no private
field of the runtime is read. :meth:`Capture.render` formats it on the server thread.
Formatting on the loop thread cost it 0.3 ms a snapshot, and up to 5 ms at p99 when other threads
took the GIL mid-way (bench/bench_console.py); a capture is a handful of array copies.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from swarmtouch.console.glove_levels import levels_at, pattern_steps
from swarmtouch.links.glove.patterns import pattern_id
from swarmtouch.runtime.live_state import LiveState
from swarmtouch.runtime.outcome import EndedBy, exit_code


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


class Capture:
    """The run at one tick, as the runtime's public :meth:`~swarmtouch.runtime.runner.Runtime.live_state`
    copied it on the loop thread (a few microseconds); :meth:`render` turns it into the snapshot
    on the server thread, so formatting never runs on the loop.

    Besides the copy it keeps the runtime for what is safe to read from any thread: its config,
    and the links' telemetry and state (``runtime.swarm``, ``runtime.glove``).
    """

    # A slotted class, not a frozen dataclass: built on the loop thread (a frozen dataclass's
    # __init__ sets each field through object.__setattr__).
    __slots__ = ("runtime", "state", "final")

    def __init__(self, runtime: Any, state: LiveState, final: bool = False) -> None:
        self.runtime, self.state = runtime, state
        self.final = final  # the run's last state (the loop has ended)

    @property
    def t_s(self) -> float:
        return self.state.t_s

    def render(self) -> dict[str, Any]:
        """The snapshot as plain data (any thread)."""
        return _render(self)


def capture(runtime: Any, now_s: float, *, final: bool = False) -> Capture:
    """Copy what a snapshot needs from ``runtime`` at run time ``now_s`` [s] (loop thread only)."""
    return Capture(runtime, runtime.live_state(now_s), final)


#: What the page says when the run is over, by ``ended_by`` (None: it never got to end).
OUTCOME_TEXT = {
    None: "run over",
    EndedBy.PLAN.value: "flew the plan; every drone landed on command",
    EndedBy.INTERRUPT.value: "stopped on request: every drone landed on command",
    EndedBy.FAULT.value: "a fault ended the flight (see the faults)",
    EndedBy.EMERGENCY_STOP.value: "emergency stop: motors cut",
    EndedBy.REFUSED.value: "refused: nothing flew (see the faults)",
}


def _rows(values: np.ndarray | None, n: int) -> list[list[float] | None]:
    """Each row of an (n, 3) array as a rounded list, None where not finite (one numpy call for all
    rows: per-row conversion was most of a snapshot's formatting time)."""
    if values is None:
        return [None] * n
    finite = np.isfinite(values).all(axis=1).tolist()
    return [row if ok else None for row, ok in zip(np.round(values, 4).tolist(), finite)]


def _drones(c: Capture) -> list[dict[str, Any]]:
    runtime, s = c.runtime, c.state
    links = {d.index: d for d in runtime.swarm.drones} if runtime.swarm is not None else {}
    n = len(runtime.config.drones)
    positions, goals = _rows(s.drone_pos_m, n), _rows(s.goals_m, n)
    out = []
    for i in range(n):
        link = links.get(i)
        vbat = link.telemetry().vbat_v if link is not None else None
        out.append({
            "pos_m": positions[i],
            "goal_m": goals[i],
            "tracked": bool(s.tracked[i]),
            "link": "up" if link is not None and link.active and not s.link_lost[i] else "down",
            "link_phase": link.phase if link is not None else "not connected",
            "vbat_v": _num(vbat),
            "active": bool(s.active[i]),
        })
    return out


def _glove(c: Capture) -> dict[str, Any] | None:
    runtime, s = c.runtime, c.state
    if runtime.config.glove is None:
        return None
    glove = runtime.glove
    state = glove.state.name.lower() if glove is not None and hasattr(glove, "state") else "not connected"
    name, levels, stopped = "", [0] * 5, False
    recent = s.recent_patterns[-2:]
    if recent:
        # From the host's send time: the glove starts it one radio hop (~10-30 ms) later.
        t_sent, name = recent[-1]
        try:
            pattern = pattern_id(name)
        except ValueError:
            pattern = 0
        # Custom slots (id >= 32) play the steps the glove config's pattern file gave them.
        custom = {p.pattern_id: p.steps for p in getattr(runtime.config.glove.link, "custom_patterns", ())}
        levels = list(levels_at(pattern_steps(pattern, custom), (s.t_s - t_sent) * 1e3))
        if name == "none" and len(recent) > 1:  # a stop: name what it stopped
            name, stopped = recent[0][1], True
    return {"link": state, "pattern": name, "stopped": stopped, "levels": levels}


def _outcome(c: Capture) -> dict[str, Any] | None:
    """How the run ended, in the run's last snapshot (None before)."""
    s = c.state
    if not c.final:
        return None
    code = exit_code(EndedBy(s.ended_by) if s.ended_by else None, s.completed)
    return {"ended_by": s.ended_by, "completed": s.completed, "exit_code": int(code),
            "text": OUTCOME_TEXT.get(s.ended_by, "run over")}


def _render(c: Capture) -> dict[str, Any]:
    s = c.state
    hand = None
    if s.hand_pos_m is not None:
        hand = {"pos_m": _vec(s.hand_pos_m), "vel_mps": _vec(s.hand_vel_mps), "tracked": bool(s.hand_tracked)}
    formation = None
    if s.formation is not None:
        formation = {"stretch_pct": _num(s.formation[0]), "shape": s.formation[1], "trend": s.formation[2]}
    return {
        "type": "snapshot",
        "t_s": round(s.t_s, 3),
        "phase": s.phase,
        "phase_s": round(s.t_s - s.phase_started_s, 2),
        "guidance_s": round(s.t_s - s.guidance_started_s, 2) if math.isfinite(s.guidance_started_s) else None,
        "drones": _drones(c),
        "hand": hand,
        "hand_speed_mps": _num(math.hypot(*s.hand_vel_mps)) if s.hand_vel_mps is not None else None,
        "formation": formation,
        "obstacles_m": {name: _vec(pos) for name, pos in s.obstacles_m.items()},
        "glove": _glove(c),
        "faults": list(s.recent_faults[-3:]),
        "outcome": _outcome(c),
    }


def build(runtime: Any, now_s: float, *, final: bool = False) -> dict[str, Any]:
    """The snapshot at run time ``now_s`` [s], captured and rendered at once (tests, one thread)."""
    return capture(runtime, now_s, final=final).render()
