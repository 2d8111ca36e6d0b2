"""The per-tick record of a run: which columns, in which order, filled from one tick's state.

Column names carry their units (``_m``, ``_mps``, ``_ms``) so a CSV is readable on its own:

- ``t_s``, ``phase``;
- ``hand_x_m`` .. ``hand_z_m`` (measured), ``hand_tracked``, ``hand_vx_mps`` .. (estimated);
- per link ``imp_<child>_<parent>_{x,y,z}_m`` (the impedance term x_imp);
- per drone ``goal_<name>_{x,y,z}_m``, ``pos_<name>_{x,y,z}_m`` (measured), ``flags_<name>``
  (safety bits), ``obstacle_<name>`` (the obstacle that moved its goal, or empty) and
  ``obstacle_push_<name>_m`` (by how much);
- ``metric_m``, ``deviation_pct``, ``shape``, ``trend``, ``side``, ``pattern`` (sent this tick, by name);
- ``latency_ms`` (mocap arrival to last setpoint sent), ``period_ms``, ``overrun``;
- per drone ``vbat_<name>_v`` (``pm.vbat``, read at 10 Hz) and ``supervisor_<name>`` (the
  ``supervisor.info`` bits, empty before the first reading).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from swarmtouch.controller.formation_controller import ControllerTick
from swarmtouch.controller.formation import Formation

AXES = ("x", "y", "z")
NAN3 = (math.nan, math.nan, math.nan)


def link_name(child: str, parent: str) -> str:
    return f"{child}_{parent}"


def columns(formation: Formation) -> list[str]:
    """Tick columns for ``formation``."""
    cols = ["t_s", "phase"]
    cols += [f"hand_{a}_m" for a in AXES] + ["hand_tracked"] + [f"hand_v{a}_mps" for a in AXES]
    for link in formation.links:
        cols += [f"imp_{link_name(link.child, link.parent)}_{a}_m" for a in AXES]
    for name in formation.drones:
        cols += [f"goal_{name}_{a}_m" for a in AXES]
    for name in formation.drones:
        cols += [f"pos_{name}_{a}_m" for a in AXES]
    cols += [f"flags_{name}" for name in formation.drones]
    cols += [f"obstacle_{name}" for name in formation.drones]
    cols += [f"obstacle_push_{name}_m" for name in formation.drones]
    cols += ["metric_m", "deviation_pct", "shape", "trend", "side", "pattern", "latency_ms", "period_ms", "overrun"]
    cols += [f"vbat_{name}_v" for name in formation.drones] + [f"supervisor_{name}" for name in formation.drones]
    return cols


@dataclass
class TickState:
    """What one tick of the runtime knew and did (the inputs of :func:`row`).

    The phase machine fills it (:attr:`swarmtouch.runtime.core.io.TickOutput.row`); the loop adds
    the timing it measured (``latency_ms``, ``period_ms``, ``overrun``).
    """

    t_s: float
    phase: str
    hand_pos_m: np.ndarray | None
    drone_pos_m: np.ndarray
    goals_m: np.ndarray | None
    controller: ControllerTick | None
    pattern_sent: str
    latency_ms: float = math.nan
    period_ms: float = math.nan
    overrun: bool = False
    vbat_v: np.ndarray | None = None
    supervisor_bits: list | None = None


def row(state: TickState, formation: Formation) -> list:
    """The tick's values, in the order of :func:`columns`.

    The numbers go through one numpy array (one rounding call for a thousand values, not a
    thousand calls): at 50 drones this is a tenth of the cost of rounding value by value.
    """
    n, n_links = formation.n_drones, formation.n_links
    tick = state.controller
    parts = [state.hand_pos_m if state.hand_pos_m is not None else NAN3,
             tick.hand.vel_mps if tick is not None else NAN3,
             tick.links.pos_m.ravel() if tick is not None else np.full(3 * n_links, np.nan),
             state.goals_m.ravel() if state.goals_m is not None else np.full(3 * n, np.nan),
             state.drone_pos_m.ravel()]
    numbers = np.round(np.concatenate([np.asarray(p, dtype=float).ravel() for p in parts]), 5).tolist()
    hand = numbers[:3]
    rest = numbers[3:]
    values: list = [round(state.t_s, 6), state.phase, *hand, int(state.hand_pos_m is not None), *rest]
    values += tick.safety.bits.astype(int).tolist() if tick is not None else [0] * n
    if tick is not None:
        names = tick.obstacle_names
        values += ["" if k < 0 else names[k] for k in tick.obstacles.obstacle.tolist()]
        values += np.round(tick.obstacles.push_m, 4).tolist()
        f = tick.formation
        values += [round(f.metric_m, 5), round(f.deviation_pct, 3), f.shape.value, f.trend.value, f.side.value]
    else:
        values += [""] * n + [0.0] * n
        values += [math.nan, math.nan, "", "", ""]
    values += [state.pattern_sent, round(state.latency_ms, 4), round(state.period_ms, 4), int(state.overrun)]
    values += np.round(state.vbat_v, 3).tolist() if state.vbat_v is not None else [math.nan] * n
    values += ["" if b is None else int(b) for b in state.supervisor_bits] if state.supervisor_bits is not None \
        else [""] * n
    return values
