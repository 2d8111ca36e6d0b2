"""Obstacle-aware guidance (issue 18): goals round the keep-out circles, never through, smoothly."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarmtouch.controller.classifier import Side
from swarmtouch.controller.formation_controller import ControllerParams, FormationController, load_controller_config
from swarmtouch.controller.formation import triangle
from swarmtouch.controller.hand_velocity import HandPose
from swarmtouch.obstacle_field import ObstacleField, ObstacleSpec, read_obstacles_csv
from swarmtouch.obstacles import AvoidanceParams, ObstacleAvoider
from swarmtouch.paramsets import ConfigError
from swarmtouch.protocol import BUILTIN_PATTERNS
from swarmtouch_sim.data import flight_obstacle_paths

from tests.controller.support import MocapStream, jittery_stamps, recorded_streams, run_loop

SIDE_PATTERN_IDS = {p.id for p in BUILTIN_PATTERNS.values() if p.side != "none"}
STEP_M = ControllerParams().safety.max_goal_step_m
STREAMS = {s.name: s for s in recorded_streams()}


def distances_to_centres(points_m: np.ndarray, field: ObstacleField) -> np.ndarray:
    """x-y distance of every point (..., 3) to every obstacle centre: shape (..., n_obstacles)."""
    delta = points_m[..., None, :2] - field.centers_m
    return np.sqrt((delta ** 2).sum(axis=-1))


def walk(avoider: ObstacleAvoider, goals_m: np.ndarray, start_m, vel=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Feed one drone's raw goals through the avoider and a step limit (as the safety layer's),
    each walk starting at the last output."""
    last = np.array([start_m], dtype=float)
    out = []
    for goal in goals_m:
        avoided, _ = avoider.apply(np.array([goal], dtype=float), last, np.array(vel))
        step = avoided - last
        last = last + step * min(1.0, STEP_M / max(float(np.linalg.norm(step)), 1e-12))
        out.append(last[0].copy())
    return np.array(out)


def one_obstacle(radius_m=0.27, center_m=(0.0, 0.0), height_m=None, margin_m=0.1):
    field = ObstacleField([ObstacleSpec("post", radius_m, center_m, height_m=height_m)], margin_m)
    return field, ObstacleAvoider(field, AvoidanceParams(margin_m=margin_m), STEP_M, 1)


@pytest.mark.parametrize("flight", sorted(flight_obstacle_paths()))
def test_every_flights_hand_flies_the_formation_round_its_own_obstacles(flight):
    obstacles = read_obstacles_csv(flight_obstacle_paths()[flight])
    assert len(obstacles) == 26
    controller = FormationController(triangle(), ControllerParams(), obstacles=obstacles)
    run = run_loop(controller, STREAMS[flight], tau_s=0.18)  # the shared flights' first-order lag
    field = controller.obstacle_field
    goals = run.goals_m
    near = distances_to_centres(goals, field)
    assert near.min() > 0.27, "a goal came within an obstacle's radius"
    separated = np.array([t.safety.separation_pushed for t in run.ticks])
    inside_margin = (near < field.keep_out_m - 1e-3).any(axis=2)
    # Only the drones' separation push may eat into the margin (never more than half of it here).
    assert not (inside_margin & ~separated).any()
    assert near.min() > field.keep_out_m.min() - 0.05
    assert distances_to_centres(run.positions_m, field).min() > 0.27, "a drone flew into an obstacle"
    steps = np.linalg.norm(np.diff(goals, axis=0), axis=2)
    assert steps.max() <= STEP_M + 1e-9
    pushed = np.array([t.obstacles.push_m for t in run.ticks])
    assert (pushed > 0.01).any(), "the flight never met its obstacles: the test would prove nothing"
    sides = {t.formation.side for t in run.ticks}
    assert sides - {Side.NONE}, "pushed sideways, yet no side reported"
    assert SIDE_PATTERN_IDS & set(run.patterns()), "no side pattern sent while the formation was pushed"


def test_a_sweep_straight_at_an_obstacle_goes_round_it_and_the_formation_recovers_its_shape():
    # The formation waits at the post while drone 1 (its leader) is jammed between the post and
    # drone 3's separation, then flows round; 6 s after the hand stops it has its shape back.
    stamps = jittery_stamps(12.5)
    speed = 0.5
    travel = np.clip(stamps - 0.5, 0.0, 6.0) * speed  # 3 m along -x, then rest
    hand = np.column_stack([2.0 - travel, np.zeros_like(travel), np.full_like(travel, 1.2)])
    formation = triangle()
    # The post stands on the path of drone 1 and the middle of the formation.
    post = ObstacleSpec("post", 0.27, (0.2, 0.0))
    controller = FormationController(formation, ControllerParams(), obstacles=[post])
    run = run_loop(controller, MocapStream(stamps, hand), tau_s=0.18)
    goals = run.goals_m
    near = distances_to_centres(goals, controller.obstacle_field)[..., 0]
    assert near.min() >= 0.37 - 1e-3
    assert np.linalg.norm(np.diff(goals, axis=0), axis=2).max() <= STEP_M + 1e-9
    # Drone 1 (straight behind the hand's line) passed the post on one side only.
    passing = np.abs(goals[:, 0, 0] - 0.2) < 0.05
    assert passing.any()
    lateral = goals[passing, 0, 1]
    assert (lateral > 0.3).all() or (lateral < -0.3).all()
    assert goals[-1, 0, 0] < 0.2 - 0.37, "drone 1 did not get past the post"
    # Clear of it, every goal is back at the hand plus its nominal offset.
    final = controller.step(run.ticks[-1].time_s + 3.0, None, run.positions_m[-1])
    assert np.abs(final.obstacles.push_m).max() == 0.0
    assert np.allclose(run.goals_m[-1] - hand[-1], formation.nominal_m, atol=0.02)


def test_the_first_contact_goes_round_on_the_side_the_formation_moves_to():
    field, avoider = one_obstacle()
    head_on = np.column_stack([np.linspace(-1.0, 1.5, 250), np.zeros(250), np.ones(250)])
    left = walk(avoider, head_on, (-1.0, 0.0, 1.0), vel=(0.5, 0.05, 0.0))  # drifting to +y: left of +x
    assert left[:, 1].max() > 0.3 and left[:, 1].min() > -1e-9
    _, avoider = one_obstacle()
    right = walk(avoider, head_on, (-1.0, 0.0, 1.0), vel=(0.5, -0.05, 0.0))
    assert right[:, 1].min() < -0.3 and right[:, 1].max() < 1e-9
    for path in (left, right):
        assert distances_to_centres(path, field).min() >= 0.37 - 1e-3
        assert np.allclose(path[-1], head_on[-1])


def test_a_goal_inside_is_reached_on_the_boundary_in_small_steps_and_does_not_oscillate():
    field, avoider = one_obstacle()
    rng = np.random.default_rng(3)
    # The raw goal jumps into the obstacle and then jitters round its centre for 2 s.
    goals = np.column_stack([rng.normal(0.0, 0.01, 160), rng.normal(0.0, 0.01, 160), np.ones(160)])
    path = walk(avoider, goals, (-0.6, 0.02, 1.0))
    steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
    assert steps.max() <= STEP_M + 1e-9
    assert distances_to_centres(path, field).min() >= 0.37 - 1e-3
    # On the boundary it stays on the side it reached: no flipping to the far side.
    assert (path[10:, 0] < -0.3).all()
    # A goal at the centre has no bearing worth following: the output barely drifts (mm per tick).
    assert np.linalg.norm(np.diff(path[20:, :2], axis=0), axis=1).max() < 0.01
    assert np.ptp(path[20:, 1]) < 0.1


def test_a_goal_on_the_boundary_follows_it_without_chattering():
    field, avoider = one_obstacle()
    angle = np.linspace(math.pi, math.pi / 2.0, 200)
    noise = np.random.default_rng(1).normal(0.0, 0.002, 200)
    goals = np.column_stack([(0.37 + noise) * np.cos(angle), (0.37 + noise) * np.sin(angle), np.ones(200)])
    path = walk(avoider, goals, goals[0])
    assert distances_to_centres(path, field).min() >= 0.37 - 1e-3
    # The output moves no more than the raw goal does: nothing is added by the boundary.
    assert np.linalg.norm(np.diff(path, axis=0), axis=1).max() <= np.linalg.norm(np.diff(goals, axis=0), axis=1).max() + 1e-9


def test_overlapping_obstacles_are_rounded_as_one_blob():
    specs = [ObstacleSpec(f"o{k}", 0.27, (0.0, y)) for k, y in enumerate((-0.3, 0.0, 0.3))]
    field = ObstacleField(specs, 0.1)
    avoider = ObstacleAvoider(field, AvoidanceParams(), STEP_M, 1)
    goals = np.column_stack([np.linspace(-1.0, 1.2, 300), np.full(300, 0.05), np.ones(300)])
    goals = np.vstack([goals, np.repeat(goals[-1:], 80, axis=0)])  # then the goal rests
    path = walk(avoider, goals, (-1.0, 0.05, 1.0))
    # It went round the whole blob (past the top circle's far edge), not through a gap.
    assert path[:, 1].max() > 0.3 + 0.37 - 1e-3
    assert distances_to_centres(path, field).min() >= 0.37 - 1e-3
    assert np.linalg.norm(np.diff(path, axis=0), axis=1).max() <= STEP_M + 1e-9
    assert np.allclose(path[-1], goals[-1]), "stuck behind the blob"


def test_a_goal_above_a_short_obstacle_stays_above_it_while_over_it():
    field, avoider = one_obstacle(height_m=0.8)
    high = walk(avoider, np.column_stack([np.linspace(-1, 1, 100), np.zeros(100), np.full(100, 1.2)]), (-1, 0, 1.2))
    assert np.allclose(high[:, 1], 0.0), "a goal above the top went round it"
    descending = walk(avoider, [(0.0, 0.0, 0.5)] * 5, (0.0, 0.0, 1.0))
    assert (descending[:, 2] >= 0.8).all()


def test_tracked_obstacles_move_with_the_motion_capture_and_are_ignored_until_seen():
    field = ObstacleField([ObstacleSpec("moving", 0.27, body="obstacle3")], 0.1)
    assert field.unknown == ("moving",) and field.bodies == ("obstacle3",)
    avoider = ObstacleAvoider(field, AvoidanceParams(), STEP_M, 1)
    goal = np.array([[0.0, 0.0, 1.0]])
    out, push = avoider.apply(goal, goal.copy())
    assert out is goal and push.obstacle[0] == -1
    field.update_bodies({"obstacle3": (0.1, 0.0, 0.8), "other": (5.0, 5.0, 0.0)})
    assert field.unknown == ()
    out, push = avoider.apply(goal, goal.copy())
    assert push.obstacle[0] == 0 and push.push_m[0] == pytest.approx(STEP_M)
    assert out[0, 0] == pytest.approx(-STEP_M)


def test_the_tick_record_says_which_obstacle_pushed_which_drone_and_by_how_much():
    post = ObstacleSpec("post", 0.27, (0.0, 0.0))
    controller = FormationController(triangle(), ControllerParams(), obstacles=[post])
    start = np.array([[0.0, 0.5, 1.0], [-0.4 * math.sqrt(3) / 2, 0.7, 1.0], [-0.6, 0.0, 1.0]])
    tick = controller.step(0.0, HandPose((0.4, 0.0, 1.0)), start)
    record = tick.to_record()
    # cf1's goal is the post's centre; cf2's (measured cf1 + its offset) is clear of it.
    assert record["obstacle"][0] == "post" and record["obstacle"][1] is None
    assert record["obstacle_push_m"][0] == pytest.approx(0.5 - STEP_M) and record["obstacle_push_m"][1] == 0.0
    assert record["side"] in ("left", "right", "none")


@pytest.mark.parametrize("entries, message", [
    ([{"name": "a", "radius_m": 0.27}], r"obstacles\[0\]\.center_m: give exactly one of center_m"),
    ([{"name": "a", "radius_m": 0.27, "center_m": [0, 0], "body": "b"}], r"obstacles\[0\]\.center_m: give exactly one"),
    ([{"name": "a", "radius_m": -1, "center_m": [0, 0]}], r"obstacles\[0\]\.radius_m: must be > 0"),
    ([{"name": "a", "radius_m": 0.2, "center_m": [0, 0, 1]}], r"obstacles\[0\]\.center_m: must have 2 items"),
    ([{"name": "a", "radius_m": 0.2, "centre_m": [0, 0]}], r"obstacles\[0\]\.centre_m: unknown key; did you mean 'center_m'"),
    ([{"name": "a", "radius_m": 0.2, "center_m": [0, 0]}, {"name": "a", "radius_m": 0.2, "body": "o"}],
     r"obstacles\[1\]\.name: 'a' is used twice"),
    ({"name": "a"}, r"obstacles: must be an array of tables"),
])
def test_bad_obstacles_config_names_the_key_and_the_fix(entries, message):
    with pytest.raises(ConfigError, match=message):
        FormationController.from_config({"formation": {"builtin": "triangle"}, "obstacles": entries})


@pytest.mark.parametrize("table, message", [
    ({"margin_m": -0.1}, r"controller\.obstacles\.margin_m: must be >= 0"),
    ({"side_hysteresis_deg": 95.0}, r"controller\.obstacles\.side_hysteresis_deg: must be >= 0 and < 90"),
    ({"margin": 0.1}, r"controller\.obstacles\.margin: unknown key; did you mean 'margin_m'"),
])
def test_bad_avoidance_parameters_name_the_key_and_the_fix(table, message):
    with pytest.raises(ConfigError, match=message):
        load_controller_config({"formation": {"builtin": "triangle"}, "controller": {"obstacles": table}})


def test_obstacles_from_a_config_reach_the_controller():
    controller = FormationController.from_config({
        "formation": {"builtin": "triangle"},
        "controller": {"obstacles": {"margin_m": 0.15}, "classifier": {"operator_facing_deg": 90.0,
                                                                        "patterns": {"contracted_left": "custom1"}}},
        "obstacles": [{"name": "pillar", "center_m": [1.0, 2.0], "radius_m": 0.3, "height_m": 2.0},
                      {"name": "box", "body": "obstacle3", "radius_m": 0.27}],
    })
    field = controller.obstacle_field
    assert field.names == ("pillar", "box") and field.bodies == ("obstacle3",)
    assert field.keep_out_m == pytest.approx([0.45, 0.42])
    assert field.tops_m[0] == 2.0 and math.isinf(field.tops_m[1])


def test_an_obstacle_csv_row_that_is_not_numbers_names_the_line(tmp_path):
    path = tmp_path / "obstacles.csv"
    path.write_text("name,x_m,y_m\npost,1.0,2.0\nbad,one,2.0\n")
    with pytest.raises(ConfigError, match=r"obstacles\.csv: line 3: .* each row needs name,x_m,y_m"):
        read_obstacles_csv(path)
    path.write_text("name,x_m,y_m,radius_m\npost,1.0,2.0,0.1\n")
    assert read_obstacles_csv(path)[0] == ObstacleSpec("post", 0.1, (1.0, 2.0))


def test_side_is_debounced_relative_to_the_heading_and_selects_the_side_pattern():
    from swarmtouch.controller.classifier import ClassifierParams, FormationClassifier, PatternMap

    formation = triangle()
    contracted = formation.nominal_m * 0.8  # 20 % short: contracted
    facing_y = ClassifierParams(operator_facing_deg=90.0)  # facing +y: left is -x
    classifier = FormationClassifier(formation, facing_y)
    states = [classifier.update(k / 80.0, contracted, None, np.array([-0.03, 0.0])) for k in range(80)]
    assert states[5].side is Side.NONE, "reported before min_hold_s"
    assert states[-1].side is Side.LEFT and states[-1].side_push_m == pytest.approx(0.03)
    assert BUILTIN_PATTERNS["CL"].id in [s.pattern for s in states]
    # Without a configured facing, the hand's yaw is the heading: yaw 0 faces +x, so +y is left.
    by_hand = FormationClassifier(formation, ClassifierParams())
    right = [by_hand.update(k / 80.0, contracted, None, np.array([0.0, -0.02]), 0.0) for k in range(80)]
    assert right[-1].side is Side.RIGHT and BUILTIN_PATTERNS["CR"].id in [s.pattern for s in right]
    # A side mapped to "none" leaves the trend's pattern.
    plain = FormationClassifier(formation, ClassifierParams(patterns=PatternMap(contracted_left="none")))
    sent = [plain.update(k / 80.0, contracted, None, np.array([0.0, 0.05]), 0.0).pattern for k in range(80)]
    assert BUILTIN_PATTERNS["CL"].id not in sent and BUILTIN_PATTERNS["CC"].id in sent
