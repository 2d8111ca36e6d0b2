"""Safety on goals: finite, inside the geofence, apart, in small steps, whatever comes in."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from swarmtouch.controller.safety import BRUTE_FORCE_MAX_DRONES, GoalGuard, NeighbourIndex, SafetyFlag, SafetyParams

PARAMS = SafetyParams()
LO, HI = np.array(PARAMS.geofence_min_m), np.array(PARAMS.geofence_max_m)


def start_goals(n, spacing=0.5):
    return np.column_stack([np.arange(n) * spacing - 1.0, np.zeros(n), np.full(n, 1.0)])


def test_safe_goals_pass_unchanged_and_unflagged():
    guard = GoalGuard(PARAMS, start_goals(4))
    raw = start_goals(4) + 0.01
    goals, flags = guard.apply(raw)
    np.testing.assert_array_equal(goals, raw)
    assert not flags.any and not flags.bits.any()


def test_a_non_finite_goal_holds_the_last_safe_goal():
    guard = GoalGuard(PARAMS, start_goals(3))
    guard.apply(start_goals(3) + 0.02)
    raw = start_goals(3) + 0.04
    raw[1, 2] = math.nan
    raw[2, 0] = -math.inf
    goals, flags = guard.apply(raw)
    assert flags.held.tolist() == [False, True, True]
    np.testing.assert_array_equal(goals[1:], start_goals(3)[1:] + 0.02)
    np.testing.assert_array_equal(goals[0], raw[0])
    assert (flags.bits[1:] & SafetyFlag.HELD).all()


def test_goals_outside_the_geofence_are_clamped_and_flagged():
    guard = GoalGuard(SafetyParams(max_goal_step_m=10.0), start_goals(2))
    raw = start_goals(2)
    raw[0] = [0.0, 9.0, -3.0]
    goals, flags = guard.apply(raw)
    np.testing.assert_array_equal(goals[0], [0.0, HI[1], LO[2]])
    assert flags.geofence_clamped.tolist() == [True, False]


def test_close_goals_are_pushed_apart_symmetrically():
    guard = GoalGuard(SafetyParams(min_separation_m=0.3, max_goal_step_m=10.0), np.array([[0.0, 0.0, 1.0], [0.5, 0.0, 1.0]]))
    goals, flags = guard.apply(np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 1.0]]))
    assert np.linalg.norm(goals[1] - goals[0]) == pytest.approx(0.3, abs=1e-6)
    assert goals[0, 0] == pytest.approx(-0.1, abs=1e-6) and goals[1, 0] == pytest.approx(0.2, abs=1e-6)
    assert flags.separation_pushed.all() and not flags.too_close.any()


def test_coincident_goals_separate_along_their_last_safe_goals():
    guard = GoalGuard(SafetyParams(min_separation_m=0.2, max_goal_step_m=10.0), np.array([[0.0, 0.0, 1.0], [0.0, 0.5, 1.0]]))
    goals, flags = guard.apply(np.array([[0.0, 0.2, 1.0], [0.0, 0.2, 1.0]]))
    assert goals[1, 1] - goals[0, 1] == pytest.approx(0.2, abs=1e-6)
    assert goals[0, 0] == goals[1, 0] == 0.0


def test_a_goal_moves_at_most_the_step_limit_per_tick():
    guard = GoalGuard(SafetyParams(max_goal_step_m=0.05), start_goals(2))
    raw = start_goals(2)
    raw[1] += [1.0, 0.0, 0.0]
    goals, flags = guard.apply(raw)
    assert np.linalg.norm(goals[1] - start_goals(2)[1]) == pytest.approx(0.05)
    assert flags.step_limited.tolist() == [False, True]
    for _ in range(30):
        goals, flags = guard.apply(raw)
    np.testing.assert_allclose(goals, raw)
    assert not flags.any


def test_when_the_step_limit_keeps_goals_close_they_are_flagged_too_close():
    guard = GoalGuard(SafetyParams(min_separation_m=0.4, max_goal_step_m=0.01),
                      np.array([[0.0, 0.0, 1.0], [0.2, 0.0, 1.0]]))
    goals, flags = guard.apply(np.array([[0.0, 0.0, 1.0], [0.2, 0.0, 1.0]]))
    assert flags.separation_pushed.all() and flags.step_limited.all() and flags.too_close.all()
    assert (flags.bits & SafetyFlag.TOO_CLOSE).all()


def test_initial_goals_must_be_finite_and_well_shaped():
    with pytest.raises(ValueError, match="finite"):
        GoalGuard(PARAMS, np.array([[0.0, math.nan, 1.0]]))
    with pytest.raises(ValueError, match=r"shape \(n_drones, 3\)"):
        GoalGuard(PARAMS, np.zeros((2, 2)))


wild = st.one_of(st.floats(-20, 20), st.just(math.nan), st.just(math.inf), st.just(-math.inf))


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 8), st.data())
def test_whatever_comes_in_goals_are_finite_inside_the_fence_and_rate_limited(n, data):
    params = SafetyParams(min_separation_m=0.2, max_goal_step_m=0.05)
    guard = GoalGuard(params, start_goals(n))
    last = guard.last_goals_m
    for _ in range(data.draw(st.integers(1, 12))):
        raw = data.draw(arrays(float, (n, 3), elements=wild))
        goals, _flags = guard.apply(raw)
        assert np.isfinite(goals).all()
        assert (goals >= LO).all() and (goals <= HI).all()
        assert (np.linalg.norm(goals - last, axis=1) <= params.max_goal_step_m * (1 + 1e-9)).all()
        last = goals


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 6), st.data())
def test_separation_is_restored_when_the_step_limit_allows(n, data):
    params = SafetyParams(min_separation_m=0.2, max_goal_step_m=10.0, separation_passes=10)
    guard = GoalGuard(params, start_goals(n))
    raw = data.draw(arrays(float, (n, 3), elements=st.floats(-1.0, 1.0))) + [0.0, 0.0, 1.2]
    goals, flags = guard.apply(raw)
    dist = np.linalg.norm(goals[:, None] - goals[None], axis=2) + np.eye(n)
    assert dist.min() >= 0.2 - 1e-6 or flags.too_close.any()


@pytest.mark.parametrize("n", [BRUTE_FORCE_MAX_DRONES + 2, 300])
def test_neighbour_list_finds_exactly_the_brute_force_pairs_while_drones_move(n):
    rng = np.random.default_rng(n)
    pos = rng.uniform(0.0, 0.35 * n ** (1 / 3), (n, 3))
    index = NeighbourIndex(n, 0.25)
    for tick in range(60):
        pos = pos + rng.normal(0.0, 0.01, pos.shape) + [0.02, 0.0, 0.0]
        i, j, dist = index.close_pairs(pos)
        d = np.linalg.norm(pos[:, None] - pos[None], axis=2)
        bi, bj = np.nonzero(np.triu(d < 0.25, k=1))
        assert sorted(zip(i.tolist(), j.tolist())) == sorted(zip(bi.tolist(), bj.tolist())), f"tick {tick}"
        np.testing.assert_allclose(np.sort(dist), np.sort(d[bi, bj]))
    assert 1 <= index.rebuilds < 60, "a moving formation does not rebuild every tick"


def test_a_formation_moving_as_a_whole_never_rebuilds_the_neighbour_list():
    n = 200
    pos = start_goals(n, spacing=0.3)
    index = NeighbourIndex(n, 0.25)
    for tick in range(100):
        index.close_pairs(pos + [0.05 * tick, 0.0, 0.0])
    assert index.rebuilds == 1


@pytest.mark.parametrize("field, value, message", [
    ("min_separation_m", -0.1, "min_separation_m: must be >= 0"),
    ("max_goal_step_m", 0.0, "max_goal_step_m: must be > 0"),
    ("geofence_max_m", (1.0, 1.0, math.inf), "geofence_max_m: must be finite"),
    ("separation_passes", 0, "separation_passes: must be >= 1"),
])
def test_safety_params_reject_bad_values(field, value, message):
    with pytest.raises(ValueError, match=message):
        SafetyParams(**{field: value})
