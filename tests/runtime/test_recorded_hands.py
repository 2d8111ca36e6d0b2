"""The three recorded operator-hand trajectories, replayed through the fake Motive server, fly the
simulated swarm through the whole runtime."""

from __future__ import annotations

import numpy as np
import pytest

from tests.runtime.runtime_testkit import DRONES, QUICK_FLIGHT, demo
from swarmtouch_sim.data import hand_trajectory_paths

RECORDINGS = hand_trajectory_paths()


def test_all_three_recordings_ship_with_the_simulators():
    assert len(RECORDINGS) == 3


@pytest.mark.parametrize("recording", RECORDINGS, ids=[p.stem.split("-20")[0] for p in RECORDINGS])
def test_a_recorded_hand_guides_the_swarm_safely(tmp_path, recording):
    run = demo(tmp_path, hand=str(recording), guidance_s=6.0, flight=QUICK_FLIGHT)
    summary = run.summary()
    assert summary["phases"] == ["preflight", "takeoff", "guidance", "landing", "done"], summary["faults"]
    assert summary["faults"] == []
    guidance = run.run.column("phase") == "guidance"
    hand = np.stack([run.run.column(f"hand_{a}_m") for a in "xyz"], axis=1)[guidance]
    first = np.genfromtxt(recording, delimiter=",", names=True, max_rows=1)
    # The replayed hand is the recording's (its first pose, held until guidance started).
    assert np.allclose(hand[0], [first["x_m"], first["y_m"], first["z_m"]], atol=0.01)
    for drone in DRONES:
        goal = np.stack([run.run.column(f"goal_{drone}_{a}_m") for a in "xyz"], axis=1)[guidance]
        assert np.isfinite(goal).all()
        assert (np.abs(goal[:, :2]) <= 2.5).all() and (goal[:, 2] >= 0.2).all()  # inside the geofence
        assert run.truth_z(drone)[-1] < 0.05 and not run.truth[f"{drone}_crashed"].any()
    impedance = [c for c in run.run.ticks if c.startswith("imp_")]
    assert max(np.nanmax(np.abs(run.run.column(c)[guidance])) for c in impedance) <= 0.25 + 1e-9
