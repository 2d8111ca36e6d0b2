"""A snapshot from a runtime's public live state (no flight): positions, goals, links to the hand,
glove levels now from the last pattern, the outcome in the last one, and plain JSON."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import numpy as np

from swarmtouch.console import snapshot
from swarmtouch.controller.hand_velocity import HandPose
from swarmtouch.links.glove.patterns import parse_custom_patterns
from swarmtouch.runtime.config import load_runtime_config
from swarmtouch.runtime.outcome import EndedBy
from swarmtouch.runtime.runner import Phase, Runtime


def _runtime(repo_root):
    runtime = Runtime(load_runtime_config(repo_root / "host/swarmtouch/configs/paper_lab.toml"), console=None)
    runtime._t0 = 0.0
    return runtime


def test_snapshot_of_a_guidance_tick(repo_root):
    rt = _runtime(repo_root)
    n = len(rt.config.drones)
    rt.core.phase, rt.core.phase_started_s, rt.core.guidance_started_s = Phase.GUIDANCE, 10.0, 10.0
    rt.core.drone_pos = np.arange(n * 3, dtype=float).reshape(n, 3) / 10
    rt.core.drone_pos[2] = np.nan  # not seen
    rt.core.goals = rt.core.drone_pos + 0.05
    now = 12.0
    rt.core.drone_seen_s[:] = 1e9  # "just seen" on any clock
    rt.core.drone_seen_s[2] = -1e9
    rt.core.hand_pose = HandPose(np.array([0.1, 0.2, 1.0]), stamp_s=now)
    rt.core.hand_seen_s = 1e9
    rt.core.patterns_sent = [(now - 0.1, "EI")]  # EI's first step: the middle finger at low for 200 ms
    snap = snapshot.build(rt, now)
    layout = snapshot.static_layout(rt)
    json.dumps(snap, allow_nan=False)
    json.dumps(layout, allow_nan=False)
    assert snap["phase"] == "guidance" and snap["guidance_s"] == 2.0
    assert [d["pos_m"] is None for d in snap["drones"]] == [False, False, True, False]
    assert snap["drones"][1]["pos_m"] == [0.3, 0.4, 0.5]
    assert snap["drones"][1]["goal_m"] == [0.35, 0.45, 0.55]
    assert [d["tracked"] for d in snap["drones"]] == [True, True, False, True]
    assert all(d["link"] == "down" and d["link_phase"] == "not connected" for d in snap["drones"])  # no swarm yet
    assert snap["hand"]["pos_m"] == [0.1, 0.2, 1.0] and snap["hand"]["vel_mps"] is None
    assert snap["glove"] == {"link": "not connected", "pattern": "EI", "stopped": False, "levels": [0, 0, 1, 0, 0]}
    # The formation's links: every drone is a child; the paper's rhombus hangs off the hand.
    assert {child for _, child in layout["links"]} == set(range(n)) and len(layout["links"]) == rt.config.formation.n_links
    assert -1 in [parent for parent, _ in layout["links"]]
    assert layout["drones"] == [d.name for d in rt.config.drones]

    rt.core.patterns_sent.append((now + 0.5, "none"))  # a stop: the fingers go off, the panel names EI
    glove = snapshot.build(rt, now + 0.6)["glove"]
    assert glove["pattern"] == "EI" and glove["stopped"] and glove["levels"] == [0] * 5


def test_the_last_snapshot_says_how_the_run_ended(repo_root):
    rt = _runtime(repo_root)
    rt.core.phase, rt.core.ended_by = Phase.DONE, EndedBy.INTERRUPT
    assert snapshot.build(rt, 20.0)["outcome"] is None  # landing or down, but the loop still runs
    final = snapshot.build(rt, 20.0, final=True)
    assert final["phase"] == "done"
    assert final["outcome"] == {"ended_by": "interrupt", "completed": False, "exit_code": 130,
                                "text": "stopped on request: every drone landed on command"}
    rt.core.ended_by = EndedBy.PLAN
    assert snapshot.build(rt, 20.0, final=True)["outcome"]["exit_code"] == 0
    rt.core.ended_by = EndedBy.EMERGENCY_STOP
    assert snapshot.build(rt, 20.0, final=True)["outcome"]["text"] == "emergency stop: motors cut"


def test_the_console_reads_only_the_runtimes_public_state():
    # live_state() is the runtime's promise to viewers; its private fields may change any day.
    for module in Path(snapshot.__file__).parent.glob("*.py"):
        text = module.read_text()
        assert not re.search(r"\b(runtime|rt)\._[a-z]", text), f"{module.name} reads a private field of the runtime"


def test_a_custom_pattern_lights_the_fingers_its_file_gives(repo_root):
    rt = _runtime(repo_root)
    (blip,) = parse_custom_patterns({"patterns": [{"slot": 1, "name": "blip", "steps": [
        {"fingers": [1, 5], "level": "high", "duration_ms": 300}]}]})
    glove = dataclasses.replace(rt.config.glove, link=dataclasses.replace(rt.config.glove.link, custom_patterns=(blip,)))
    rt.config = dataclasses.replace(rt.config, glove=glove)
    rt.core.patterns_sent = [(10.0, "custom1")]
    assert snapshot.build(rt, 10.1)["glove"]["levels"] == [3, 0, 0, 0, 3]
    assert snapshot.build(rt, 10.4)["glove"]["levels"] == [0] * 5
    rt.core.patterns_sent = [(10.0, "custom2")]  # an empty slot plays nothing
    assert snapshot.build(rt, 10.1)["glove"]["levels"] == [0] * 5
