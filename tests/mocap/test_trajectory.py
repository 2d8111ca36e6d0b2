"""Hand trajectories are pure functions of time with the speeds and shapes they promise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarmtouch.mocap.quat import rotate, slerp, y_up_to_z_up, z_up_to_y_up
from swarmtouch.mocap.recording import load_recording
from swarmtouch.mocap.trajectory import (
    FigureEightTrajectory,
    HoldTrajectory,
    Looped,
    RecordedTrajectory,
    SweepTrajectory,
    hand_trajectory,
)
from swarmtouch_sim.data import hand_trajectory_paths

DT_S = 1e-3


def speeds(trajectory, t_end_s: float) -> np.ndarray:
    times = np.arange(0.0, t_end_s, DT_S)
    pos = np.array([trajectory.pose(t).pos_m for t in times])
    return np.linalg.norm(np.diff(pos, axis=0), axis=1) / DT_S


@pytest.mark.parametrize("peak_mps", [0.3, 1.0, 1.5])
def test_sweep_peaks_at_the_configured_speed_and_rests_at_both_ends(peak_mps):
    sweep = SweepTrajectory(peak_speed_mps=peak_mps, hold_start_s=0.5, hold_end_s=0.5)
    v = speeds(sweep, sweep.duration_s)
    assert v.max() == pytest.approx(peak_mps, rel=1e-3)
    assert v[: int(0.5 / DT_S) - 1].max() == 0.0 and v[-int(0.5 / DT_S) + 1 :].max() < 1e-9
    assert sweep.pose(0.0).pos_m == (0.0, 0.5, 1.0) and sweep.pose(sweep.duration_s).pos_m == pytest.approx((0.0, -0.5, 1.0))


def test_default_sweep_moves_right_to_left_along_minus_y():
    sweep = SweepTrajectory()
    ys = [sweep.pose(t).pos_m[1] for t in np.linspace(0.0, sweep.duration_s, 200)]
    assert all(b <= a for a, b in zip(ys, ys[1:])) and ys[0] > ys[-1]


def test_looped_return_sweep_is_continuous_at_the_wrap():
    looped = hand_trajectory("sweep", peak_speed_mps=1.5, loop=True)
    period = looped.inner.duration_s
    before, after = looped.pose(period - 1e-6).pos_m, looped.pose(period + 1e-6).pos_m
    assert math.dist(before, after) < 1e-6
    assert speeds(looped, 2.5 * period).max() == pytest.approx(1.5, rel=1e-3)


def test_figure_eight_peak_speed_is_as_requested_and_it_crosses_its_centre():
    eight = hand_trajectory("figure8", peak_speed_mps=1.2, center_m=(1.0, 2.0, 1.1))
    assert speeds(eight, eight.period_s).max() == pytest.approx(1.2, rel=1e-3)
    assert eight.pose(0.0).pos_m == pytest.approx((1.0, 2.0, 1.1))
    assert eight.pose(eight.period_s / 2).pos_m == pytest.approx((1.0, 2.0, 1.1), abs=1e-12)
    assert math.isinf(eight.duration_s)


def test_recorded_trajectory_passes_through_every_sample():
    recording = load_recording(hand_trajectory_paths()[2])
    trajectory = RecordedTrajectory(recording)
    track = recording.bodies["hand"]
    for i in range(0, len(recording.times_s), 37):
        pose = trajectory.pose(float(recording.times_s[i]))
        assert pose.pos_m == pytest.approx(tuple(track.pos_m[i]), abs=1e-12)
        assert pose.quat_xyzw == pytest.approx(tuple(track.quat_xyzw[i]), abs=1e-9)


def test_recorded_trajectory_at_double_speed_takes_half_the_time_and_doubles_hand_speed():
    recording = load_recording(hand_trajectory_paths()[2])
    normal, fast = RecordedTrajectory(recording), RecordedTrajectory(recording, speed=2.0)
    assert fast.duration_s == pytest.approx(normal.duration_s / 2)
    assert fast.pose(1.0).pos_m == pytest.approx(normal.pose(2.0).pos_m)
    assert speeds(fast, fast.duration_s).max() == pytest.approx(2 * speeds(normal, normal.duration_s).max(), rel=0.02)


def test_hold_and_bad_parameters():
    assert HoldTrajectory((1.0, 2.0, 3.0)).pose(123.0).pos_m == (1.0, 2.0, 3.0)
    with pytest.raises(ValueError, match=r"^peak_speed_mps: must be > 0 and <= 5, got 9\.0"):
        SweepTrajectory(peak_speed_mps=9.0)
    with pytest.raises(ValueError, match="use HoldTrajectory"):
        SweepTrajectory(start_m=(0, 0, 1), end_m=(0, 0, 1))
    with pytest.raises(ValueError, match="finite"):
        Looped(FigureEightTrajectory())
    with pytest.raises(ValueError, match="neither a profile"):
        hand_trajectory("zigzag")


def test_quaternion_helpers_agree_with_each_other():
    yaw = (0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4))  # 90 degrees about z
    assert rotate(yaw, (1.0, 0.0, 0.0)) == pytest.approx((0.0, 1.0, 0.0))
    half = slerp((0.0, 0.0, 0.0, 1.0), yaw, 0.5)
    assert rotate(half, rotate(half, (1.0, 0.0, 0.0))) == pytest.approx((0.0, 1.0, 0.0))
    pos, quat = z_up_to_y_up((0.1, 0.2, 0.3), yaw)
    assert rotate(quat, (1.0, 0.0, 0.0)) == pytest.approx(z_up_to_y_up(rotate(yaw, (1.0, 0.0, 0.0)), yaw)[0])
    back_pos, back_quat = y_up_to_z_up(pos, quat)
    assert back_pos == pytest.approx((0.1, 0.2, 0.3)) and back_quat == pytest.approx(yaw)
