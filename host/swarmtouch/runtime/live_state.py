"""What a live view (the operator console) may read of a running run: one frozen copy per call.

:meth:`swarmtouch.runtime.runner.Runtime.live_state` makes it on the loop thread (from a
``publishers=`` hook, between ticks), so it needs no lock; afterwards any thread may read it,
because it holds copies of everything the loop rewrites. Viewers read this, never the
runtime's private fields, so the runtime's insides can change without breaking them.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

#: How many of the latest patterns and faults a live state carries (copied at up to 20 Hz).
RECENT = 8


class LiveState(NamedTuple):
    """The run at one instant (run clock: seconds since the run started).

    Attributes
    ----------
    t_s : float
        When it was taken [s].
    phase : str
        ``preflight``, ``takeoff``, ``guidance``, ``hold``, ``landing`` or ``done``.
    phase_started_s, guidance_started_s : float
        When the phase began, when guidance began (``inf`` before it did) [s].
    drone_pos_m : ndarray, shape (n, 3)
        Measured positions (NaN rows: never seen).
    goals_m : ndarray or None
        The goals being flown (None outside guidance and hold).
    tracked, active, link_lost : ndarray of bool, shape (n,)
        Seen by the motion capture lately; still flying with the formation; link lost.
    hand_pos_m : tuple or None
        The hand's last measured position.
    hand_tracked : bool
        Seen within ``loop.hand_lost_hold_s``.
    hand_vel_mps : tuple or None
        The controller's hand velocity this tick (None when no guidance tick ran).
    formation : tuple or None
        ``(deviation_pct, shape, trend)`` of this tick's formation metric.
    obstacles_m : dict
        Obstacle body -> last measured position.
    recent_patterns : tuple
        ``(t_s, name)`` of the last :data:`RECENT` patterns sent to the glove (``none``: a stop).
    recent_faults : tuple of str
        The last :data:`RECENT` fault lines.
    ended_by : str or None
        What is ending (or ended) the run (:class:`~swarmtouch.runtime.outcome.EndedBy` value).
    completed : bool
        Flew its plan and landed every drone on command (final once the run is over).

    A named tuple, not a frozen dataclass: as immutable, and built in 0.5 us instead of 2.5 us
    on the loop thread (bench/bench_console.py --micro).
    """

    t_s: float
    phase: str
    phase_started_s: float
    guidance_started_s: float
    drone_pos_m: np.ndarray
    goals_m: np.ndarray | None
    tracked: np.ndarray
    active: np.ndarray
    link_lost: np.ndarray
    hand_pos_m: tuple | None
    hand_tracked: bool
    hand_vel_mps: tuple | None
    formation: tuple | None
    obstacles_m: dict
    recent_patterns: tuple
    recent_faults: tuple
    ended_by: str | None
    completed: bool


def machine_state(m, now_s: float) -> LiveState:
    """The phase machine ``m`` (:class:`~swarmtouch.runtime.core.PhaseMachine`) at ``now_s``, copied."""
    # Positional and with one tolist() per vector: this runs on the loop thread up to 20 times a second.
    tick, pose, goals, ended_by = m.last_tick, m.hand_pose, m.goals, m.ended_by
    f = tick.formation if tick is not None else None
    return LiveState(
        now_s, m.phase.value, m.phase_started_s, m.guidance_started_s, m.drone_pos.copy(),
        None if goals is None else goals.copy(), m.tracked(now_s), m.active.copy(), m.link_lost.copy(),
        None if pose is None else tuple(np.asarray(pose.pos_m, dtype=float).tolist()),
        m.hand_tracked(now_s),  # the runtime's one hand rule (core/hand.py)
        tuple(tick.hand.vel_mps.tolist()) if tick is not None else None,
        (f.deviation_pct, f.shape.value, f.trend.value) if f is not None else None,
        dict(m.obstacle_pos), tuple(m.patterns_sent[-RECENT:]), tuple(m.faults[-RECENT:]),
        ended_by.value if ended_by is not None else None, m.completed)
