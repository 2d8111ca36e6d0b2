"""``swarmtouch demo --hand`` with a real flight: its ROS bag (``--hand-topic``) or its folder."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from swarmtouch.mocap.trajectory import hand_trajectory
from swarmtouch.runlog.reader import load_run

from tests.crazyflie.flights_data import BAG_FLIGHT, flights_dir
from tests.runtime.runtime_testkit import QUICK_DEMO_ARGS


def _hand_csv() -> np.ndarray:
    return np.loadtxt(flights_dir() / BAG_FLIGHT / "hand_vicon.csv", delimiter=",", skiprows=1)


@pytest.mark.parametrize("spec", ["folder", "bag", "bag#topic"])
def test_a_flight_folder_or_bag_is_a_recorded_hand(spec):
    folder = flights_dir() / BAG_FLIGHT
    text = {"folder": str(folder), "bag": str(folder / "recording.bag"),
            "bag#topic": f"{folder / 'recording.bag'}#/vicon/glove/glove"}[spec]
    hand, csv = hand_trajectory(text), _hand_csv()
    for k in (0, 100, len(csv) - 1):
        assert hand.pose(csv[k, 0]).pos_m == pytest.approx(tuple(csv[k, 1:4]), abs=1e-6)


def test_a_topic_that_is_not_in_the_bag_is_named():
    with pytest.raises(ValueError, match="no topic '/vicon/hand/hand'"):
        hand_trajectory(f"{flights_dir() / BAG_FLIGHT / 'recording.bag'}#/vicon/hand/hand")
    with pytest.raises(ValueError, match="only for a ROS bag"):
        hand_trajectory(f"{flights_dir() / BAG_FLIGHT}#/vicon/glove/glove")


def test_demo_flies_the_hand_of_a_real_flight_bag(tmp_path):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    bag = flights_dir() / BAG_FLIGHT / "recording.bag"
    process = subprocess.Popen([sys.executable, "-m", "swarmtouch", "demo", "--guidance", "3", "--no-glove",
                                "--hand", str(bag), "--hand-topic", "/vicon/glove/glove", "--runs", str(tmp_path),
                                "--no-plots", *QUICK_DEMO_ARGS],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    try:
        output, _ = process.communicate(timeout=300)
    finally:
        process.kill()
    assert process.returncode == 0, output
    (run_dir,) = [p for p in tmp_path.iterdir() if p.is_dir() and not p.name.startswith(".")]
    assert "figures:" not in output and not (run_dir / "plots").exists()  # --no-plots
    run = load_run(run_dir)
    guidance = run.column("phase") == "guidance"
    hand = np.stack([run.column(f"hand_{a}_m") for a in "xyz"], axis=1)[guidance]
    assert np.allclose(hand[0], _hand_csv()[0, 1:4], atol=0.01)  # the bag's hand, held until guidance
    # and then it moves as recorded (this bag's hand moves 0.28 m along x in its first 3 s, so a
    # 3-s guidance is enough to see it)
    assert np.ptp(hand[:, 0]) > 0.1
