"""/scene's rate: every tick for small swarms, 20 Hz above 16 drones (its cost at 50 drones),
while every other Foxglove channel stays at the tick rate."""

from __future__ import annotations

import numpy as np
import pytest

from swarmtouch.controller.formation import grid, rhombus
from swarmtouch.foxglove.publisher import FULL_RATE_SCENE_MAX_DRONES, scene_every_ticks
from swarmtouch.foxglove.scene import SCENE_TOPIC, SceneBuilder, TickExtra
from swarmtouch.runtime import record


def _ticks(formation, every: int, ticks: int) -> list[dict]:
    columns = record.columns(formation)
    scene = SceneBuilder(columns, formation.drones, [(link.child, link.parent) for link in formation.links],
                         ((-3.0, -3.0, 0.0), (3.0, 3.0, 2.5)), scene_every_ticks=every)
    out = []
    for k in range(ticks):
        pos = np.asarray(formation.nominal_m) + (0.01 * k, 0.0, 1.0)
        row = record.row(record.TickState(t_s=k / 80, phase="guidance", hand_pos_m=np.array([0.0, 0.0, 1.2]),
                                          drone_pos_m=pos, goals_m=pos + 0.02, controller=None, pattern_sent="",
                                          latency_ms=1.0, period_ms=12.5, overrun=False), formation)
        extra = TickExtra([[0.0, 0.0, 0.0, 1.0]] * formation.n_drones)
        out.append(dict(scene.messages(row, extra, k * 12_500_000)))
    return out


def test_scene_every_fourth_tick_keeps_every_other_topic_every_tick():
    formation = grid(5, 4)
    ticks = _ticks(formation, 4, 9)
    assert [SCENE_TOPIC in t for t in ticks] == [True, False, False, False, True, False, False, False, True]
    for t in ticks:
        assert {"/tf", "/goals", "/drones/measured", "/drones/state", "/formation"} <= set(t)
        assert all(v["tracked"] for v in t["/drones/state"]["drones"].values())


def test_decimated_scene_matches_the_full_rate_one_on_its_ticks():
    formation = grid(5, 4)
    full, decimated = _ticks(formation, 1, 8), _ticks(formation, 4, 8)
    for k in (0, 4):
        assert decimated[k][SCENE_TOPIC].encode() == full[k][SCENE_TOPIC].encode()
    for k in range(8):  # what the SDK's objects hold is compared as their encoded bytes
        for topic in ("/tf", "/goals", "/drones/measured"):
            assert decimated[k][topic].encode() == full[k][topic].encode()
        assert decimated[k]["/formation"] == full[k]["/formation"]
        assert decimated[k]["/drones/state"] == full[k]["/drones/state"]


def test_rate_by_swarm_size():
    assert scene_every_ticks(rhombus().n_drones, 80.0) == 1
    assert scene_every_ticks(FULL_RATE_SCENE_MAX_DRONES, 80.0) == 1
    assert scene_every_ticks(FULL_RATE_SCENE_MAX_DRONES + 1, 80.0) == 4  # 20 Hz
    assert scene_every_ticks(50, 100.0) == 5
    assert scene_every_ticks(50, 10.0) == 1  # never slower than the loop


def test_bad_rate_is_refused():
    formation = rhombus()
    with pytest.raises(ValueError, match="scene_every_ticks"):
        SceneBuilder(record.columns(formation), formation.drones, [], ((0, 0, 0), (1, 1, 1)), scene_every_ticks=0)
