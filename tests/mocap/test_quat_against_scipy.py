"""The host's quaternion helpers (scalar-last ``(x, y, z, w)``) against SciPy's Rotation, the
reference implementation: rotate, slerp, the y-up/z-up conversion and the hand's yaw."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation, Slerp

from swarmtouch.controller.hand_velocity import yaw_from_quaternion
from swarmtouch.mocap.quat import normalized, rotate, slerp, y_up_to_z_up, z_up_to_y_up

component = st.floats(-1.0, 1.0, allow_nan=False)
unit_quats = st.tuples(component, component, component, component).filter(
    lambda q: sum(c * c for c in q) > 1e-3).map(normalized)
vectors = st.tuples(*(st.floats(-10.0, 10.0, allow_nan=False),) * 3)


def _same_rotation(q, expected) -> None:
    """q and -q are one rotation: compare up to sign."""
    q, expected = np.asarray(q), np.asarray(expected)
    assert min(np.abs(q - expected).max(), np.abs(q + expected).max()) < 1e-9, (q, expected)


@settings(max_examples=200, deadline=None)
@given(unit_quats, vectors)
def test_rotate_matches_scipy(q, v):
    np.testing.assert_allclose(rotate(q, v), Rotation.from_quat(q).apply(v), atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(unit_quats, unit_quats, st.floats(0.0, 1.0))
def test_slerp_matches_scipy_along_the_shorter_arc(q0, q1, u):
    if abs(sum(a * b for a, b in zip(q0, q1))) > 0.9995:
        return  # the helper interpolates linearly there (documented): see the next test
    expected = Slerp([0.0, 1.0], Rotation.from_quat([q0, q1]))([u]).as_quat()[0]
    _same_rotation(slerp(q0, q1, u), expected)


def test_slerp_of_nearly_equal_quaternions_stays_close_to_scipy():
    q0 = normalized((0.0, 0.0, 0.0, 1.0))
    q1 = normalized((0.0, 0.0, 0.01, 1.0))  # dot 0.99995: the linear branch
    expected = Slerp([0.0, 1.0], Rotation.from_quat([q0, q1]))([0.3]).as_quat()[0]
    np.testing.assert_allclose(slerp(q0, q1, 0.3), expected, atol=1e-7)


@settings(max_examples=200, deadline=None)
@given(vectors, unit_quats)
def test_y_up_to_z_up_is_the_turn_of_plus_90_degrees_about_x(pos, q):
    turn = Rotation.from_euler("x", 90.0, degrees=True)
    new_pos, new_q = y_up_to_z_up(pos, q)
    np.testing.assert_allclose(new_pos, turn.apply(pos), atol=1e-9)
    # The same orientation seen from the turned world: turn * q * turn^-1.
    _same_rotation(new_q, (turn * Rotation.from_quat(q) * turn.inv()).as_quat())
    back_pos, back_q = z_up_to_y_up(new_pos, new_q)
    np.testing.assert_allclose(back_pos, pos, atol=1e-9)
    _same_rotation(back_q, q)


@settings(max_examples=200, deadline=None)
@given(unit_quats)
def test_the_hands_yaw_is_scipys_zyx_yaw(q):
    x, y, z, w = q
    if abs(2.0 * (w * y - z * x)) > 0.9999:
        return  # pitch at +-90 degrees, gimbal lock: yaw is not defined there
    yaw = Rotation.from_quat(q).as_euler("ZYX")[0]
    difference = (yaw_from_quaternion(q) - yaw + math.pi) % (2 * math.pi) - math.pi  # -pi and pi are one yaw
    assert difference == pytest.approx(0.0, abs=1e-7)
