"""Foxglove's well-known messages for one tick of a run: a pure builder, no threads, no I/O.

:class:`SceneBuilder` turns a tick record (the row of :mod:`swarmtouch.runtime.record`) plus a
:class:`TickExtra` (what the row does not hold: orientations, moving obstacles, link state,
batteries) into ``(topic, message)`` pairs of ``foxglove-sdk`` message objects:

- ``/tf`` ``foxglove.FrameTransforms``: ``world`` -> each drone, ``hand``, each obstacle;
- ``/scene`` ``foxglove.SceneUpdate``: entities with stable ids (``drone/<name>``,
  ``goal/<name>``, ``links``, ``hand``, ``geofence``, ``obstacle/<name>``) so Foxglove
  interpolates between frames; every tick, or every ``scene_every_ticks`` ticks (20 Hz for
  swarms of more than 16 drones: :mod:`swarmtouch.foxglove.publisher`);
- ``/goals`` and ``/drones/measured`` ``foxglove.PosesInFrame``;
- ``/drones/state`` (JSON): battery voltage and link state per drone;
- ``/formation`` (JSON): the stretch (deviation from nominal, each link's impedance
  displacement) and the hand's speed, for the Plot panel;
- ``/glove`` (JSON): the pattern sent this tick (only on ticks that sent one).

Events become ``foxglove.Log`` on ``/log`` (:func:`log_message`). The same objects go to
``run.mcap`` (encoded, by :mod:`swarmtouch.runlog.writer`) and to a live WebSocket server.
"""

from __future__ import annotations

import json
import math
import operator
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np
from foxglove import messages as fm

WORLD = "world"
TF_TOPIC = "/tf"
SCENE_TOPIC = "/scene"
GOALS_TOPIC = "/goals"
MEASURED_TOPIC = "/drones/measured"
DRONE_STATE_TOPIC = "/drones/state"
GLOVE_TOPIC = "/glove"
FORMATION_TOPIC = "/formation"
LOG_TOPIC = "/log"
#: A link this far from rest (|x_imp|) is drawn fully red [m]; green at rest.
STRETCH_FULL_M = 0.15
DRONE_DIAMETER_M = 0.1
#: The hand's velocity arrow: this long per m/s [s].
ARROW_S = 0.4

#: JSON schemas of SwarmTouch's own channels (Foxglove shows their fields in Plot and Raw Messages).
DRONE_STATE_SCHEMA = {"type": "object", "properties": {"t_s": {"type": "number"}, "drones": {
    "type": "object", "additionalProperties": {"type": "object", "properties": {
        "vbat_v": {"type": ["number", "null"]}, "link": {"type": "string"}, "tracked": {"type": "boolean"}}}}}}
FORMATION_SCHEMA = {"type": "object", "properties": {
    "t_s": {"type": "number"}, "deviation_pct": {"type": ["number", "null"]}, "hand_speed_mps": {"type": ["number", "null"]},
    "link_stretch_m": {"type": "object", "additionalProperties": {"type": ["number", "null"]}}}}
GLOVE_SCHEMA = {"type": "object", "properties": {"t_s": {"type": "number"}, "pattern_sent": {"type": "string"},
                                                 "event": {"type": "string"}, "pattern": {"type": "string"},
                                                 "glove_uptime_ms": {"type": "integer"}}}

_LEVELS = {"fault": fm.LogLevel.Warning, "close_slow": fm.LogLevel.Warning, "glove_supply_low": fm.LogLevel.Warning,
           "mocap_silence": fm.LogLevel.Warning}


@dataclass
class TickExtra:
    """What one tick knew beyond its row (copied by the loop, read by the writer thread).

    Attributes
    ----------
    drone_quat_xyzw : sequence of 4-tuples
        Each drone's measured orientation.
    hand_quat_xyzw : 4-tuple or None
    obstacle_pos_m : dict
        Moving obstacles' measured positions by mocap body.
    link : sequence of str
        Each drone's link state (``ok``, ``lost``, ``landed``...).
    vbat_v : sequence of float
        Each drone's battery voltage (NaN until telemetry arrives or where there is none).
    """

    drone_quat_xyzw: Sequence[Sequence[float]]
    hand_quat_xyzw: Sequence[float] | None = None
    obstacle_pos_m: Mapping[str, Sequence[float]] = field(default_factory=dict)
    link: Sequence[str] = ()
    vbat_v: Sequence[float] = ()


_IDENTITY = fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
_DRONE_SIZE = fm.Vector3(x=DRONE_DIAMETER_M, y=DRONE_DIAMETER_M, z=0.03)
_DRONE_COLOUR = fm.Color(r=0.1, g=0.4, b=1.0, a=1.0)
_WHITE = fm.Color(r=1, g=1, b=1, a=1)
_GOAL_SIZE = fm.Vector3(x=0.05, y=0.05, z=0.05)
_GOAL_COLOUR = fm.Color(r=1.0, g=0.8, b=0.1, a=0.7)


def _stamp(ns: int) -> fm.Timestamp:
    return fm.Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)


def _finite(*values: Any) -> bool:
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)


def _quat(q: Sequence[float] | None) -> fm.Quaternion:
    if q is None or not _finite(*q):
        return fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
    return fm.Quaternion(x=q[0], y=q[1], z=q[2], w=q[3])


def _pose(p: Sequence[float], q: Sequence[float] | None = None) -> fm.Pose:
    return fm.Pose(position=fm.Vector3(x=p[0], y=p[1], z=p[2]), orientation=_quat(q))


def _getter(indices: Sequence[int]) -> Any:
    """``f(row)`` -> the tuple of ``row``'s values at ``indices`` (one C call for two or more)."""
    if len(indices) >= 2:
        return operator.itemgetter(*indices)
    return lambda row: tuple(row[i] for i in indices)


def _floats(values: Sequence[Any]) -> np.ndarray:
    """``values`` as float64 (None and anything not a number as NaN)."""
    try:
        return np.array(values, dtype=float)
    except (TypeError, ValueError):
        return np.array([v if isinstance(v, (int, float)) else math.nan for v in values], dtype=float)


def _rotations(quats: Sequence[Sequence[float]]) -> list[fm.Quaternion]:
    """Each xyzw quaternion as a ``foxglove.Quaternion`` (identity where it is not finite)."""
    if not quats:
        return []
    try:
        a = np.array(quats, dtype=float).reshape(len(quats), 4)
    except (TypeError, ValueError):
        return [_quat(q) for q in quats]
    ok = np.isfinite(a).all(axis=1).tolist()
    return [fm.Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]) if good else _IDENTITY for q, good in zip(a.tolist(), ok)]


def stretch_color(stretch_m: float) -> fm.Color:
    """Green at rest to red at :data:`STRETCH_FULL_M` of impedance displacement."""
    k = min(1.0, max(0.0, stretch_m / STRETCH_FULL_M)) if math.isfinite(stretch_m) else 0.0
    return fm.Color(r=k, g=1.0 - k, b=0.1, a=1.0)


def log_message(record: Mapping[str, Any], stamp_ns: int) -> fm.Log:
    """One events.jsonl line as a ``foxglove.Log`` (faults and warnings at level Warning)."""
    kind = str(record.get("kind", ""))
    rest = {k: v for k, v in record.items() if k not in ("t_s", "kind")}
    text = rest.pop("text", None)
    message = f"{kind}: {text}" if text else kind
    if rest:
        message += " " + json.dumps(rest, default=str)
    return fm.Log(timestamp=_stamp(stamp_ns), level=_LEVELS.get(kind, fm.LogLevel.Info), message=message,
                  name="swarmtouch")


def glove_event_message(record: Mapping[str, Any]) -> dict | None:
    """The glove channel's message for a ``glove_event`` event (what the firmware reports playing)."""
    if record.get("kind") != "glove_event":
        return None
    return {k: record[k] for k in ("t_s", "event", "pattern", "glove_uptime_ms") if k in record}


class SceneBuilder:
    """Builds a tick's Foxglove messages from its row.

    Parameters
    ----------
    columns : sequence of str
        The tick columns (:func:`swarmtouch.runtime.record.columns`).
    drones : sequence of str
        Drone names in formation order.
    links : sequence of (child, parent)
        The impedance links.
    geofence_m : (min xyz, max xyz)
    obstacles : sequence of ObstacleSpec-like
        ``name``, ``radius_m``, ``center_m`` (xy or None), ``body`` (mocap body or None), ``height_m``.
    scene_every_ticks : int
        ``/scene`` is built and sent on every this many calls of :meth:`messages` (the first
        included); every other topic on every call (see
        :func:`swarmtouch.foxglove.publisher.scene_every_ticks`).
    """

    def __init__(self, columns: Sequence[str], drones: Sequence[str], links: Sequence[tuple[str, str]],
                 geofence_m: tuple[Sequence[float], Sequence[float]], obstacles: Sequence[Any] = (),
                 scene_every_ticks: int = 1) -> None:
        index = {c: i for i, c in enumerate(columns)}
        xyz = lambda stem: tuple(index[f"{stem}_{a}_m"] for a in "xyz")  # noqa: E731
        self.drones = tuple(drones)
        self._t = index["t_s"]
        self._hand = xyz("hand")
        self._hand_v = tuple(index[f"hand_v{a}_mps"] for a in "xyz")
        self._pattern = index["pattern"]
        self._deviation = index["deviation_pct"]
        self._link_names = [f"{c}_{p}" for c, p in links]
        self._pos_get = _getter([i for d in self.drones for i in xyz(f"pos_{d}")])
        self._goal_get = _getter([i for d in self.drones for i in xyz(f"goal_{d}")])
        slot = {d: i for i, d in enumerate(self.drones)}
        self._links = [(slot.get(c), slot.get(p), xyz(f"imp_{c}_{p}")) for c, p in links]  # None: the hand
        self._imp_get = _getter([i for _, _, imp in self._links for i in imp])
        lo, hi = geofence_m
        self._geofence = fm.CubePrimitive(
            pose=_pose([(a + b) / 2 for a, b in zip(lo, hi)]),
            size=fm.Vector3(x=hi[0] - lo[0], y=hi[1] - lo[1], z=hi[2] - lo[2]), color=fm.Color(r=0.3, g=0.5, b=1.0, a=0.08))
        self._obstacles = list(obstacles)
        if scene_every_ticks < 1:
            raise ValueError(f"scene_every_ticks must be at least 1, not {scene_every_ticks}")
        self.scene_every_ticks = int(scene_every_ticks)
        self._ticks = 0

    def messages(self, row: Sequence[Any], extra: TickExtra, stamp_ns: int) -> list[tuple[str, Any]]:
        """The tick's ``(topic, message)`` pairs (JSON channels as dicts)."""
        # Finiteness and coordinates come from one numpy pass per tick, and constant colours, sizes
        # and the identity rotation are shared objects: per-value Python checks were half of this
        # method's time at 50 drones (bench/bench_foxglove.py --sizes 4,50).
        draw = self._ticks % self.scene_every_ticks == 0
        self._ticks += 1
        ts = _stamp(stamp_ns)
        pick = lambda cols: [row[i] if row[i] is not None else math.nan for i in cols]  # noqa: E731
        n = len(self.drones)
        pos_a = _floats(self._pos_get(row)).reshape(n, 3)
        goal_a = _floats(self._goal_get(row)).reshape(n, 3)
        pos, goals = pos_a.tolist(), goal_a.tolist()
        pos_ok = np.isfinite(pos_a).all(axis=1).tolist()
        goal_ok = np.isfinite(goal_a).all(axis=1).tolist()
        quats = list(extra.drone_quat_xyzw)[:n]
        rotations = _rotations(quats)
        hand = pick(self._hand)
        transforms, entities, measured = [], [], []
        goal_poses = [fm.Pose(position=fm.Vector3(x=g[0], y=g[1], z=g[2]), orientation=_IDENTITY) if ok else None
                      for g, ok in zip(goals, goal_ok)]
        for i, (name, q) in enumerate(zip(self.drones, rotations)):
            p = pos[i]
            if pos_ok[i]:
                at = fm.Vector3(x=p[0], y=p[1], z=p[2])
                transforms.append(fm.FrameTransform(timestamp=ts, parent_frame_id=WORLD, child_frame_id=name,
                                                    translation=at, rotation=q))
                pose = fm.Pose(position=at, orientation=q)
                measured.append(pose)
                if draw:
                    entities.append(fm.SceneEntity(  # always sent (an empty one while untracked): one per drone per update
                        timestamp=ts, frame_id=WORLD, id=f"drone/{name}",
                        spheres=[fm.SpherePrimitive(pose=pose, size=_DRONE_SIZE, color=_DRONE_COLOUR)],
                        texts=[fm.TextPrimitive(pose=fm.Pose(position=fm.Vector3(x=p[0], y=p[1], z=p[2] + 0.08),
                                                             orientation=_IDENTITY),
                                                billboard=True, font_size=14.0, scale_invariant=True, color=_WHITE, text=name)]))
            elif draw:
                entities.append(fm.SceneEntity(timestamp=ts, frame_id=WORLD, id=f"drone/{name}", spheres=[], texts=[]))
            g = goal_poses[i]
            if draw:
                entities.append(fm.SceneEntity(
                timestamp=ts, frame_id=WORLD, id=f"goal/{name}",
                spheres=[fm.SpherePrimitive(pose=g, size=_GOAL_SIZE, color=_GOAL_COLOUR)] if g is not None else []))
        hand_ok = _finite(*hand)
        lines = []
        # Each link's |x_imp| from one numpy pass (the same squares summed in the same order, the same
        # correctly rounded root as math.sqrt: the same floats; tests/runlog/test_foxglove_scene_bytes.py).
        imp_a = _floats(self._imp_get(row) if self._links else ()).reshape(len(self._links), 3)
        stretches = [x if ok else None for x, ok in zip(np.sqrt((imp_a * imp_a).sum(axis=1)).tolist(),
                                                         np.isfinite(imp_a).all(axis=1).tolist())]
        for (child, parent, _), stretch in zip(self._links, stretches) if draw else ():
            a = hand if child is None else pos[child]
            b = hand if parent is None else pos[parent]
            if (hand_ok if child is None else pos_ok[child]) and (hand_ok if parent is None else pos_ok[parent]):
                lines.append(fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineList, thickness=0.01,
                                              points=[fm.Point3(x=a[0], y=a[1], z=a[2]), fm.Point3(x=b[0], y=b[1], z=b[2])],
                                              color=stretch_color(stretch if stretch is not None else math.nan)))
        entities.append(fm.SceneEntity(timestamp=ts, frame_id=WORLD, id="links", lines=lines))
        hand_entity = fm.SceneEntity(timestamp=ts, frame_id=WORLD, id="hand")
        v = pick(self._hand_v)
        speed = math.sqrt(sum(c * c for c in v)) if _finite(*v) else 0.0
        if _finite(*hand):
            transforms.append(fm.FrameTransform(timestamp=ts, parent_frame_id=WORLD, child_frame_id="hand",
                                                translation=fm.Vector3(x=hand[0], y=hand[1], z=hand[2]),
                                                rotation=_quat(extra.hand_quat_xyzw)))
            arrows = []
            if draw and speed > 1e-3:
                # An arrow points along its pose's +x: the rotation taking +x onto v (half-way vector).
                ux, uy, uz = (c / speed for c in v)
                qx, qy, qz, qw = 0.0, -uz, uy, 1.0 + ux
                norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
                quat = (qx / norm, qy / norm, qz / norm, qw / norm) if norm > 1e-9 else (0.0, 0.0, 1.0, 0.0)
                arrows.append(fm.ArrowPrimitive(pose=_pose(hand, quat), shaft_length=speed * ARROW_S, shaft_diameter=0.015,
                                                head_length=0.05, head_diameter=0.04, color=fm.Color(r=1.0, g=0.3, b=0.8, a=1.0)))
            hand_entity = fm.SceneEntity(
                timestamp=ts, frame_id=WORLD, id="hand", arrows=arrows,
                cubes=[fm.CubePrimitive(pose=_pose(hand, extra.hand_quat_xyzw), size=fm.Vector3(x=0.1, y=0.06, z=0.02),
                                        color=fm.Color(r=1.0, g=0.3, b=0.8, a=1.0))])
        entities.append(hand_entity)
        entities.append(fm.SceneEntity(timestamp=ts, frame_id=WORLD, id="geofence", cubes=[self._geofence]))
        for obstacle in self._obstacles:
            centre = extra.obstacle_pos_m.get(obstacle.body) if obstacle.body else None
            xy = (centre[0], centre[1]) if centre is not None else obstacle.center_m
            if xy is None:
                continue
            height = obstacle.height_m or 2.0
            transforms.append(fm.FrameTransform(timestamp=ts, parent_frame_id=WORLD, child_frame_id=f"obstacle/{obstacle.name}",
                                                translation=fm.Vector3(x=xy[0], y=xy[1], z=0.0), rotation=_quat(None)))
            if not draw:
                continue
            entities.append(fm.SceneEntity(timestamp=ts, frame_id=WORLD, id=f"obstacle/{obstacle.name}", cylinders=[
                fm.CylinderPrimitive(pose=_pose([xy[0], xy[1], height / 2]),
                                     size=fm.Vector3(x=2 * obstacle.radius_m, y=2 * obstacle.radius_m, z=height),
                                     bottom_scale=1.0, top_scale=1.0, color=fm.Color(r=0.8, g=0.2, b=0.2, a=0.5))]))
        out: list[tuple[str, Any]] = [
            (TF_TOPIC, fm.FrameTransforms(transforms=transforms)),
            (GOALS_TOPIC, fm.PosesInFrame(timestamp=ts, frame_id=WORLD, poses=[g for g in goal_poses if g is not None])),
            (MEASURED_TOPIC, fm.PosesInFrame(timestamp=ts, frame_id=WORLD, poses=measured)),
            (DRONE_STATE_TOPIC, {"t_s": row[self._t], "drones": self._drone_state(extra, pos_ok)}),
        ]
        if draw:
            out.insert(1, (SCENE_TOPIC, fm.SceneUpdate(entities=entities)))
        deviation = row[self._deviation]
        out.append((FORMATION_TOPIC, {"t_s": row[self._t], "deviation_pct": deviation if _finite(deviation) else None,
                                      "hand_speed_mps": round(speed, 4) if _finite(*v) else None,
                                      "link_stretch_m": {n: (round(x, 5) if x is not None else None)
                                                         for n, x in zip(self._link_names, stretches)}}))
        if row[self._pattern]:
            out.append((GLOVE_TOPIC, {"t_s": row[self._t], "pattern_sent": row[self._pattern]}))
        return out


    def _drone_state(self, extra: TickExtra, tracked: list[bool]) -> dict:
        """``/drones/state``'s per-drone part: battery (None unless a finite number), link, tracked."""
        vbat = list(extra.vbat_v)[:len(self.drones)]
        vbat += [None] * (len(self.drones) - len(vbat))
        link = list(extra.link)[:len(self.drones)]
        link += ["unknown"] * (len(self.drones) - len(link))
        # v - v == 0 holds for exactly the finite floats; anything else takes the general check.
        vbat = [v if (v - v == 0.0 if v.__class__ is float else v is not None and _finite(v)) else None for v in vbat]
        return {name: {"vbat_v": v, "link": state, "tracked": ok}
                for name, v, state, ok in zip(self.drones, vbat, link, tracked)}


def json_schema(topic: str) -> dict:
    """The JSON schema of SwarmTouch's own JSON channel ``topic``."""
    return {DRONE_STATE_TOPIC: DRONE_STATE_SCHEMA, GLOVE_TOPIC: GLOVE_SCHEMA, FORMATION_TOPIC: FORMATION_SCHEMA}[topic]
