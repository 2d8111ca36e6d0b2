"""The Foxglove channels' bytes do not change when the scene builder gets faster: every message of
generated ticks (untracked drones, no hand, NaN links, obstacles, missing batteries) encodes to the
digest recorded from the builder before the change (data/scene_digests.json, written by
``python tests/runlog/test_foxglove_scene_bytes.py`` at commit ec46070)."""

from __future__ import annotations

import hashlib
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from swarmtouch.controller.formation import grid, rhombus
from swarmtouch.foxglove.scene import SceneBuilder, TickExtra
from swarmtouch.runtime import record

DIGESTS = Path(__file__).parent / "data" / "scene_digests.json"


@dataclass
class _Obstacle:
    name: str
    radius_m: float
    center_m: tuple | None
    body: str | None
    height_m: float | None


CASES = {
    "rhombus": (rhombus(), 1, [_Obstacle("post", 0.15, (1.0, 0.5), None, None),
                               _Obstacle("box", 0.2, None, "box_body", 0.8),
                               _Obstacle("ghost", 0.1, None, "never_seen", 1.0)]),
    "grid5x10": (grid(5, 10, spacing_m=0.3), 4, []),
}


def _ticks(formation, rng, ticks: int):
    """Rows and extras with every special case the builder treats apart."""
    n = formation.n_drones
    columns = record.columns(formation)
    index = {c: i for i, c in enumerate(columns)}
    imp = [index[f"imp_{link.child}_{link.parent}_{a}_m"] for link in formation.links for a in "xyz"]
    for k in range(ticks):
        pos = np.asarray(formation.nominal_m) + (0.01 * k, 0.0, 1.0) + rng.normal(0, 0.01, (n, 3))
        pos[rng.random(n) < 0.15] = np.nan
        goals = None if k % 9 == 4 else pos + rng.normal(0, 0.02, (n, 3))
        if goals is not None:
            goals[rng.random(n) < 0.1] = np.nan
        hand = None if k % 7 == 3 else np.array([0.3 * math.sin(k / 5), 0.1 * k % 1.0, 1.2])
        row = record.row(record.TickState(t_s=k / 80, phase="guidance", hand_pos_m=hand, drone_pos_m=pos, goals_m=goals,
                                          controller=None, pattern_sent="extended" if k % 6 == 1 else "",
                                          latency_ms=1.0 + k, period_ms=12.5, overrun=False), formation)
        if k % 5:  # a controller tick: the hand's velocity, link displacements (some NaN), the deviation
            velocity = [0.0, 0.0, 0.0] if k % 10 == 2 else rng.normal(0, 0.5, 3).round(5).tolist()
            row[index["hand_vx_mps"]:index["hand_vz_mps"] + 1] = velocity
            for i, v in zip(imp, rng.normal(0, 0.08, len(imp)).round(5).tolist()):
                row[i] = math.nan if rng.random() < 0.05 else v
            row[index["deviation_pct"]] = round(float(rng.normal(0, 10)), 3)
        quat = rng.normal(size=(n, 4))
        quat /= np.linalg.norm(quat, axis=1, keepdims=True)
        quat[rng.random(n) < 0.1, 0] = np.nan
        vbat = rng.uniform(3.0, 4.2, n).round(3)
        vbat[rng.random(n) < 0.2] = np.nan
        extra = TickExtra(quat.tolist(), None if k % 4 == 0 else (0.0, 0.0, 0.3826834, 0.9238795),
                          {"box_body": (-1.0, 0.2 + 0.01 * k, 0.4)} if k % 3 else {},
                          tuple(("airborne", "lost", "unknown")[i % 3] for i in range(n - (k % 2))),
                          tuple(vbat.tolist()[: n - (k % 3 == 0)]))
        yield row, extra, k * 12_500_000


def digests() -> dict[str, list[list[str]]]:
    """Per case, per tick, ``topic:sha256[:16]`` of each message the builder gives."""
    out = {}
    for name, (formation, every, obstacles) in CASES.items():
        rng = np.random.default_rng(16)
        scene = SceneBuilder(record.columns(formation), formation.drones,
                             [(link.child, link.parent) for link in formation.links],
                             ((-2.0, -2.0, 0.0), (2.0, 2.0, 2.5)), obstacles, scene_every_ticks=every)
        out[name] = [[f"{topic}:{hashlib.sha256(json.dumps(m).encode() if isinstance(m, dict) else m.encode()).hexdigest()[:16]}"
                      for topic, m in scene.messages(row, extra, stamp)]
                     for row, extra, stamp in _ticks(formation, rng, 40)]
    return out


def test_every_message_encodes_as_before():
    expected = json.loads(DIGESTS.read_text())
    found = digests()
    for name in CASES:
        for k, (want, got) in enumerate(zip(expected[name], found[name])):
            assert got == want, f"{name} tick {k}"
        assert len(found[name]) == len(expected[name])


if __name__ == "__main__":
    DIGESTS.parent.mkdir(exist_ok=True)
    DIGESTS.write_text(json.dumps(digests(), indent=0) + "\n")
    sys.exit(0)
