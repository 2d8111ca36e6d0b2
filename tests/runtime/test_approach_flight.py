"""The approach in simulation (issue 12 part 1): a hand at the room's edge with the drones standing
so that straight paths would cross -> the formation is moved inside the geofence whole, the drones
fly in layers, no two come closer than min_separation_m and the simulator flags no collision; a
hand (and drones) outside the room -> refused at preflight, naming them and the fix."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from tests.runtime.runtime_testkit import quick_lab_config, read_truth
from swarmtouch.runtime.config import load_runtime_config
from swarmtouch_sim.rehearsal import rehearse

EXAMPLE = Path(__file__).resolve().parents[2] / "host" / "swarmtouch" / "configs" / "paper_lab.toml"


def hand_csv(path: Path, pos) -> Path:
    x, y, z = pos
    path.write_text("t_s,x_m,y_m,z_m,qx,qy,qz,qw\n" + "".join(f"{t},{x},{y},{z},0,0,0,1\n" for t in (0.0, 30.0)))
    return path


def test_hand_at_the_edge_drones_keep_their_distance_and_fly_in_layers(tmp_path):
    # The lab's approach as shipped (it is what is tested), with the tests' quicker takeoff and landing.
    (tmp_path / "lab.toml").write_text(quick_lab_config(EXAMPLE.read_text(), approach=False))
    config = load_runtime_config(tmp_path / "lab.toml")
    # Where the formation would stand around a hand at (1.0, 1.5), with cf2 and cf3 swapped:
    # on straight lines they would meet head on.
    floor = np.array([1.0, 1.5, 0.0]) + config.formation.nominal_m
    floor[[1, 2]] = floor[[2, 1]]
    drones = tuple(dataclasses.replace(d, initial_position_m=tuple(floor[i])) for i, d in enumerate(config.drones))
    config = dataclasses.replace(config, drones=drones, glove=None)
    hand = hand_csv(tmp_path / "edge.csv", (1.9, 1.95, 1.0))   # its formation reaches y = 2.3 > 2.0
    lines = []
    result = rehearse(config, hand=str(hand), guidance_s=1.0, run_root=tmp_path / "runs", console=lines.append)
    assert result.summary["completed"], "\n".join(lines)
    events = [json.loads(line) for line in (result.run_dir / "events.jsonl").read_text().splitlines()]
    approach = next(e for e in events if e["kind"] == "approach")
    goals = np.array(approach["goals_m"])
    assert approach["layered"] and approach["closest_m"] >= 0.25
    assert goals[:, 1].max() <= 2.0 + 1e-9 and approach["shift_m"][1] < 0
    d = np.linalg.norm(goals[:, None] - goals[None], axis=2)[np.triu_indices(4, 1)]
    assert d.min() >= 0.25
    assert any("cf2 and cf3 would pass" in line for line in lines)
    truth = read_truth(result.run_dir / "world_truth.csv")
    for name in ("cf1", "cf2", "cf3", "cf4"):
        assert not truth[f"{name}_drone_collision"].any(), f"{name} collided"
    pos = np.stack([np.stack([truth[f"{n}_{a}_m"] for a in "xyz"], axis=1) for n in ("cf1", "cf2", "cf3", "cf4")])
    airborne = (pos[:, :, 2] > 0.15).all(axis=0)
    gaps = np.linalg.norm(pos[:, None, airborne] - pos[None, :, airborne], axis=3)[np.triu_indices(4, 1)]
    assert gaps.min() >= 0.18, f"drones came {gaps.min():.3f} m apart"


def test_the_issues_repro_a_hand_at_x_11_m_is_refused_before_takeoff(tmp_path):
    hand = hand_csv(tmp_path / "far.csv", (11.0, 0.6, 1.0))
    done = subprocess.run([sys.executable, "-m", "swarmtouch", "run", "--config", str(EXAMPLE), "--sim", "--hand",
                           str(hand), "--no-plots"], capture_output=True, text=True, timeout=180, cwd=tmp_path,
                          env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert done.returncode == 1, done.stdout[-2000:] + done.stderr[-2000:]
    assert "the hand (hand at (11.00, 0.60, 1.00) m) is outside the geofence" in done.stdout
    assert "cf1 at (10.50, 0.60, 0.00) m" in done.stdout and "move them inside it" in done.stdout
    assert "] takeoff" not in done.stdout
