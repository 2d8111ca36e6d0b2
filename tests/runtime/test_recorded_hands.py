"""The three recorded operator-hand trajectories guide the formation safely: each whole recording
against the phase machine in simulated time, and one replayed through the fake Motive server,
flying the simulated swarm through the whole runtime."""

from __future__ import annotations

import numpy as np
import pytest

from tests.runtime.phase_sim import SimFlight, sim_config
from tests.runtime.runtime_testkit import DRONES, QUICK_FLIGHT, QUICK_LINK, demo
from swarmtouch.mocap.trajectory import hand_trajectory
from swarmtouch_sim.data import hand_trajectory_paths

RECORDINGS = hand_trajectory_paths()
IDS = [p.stem.split("-20")[0] for p in RECORDINGS]
#: The impedance term's limit of the demo's rhombus [m] (formation ``limit``).
IMPEDANCE_LIMIT_M = 0.25


def test_all_three_recordings_ship_with_the_simulators():
    assert len(RECORDINGS) == 3


def _first_pose(recording) -> np.ndarray:
    first = np.genfromtxt(recording, delimiter=",", names=True, max_rows=1)
    return np.array([first["x_m"], first["y_m"], first["z_m"]])


def _check_goals_and_impedance(goals: np.ndarray, impedance_m: np.ndarray) -> None:
    """Goals (ticks x drones x 3) finite and inside the demo's geofence; every link's impedance term
    (ticks x values) within the formation's limit."""
    assert np.isfinite(goals).all()
    assert (np.abs(goals[..., :2]) <= 2.5).all() and (goals[..., 2] >= 0.2).all()  # inside the geofence
    assert np.nanmax(np.abs(impedance_m)) <= IMPEDANCE_LIMIT_M + 1e-9


@pytest.mark.parametrize("recording", RECORDINGS, ids=IDS)
def test_a_whole_recorded_hand_guides_the_formation_safely_in_simulated_time(recording):
    """Every second of the recording (10-64 s), where the end-to-end flight below has 6 s of one."""
    trajectory = hand_trajectory(str(recording))

    def hand(t_s: float):
        pose = trajectory.pose(t_s)
        return np.asarray(pose.pos_m) if pose.tracking_valid else None

    # The demo's world: the default geofence (+-2.5 m; the lab's is +-2 m) and separation.
    config = sim_config(guidance_s=trajectory.duration_s, safety={})
    flight = SimFlight(config, hand=hand, max_s=trajectory.duration_s + 30.0).run()
    assert flight.phases() == ["preflight", "takeoff", "guidance", "landing", "done"], flight.event_lines()
    assert flight.events_of("fault") == []
    guidance = [s for s in flight.states if s.phase == "guidance"]
    assert len(guidance) >= 0.95 * trajectory.duration_s * config.loop.rate_hz
    assert np.allclose(guidance[0].hand_pos_m, _first_pose(recording), atol=0.01)  # held until guidance
    goals = np.stack([s.goals_m for s in guidance])
    impedance = np.stack([s.controller.links.pos_m for s in guidance if s.controller is not None])
    _check_goals_and_impedance(goals, impedance)
    for i, drone in enumerate(DRONES):
        assert flight.z(i)[-1] < 0.05 and not flight.drones[i].crashed, drone
        assert flight.fastest_descent_mps(i, above_m=0.1) < 1.0, f"{drone} dropped"


def test_a_recorded_hand_replayed_by_the_fake_motive_guides_the_swarm_safely(tmp_path):
    recording = RECORDINGS[IDS.index("tamash-wo-glove")]
    run = demo(tmp_path, hand=str(recording), guidance_s=6.0, flight=QUICK_FLIGHT, swarm_link=QUICK_LINK)
    summary = run.summary()
    assert summary["phases"] == ["preflight", "takeoff", "guidance", "landing", "done"], summary["faults"]
    assert summary["faults"] == []
    guidance = run.run.column("phase") == "guidance"
    hand = np.stack([run.run.column(f"hand_{a}_m") for a in "xyz"], axis=1)[guidance]
    # The replayed hand is the recording's (its first pose, held until guidance started).
    assert np.allclose(hand[0], _first_pose(recording), atol=0.01)
    goals = np.stack([np.stack([run.run.column(f"goal_{d}_{a}_m") for a in "xyz"], axis=1)[guidance]
                      for d in DRONES], axis=1)
    impedance = np.column_stack([run.run.column(c)[guidance] for c in run.run.ticks if c.startswith("imp_")])
    _check_goals_and_impedance(goals, impedance)
    for drone in DRONES:
        assert run.truth_z(drone)[-1] < 0.05 and not run.truth[f"{drone}_crashed"].any()
