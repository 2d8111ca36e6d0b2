"""The whole controller in closed loop: the paper's figures, the sign convention, real hand data,
and what happens when inputs go wrong."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from swarmtouch.controller.classifier import ClassifierParams, Shape
from swarmtouch.controller.formation_controller import ControllerParams, FormationController
from swarmtouch.controller.formation import grid, line, rhombus, triangle
from swarmtouch.controller.hand_velocity import HandPose
from swarmtouch.controller.impedance import ImpedanceParams
from swarmtouch.protocol import PatternId
from swarmtouch.controller.safety import SafetyParams

from tests.controller.support import TICK_S, constant_speed_stream, recorded_streams, run_loop, sweep_stream

PAPER = ImpedanceParams()


def span_along(run, axis=0, first=0, last=3):
    """Signed drone ``first`` to drone ``last`` distance along a world axis, per tick."""
    return run.positions_m[:, first, axis] - run.positions_m[:, last, axis]


def test_single_drone_goal_lags_the_hand_by_exactly_the_impedance_term():
    # Fig. 3-4: one drone, one link; the goal is the hand plus the offset plus x_imp.
    formation = line(1)
    controller = FormationController(formation)
    run = run_loop(controller, sweep_stream(direction=(0.0, 1.0, 0.0), peak_speed_mps=0.6, move_s=2.0))
    checked = 0
    for tick in run.ticks:
        if tick.safety.any or not tick.hand.tracked:
            continue
        expected = tick.hand.predicted_pos_m + formation.offsets_m[0] + tick.links.pos_m[0]
        np.testing.assert_allclose(tick.goals_m[0], expected, atol=1e-12)
        if abs(tick.hand.vel_mps[1]) > 0.2:
            assert np.sign(tick.links.pos_m[0, 1]) == -np.sign(tick.hand.vel_mps[1]), "Kv < 0: the drone lags"
        checked += 1
    assert checked > 0.9 * len(run.ticks)
    assert min(t.links.pos_m[0, 1] for t in run.ticks) < -0.1


def test_at_constant_hand_speed_the_lag_settles_at_kv_v_over_k():
    formation = line(1)
    run = run_loop(FormationController(formation), constant_speed_stream(0.5, direction=(0.0, 1.0, 0.0)))
    cruising = [t for t in run.ticks if 3.5 < t.time_s < 5.3]
    lags = np.array([t.goals_m[0] - t.hand.predicted_pos_m - formation.offsets_m[0] for t in cruising])
    np.testing.assert_allclose(lags[:, 1], PAPER.steady_state_m(0.5), atol=2e-3)
    assert PAPER.steady_state_m(0.5) == pytest.approx(-1.0 / 6.0)


def test_sign_convention_pulling_the_rhombus_stretches_it_along_the_motion():
    # Fig. 5: a fast sweep (peak 1.5 m/s) away from the trailing formation.
    run = run_loop(FormationController(rhombus()), sweep_stream(direction=(1.0, 0.0, 0.0)))
    nominal = 0.5 * math.sqrt(2.0)
    span = span_along(run)
    lateral = run.positions_m[:, 1, 1] - run.positions_m[:, 2, 1]
    assert span.max() > 1.5 * nominal, "stretched along the motion"
    np.testing.assert_allclose(lateral, lateral[0], atol=1e-6)
    assert max(t.formation.deviation_pct for t in run.ticks) > 40.0
    # ...and it contracts back to its nominal shape once the hand stops.
    assert span[-1] == pytest.approx(nominal, abs=0.005)
    assert run.ticks[-1].formation.shape is Shape.REGULAR
    sent = run.patterns()
    assert sent[:2] == [PatternId.EI, PatternId.ED] and sent[-1] == PatternId.NONE


def test_sign_convention_pushing_the_rhombus_compresses_it():
    run = run_loop(FormationController(rhombus()), sweep_stream(direction=(-1.0, 0.0, 0.0)))
    span = span_along(run)
    assert span.min() < 0.5 * 0.5 * math.sqrt(2.0)
    assert min(t.formation.deviation_pct for t in run.ticks) < -20.0
    assert run.patterns()[:2] == [PatternId.CD, PatternId.CI]
    assert span[-1] == pytest.approx(0.5 * math.sqrt(2.0), abs=0.005)


def test_every_drone_lags_its_parent_along_the_hand_velocity():
    run = run_loop(FormationController(rhombus()), sweep_stream(direction=(0.0, -1.0, 0.0), peak_speed_mps=1.0))
    moving = [t for t in run.ticks if t.hand.vel_mps[1] < -0.3]
    assert moving
    for tick in moving:
        assert (tick.links.pos_m[:, 1] > 0.0).all(), "against the hand's -y velocity"


def test_displacement_grows_with_the_distance_from_the_hand():
    # Fig. 7: drones farther down the chain are displaced more.
    formation = rhombus()
    run = run_loop(FormationController(formation), sweep_stream(peak_speed_mps=1.0))
    hand = np.array([t.hand.pos_m for t in run.ticks])
    displacement = np.linalg.norm(run.positions_m - (hand[:, None, :] + formation.nominal_m), axis=2)
    peak = displacement.max(axis=0)
    assert peak[0] < peak[1] and peak[0] < peak[2]
    assert peak[1] == pytest.approx(peak[2], rel=1e-6)
    assert peak[3] > peak[1]
    for depth in (1, 2, 3):
        assert (formation.depth == depth).any()


@pytest.mark.parametrize("tau_s", [0.0, 0.1])
def test_drone_1_to_drone_4_distance_grows_with_hand_speed(tau_s):
    # Fig. 6, at steady hand speeds (below and into the impedance limit), in a room large enough.
    params = ControllerParams(safety=SafetyParams(geofence_min_m=(-10, -10, 0.2), geofence_max_m=(10, 10, 2.5)))
    spans = []
    for speed in (0.1, 0.25, 0.4, 0.55, 0.7, 0.9):
        run = run_loop(FormationController(rhombus(), params), constant_speed_stream(speed), tau_s=tau_s)
        assert not any(t.safety.any for t in run.ticks)
        cruising = (run.times_s > 3.5) & (run.times_s < 5.3)
        spans.append(span_along(run)[cruising].mean())
    assert all(b > a for a, b in zip(spans, spans[1:]))


def test_with_goals_as_parents_the_stretch_is_exactly_the_impedance_terms():
    params = ControllerParams(parent_positions="goals")
    for speed in (0.2, 0.5):
        run = run_loop(FormationController(rhombus(), params), constant_speed_stream(speed), tau_s=0.3)
        cruising = (run.times_s > 3.5) & (run.times_s < 5.3)
        goals = run.goals_m[cruising]
        span = goals[:, 0, 0] - goals[:, 3, 0]
        expected = 0.5 * math.sqrt(2.0) + 2.0 * abs(PAPER.steady_state_m(speed))
        np.testing.assert_allclose(span, expected, atol=1e-3)


def test_goals_as_parents_ignore_where_the_drones_really_are():
    formation = rhombus()
    controller = FormationController(formation, ControllerParams(parent_positions="goals",
                                                                 safety=SafetyParams(max_goal_step_m=10.0)))
    hand = np.array([0.5, 0.0, 1.2])
    scattered = hand + formation.nominal_m + np.random.default_rng(1).normal(0.0, 0.1, (4, 3))
    tick = controller.step(0.0, HandPose(hand, stamp_s=0.0), scattered)
    np.testing.assert_allclose(tick.goals_m, hand + formation.nominal_m, atol=1e-12)


@pytest.mark.parametrize("stream", recorded_streams(), ids=lambda s: s.name)
@pytest.mark.parametrize("formation", [rhombus(), triangle(), grid(2, 3)], ids=["rhombus", "triangle", "grid2x3"])
def test_recorded_hand_trajectories_run_cleanly(stream, formation):
    params = ControllerParams()
    run = run_loop(FormationController(formation, params), stream, position_noise_m=0.003)
    goals = run.goals_m
    lo, hi = np.array(params.safety.geofence_min_m), np.array(params.safety.geofence_max_m)
    assert np.isfinite(goals).all() and all(np.isfinite(t.raw_goals_m).all() for t in run.ticks)
    assert (goals >= lo).all() and (goals <= hi).all()
    assert max(np.abs(t.links.pos_m).max() for t in run.ticks) <= PAPER.limit_m
    assert (np.linalg.norm(np.diff(goals, axis=0), axis=2) <= params.safety.max_goal_step_m + 1e-9).all()
    assert all(t.hand.tracked for t in run.ticks)
    assert not any(t.safety.too_close.any() or t.safety.held.any() for t in run.ticks)
    assert all(t.formation.valid for t in run.ticks)


def test_the_fastest_recorded_operator_walks_into_the_rhombus_and_contracts_it():
    # The recorded hands move along -x, towards a formation that trails them along -x: a push.
    stream = recorded_streams()[2]
    run = run_loop(FormationController(rhombus()), stream)
    assert min(t.formation.deviation_pct for t in run.ticks) < -10.0
    sent = set(run.patterns())
    assert PatternId.CD in sent and sent <= {PatternId.CD, PatternId.CI, PatternId.CC, PatternId.NONE}


def test_a_hand_lost_in_flight_holds_the_formation_and_resumes_smoothly():
    stream = recorded_streams()[2]
    gappy = stream.without((stream.stamp_s < 4.0) | (stream.stamp_s > 5.0))
    params = ControllerParams()
    run = run_loop(FormationController(rhombus(), params), gappy)
    lost = [t for t in run.ticks if 4.3 < t.time_s < 5.0]
    assert lost and all(not t.hand.tracked and not t.hand.vel_mps.any() for t in lost)
    goals = run.goals_m
    assert np.isfinite(goals).all()
    assert (np.linalg.norm(np.diff(goals, axis=0), axis=2) <= params.safety.max_goal_step_m + 1e-9).all()
    # While lost, the links relax: the formation settles at its nominal shape around the last hand position.
    assert abs(lost[-1].links.pos_m).max() < abs(lost[0].links.pos_m).max() + 1e-9


def test_an_untracked_drone_is_stood_in_for_by_its_last_goal():
    formation = rhombus()
    controller = FormationController(formation)
    hand = np.array([0.5, 0.0, 1.2])
    pos = hand + formation.nominal_m
    controller.step(0.0, HandPose(hand, stamp_s=0.0), pos)
    blind = pos.copy()
    blind[0] = math.nan
    tick = controller.step(TICK_S, HandPose(hand, stamp_s=TICK_S), blind)
    assert tick.safety.position_missing.tolist() == [True, False, False, False]
    assert np.isfinite(tick.goals_m).all()
    np.testing.assert_allclose(tick.goals_m, pos, atol=1e-9)


def test_a_glitched_drone_position_far_outside_the_room_is_not_trusted():
    formation = rhombus()
    controller = FormationController(formation)
    hand = np.array([0.5, 0.0, 1.2])
    pos = hand + formation.nominal_m
    controller.step(0.0, HandPose(hand, stamp_s=0.0), pos)
    glitch = pos.copy()
    glitch[1] = [40.0, 0.0, 1.2]
    tick = controller.step(TICK_S, HandPose(hand, stamp_s=TICK_S), glitch)
    assert tick.safety.position_missing.tolist() == [False, True, False, False]
    np.testing.assert_allclose(tick.goals_m, pos, atol=1e-9)
    assert tick.formation.metric_m == pytest.approx(0.5), "the glitch is left out of the formation metric"


def test_before_the_first_hand_frame_every_drone_holds():
    formation = rhombus()
    controller = FormationController(formation)
    pos = np.array([0.5, 0.0, 1.2]) + formation.nominal_m
    tick = controller.step(0.0, None, pos)
    np.testing.assert_array_equal(tick.goals_m, pos)
    assert tick.safety.held.all() and not tick.hand.tracked


def test_the_first_tick_needs_every_drone_tracked():
    controller = FormationController(rhombus())
    pos = np.zeros((4, 3))
    pos[2] = math.nan
    with pytest.raises(ValueError, match="no finite position for cf3 on the first tick"):
        controller.step(0.0, None, pos)
    started = FormationController(rhombus(), initial_goals_m=np.ones((4, 3)))
    assert np.isfinite(started.step(0.0, None, pos).goals_m).all()


@pytest.mark.parametrize("positions, message", [(np.zeros((3, 3)), r"shape \(4, 3\)"), (np.zeros(12), r"shape \(4, 3\)")])
def test_positions_of_the_wrong_shape_are_refused(positions, message):
    with pytest.raises(ValueError, match=message):
        FormationController(rhombus()).step(0.0, None, positions)


def test_a_non_finite_time_is_refused():
    with pytest.raises(ValueError, match="time_s must be finite"):
        FormationController(rhombus()).step(math.nan, None, np.zeros((4, 3)))


def test_late_ticks_advance_the_model_by_the_elapsed_ticks():
    controller = FormationController(line(1))
    pos = np.array([[-0.5, 0.0, 1.2]])
    stamps = [0.0, TICK_S, 4 * TICK_S, 4 * TICK_S, 4.4 * TICK_S, 20 * TICK_S]
    advanced = [controller.step(t, HandPose((0.0, 0.0, 1.2), stamp_s=t), pos).ticks_advanced for t in stamps]
    assert advanced == [0, 1, 3, 0, 0, ControllerParams().max_catch_up_ticks]


def test_the_formation_follows_the_hand_yaw_when_asked():
    formation = line(1)
    params = ControllerParams(follow_hand_yaw=True, safety=SafetyParams(max_goal_step_m=10.0))
    controller = FormationController(formation, params)
    pos = np.array([[-0.5, 0.0, 1.2]])
    controller.step(0.0, HandPose((0.0, 0.0, 1.2), (0.0, 0.0, 0.0, 1.0), 0.0), pos)
    half = math.radians(90.0) / 2.0
    tick = controller.step(TICK_S, HandPose((0.0, 0.0, 1.2), (0.0, 0.0, math.sin(half), math.cos(half)), 1.0), pos)
    np.testing.assert_allclose(tick.goals_m[0] - tick.links.pos_m[0], [0.0, -0.5, 1.2], atol=1e-9)
    plain = FormationController(formation, ControllerParams(safety=SafetyParams(max_goal_step_m=10.0)))
    plain.step(0.0, HandPose((0.0, 0.0, 1.2), (0.0, 0.0, 0.0, 1.0), 0.0), pos)
    tick = plain.step(TICK_S, HandPose((0.0, 0.0, 1.2), (0.0, 0.0, math.sin(half), math.cos(half)), 1.0), pos)
    np.testing.assert_allclose(tick.goals_m[0] - tick.links.pos_m[0], [-0.5, 0.0, 1.2], atol=1e-9)


def test_a_tick_unpacks_into_goals_flags_and_state_and_logs_as_json():
    controller = FormationController(rhombus())
    pos = np.array([0.5, 0.0, 1.2]) + rhombus().nominal_m
    tick = controller.step(0.0, HandPose((0.5, 0.0, 1.2), stamp_s=0.0), pos)
    goals, flags, state = tick
    assert goals is tick.goals_m and flags is tick.safety and state is tick.formation
    record = json.loads(json.dumps(tick.to_record()))
    assert record["goals_m"] == tick.goals_m.tolist()
    assert record["shape"] == "regular" and record["pattern"] is None
    assert len(record["impedance_m"]) == rhombus().n_links


def test_the_classifier_settings_reach_the_formation_state():
    params = ControllerParams(classifier=ClassifierParams(metric="span", span_drones=("cf1", "cf4"), span_axis="x"))
    run = run_loop(FormationController(rhombus(), params), sweep_stream())
    assert run.ticks[0].formation.nominal_m == pytest.approx(0.5 * math.sqrt(2.0))
    assert max(t.formation.deviation_pct for t in run.ticks) > 50.0


def test_raw_hand_position_uses_the_last_frame_without_extrapolation():
    formation = line(1)
    pos = np.array([[-0.5, 0.0, 1.2]])
    for mode, ahead in (("raw", 0.0), ("extrapolated", 1.0)):
        controller = FormationController(formation, ControllerParams(hand_position=mode))
        for k in range(40):
            frame = HandPose((0.2 * k * TICK_S, 0.0, 1.2), stamp_s=k * TICK_S)
            controller.step(k * TICK_S, frame, pos)
        tick = controller.step(40.5 * TICK_S, frame, pos)
        expected = tick.hand.pos_m + ahead * tick.hand.vel_mps * tick.hand.since_frame_s
        np.testing.assert_allclose(tick.goals_m[0] - tick.links.pos_m[0] - formation.offsets_m[0], expected,
                                   atol=1e-9)
        assert tick.hand.since_frame_s == pytest.approx(1.5 * TICK_S)


garbage = st.one_of(st.floats(-5.0, 5.0), st.floats(allow_nan=True, allow_infinity=True), st.just(1e300))


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.one_of(st.none(), arrays(float, 3, elements=garbage)),
                          arrays(float, (4, 3), elements=garbage)), min_size=1, max_size=30))
def test_no_garbage_in_hand_frames_or_drone_positions_ever_reaches_a_goal(inputs):
    formation = rhombus()
    params = ControllerParams()
    controller = FormationController(formation, params, initial_goals_m=np.array([0.5, 0.0, 1.2]) + formation.nominal_m)
    lo, hi = np.array(params.safety.geofence_min_m), np.array(params.safety.geofence_max_m)
    last = controller.step(0.0, None, np.full((4, 3), np.nan)).goals_m
    for k, (hand, drones) in enumerate(inputs, start=1):
        frame = None if hand is None else HandPose(hand, stamp_s=k * TICK_S)
        goals = controller.step(k * TICK_S, frame, drones).goals_m
        assert np.isfinite(goals).all()
        assert (goals >= lo).all() and (goals <= hi).all()
        assert (np.linalg.norm(goals - last, axis=1) <= params.safety.max_goal_step_m * (1 + 1e-9)).all()
        last = goals
