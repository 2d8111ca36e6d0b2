"""The simulated Crazyflie's quaternions against SciPy's Rotation: its attitude -> quaternion
(Crazyflie convention: positive pitch is nose up), the yaw of a full-state setpoint, and the
compressed quaternion cflib sends (cflib's own compress/decompress, which the sim uses)."""

from __future__ import annotations

import numpy as np
import pytest
from cflib.utils.encoding import compress_quaternion, decompress_quaternion
from scipy.spatial.transform import Rotation

from swarmtouch.links.crazyflie.swarm_link import _yaw_quaternion
from swarmtouch_sim.swarm import crtp
from swarmtouch_sim.swarm.physics import quaternion_xyzw

RNG = np.random.default_rng(19)
# roll, pitch in (-80, 80) degrees (away from gimbal lock), yaw anywhere
ATTITUDES_DEG = np.column_stack([RNG.uniform(-80, 80, 200), RNG.uniform(-80, 80, 200), RNG.uniform(-180, 180, 200)])


def test_the_attitude_quaternion_is_scipys_zyx_rotation_with_the_crazyflies_pitch_sign():
    expected = Rotation.from_euler("ZYX", np.column_stack([ATTITUDES_DEG[:, 2], -ATTITUDES_DEG[:, 1],
                                                           ATTITUDES_DEG[:, 0]]), degrees=True).as_quat()
    got = quaternion_xyzw(ATTITUDES_DEG.copy())
    same = np.minimum(np.abs(got - expected).max(axis=1), np.abs(got + expected).max(axis=1))
    assert same.max() < 1e-12


def test_the_yaw_of_a_quaternion_is_scipys_zyx_yaw():
    quats = Rotation.from_euler("ZYX", ATTITUDES_DEG[:, ::-1], degrees=True).as_quat()
    for (_roll, _pitch, yaw), q in zip(ATTITUDES_DEG, quats):
        assert crtp.yaw_deg_from_quaternion(*q) == pytest.approx(yaw, abs=1e-9)


def test_the_links_yaw_quaternion_is_scipys_rotation_about_z():
    for yaw in (-179.0, -90.0, 0.0, 33.0, 180.0):
        np.testing.assert_allclose(_yaw_quaternion(yaw), Rotation.from_euler("z", yaw, degrees=True).as_quat(),
                                   atol=1e-12)


def test_a_compressed_quaternion_decompresses_to_the_same_rotation_within_its_9_bits():
    for q in Rotation.from_euler("ZYX", ATTITUDES_DEG[:, ::-1], degrees=True).as_quat():
        back = decompress_quaternion(compress_quaternion(q))
        angle = (Rotation.from_quat(back) * Rotation.from_quat(q).inv()).magnitude()
        assert angle < np.radians(0.5)  # 9-bit components: the firmware's own precision
