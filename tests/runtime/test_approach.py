"""The approach from takeoff to the formation (runtime/approach.py): places that keep their spacing
inside the geofence, paths that do not come closer than min_separation_m, and the preflight's
position checks. Pure functions: no flight needed."""

from __future__ import annotations

import numpy as np
import pytest

from swarmtouch.controller.formation import rhombus
from swarmtouch.runtime.approach import (ApproachError, closest_approach_m, fit_inside, plan_approach,
                                         preflight_position_problems, straight_assignment)

LO, HI = (-2.0, -2.0, 0.2), (2.0, 2.0, 2.0)
NOMINAL = rhombus().nominal_m


def hover(places: np.ndarray, height: float = 0.5) -> np.ndarray:
    out = np.asarray(places, float).copy()
    out[:, 2] = height
    return out


@pytest.mark.parametrize("hand", [(11.0, 0.6, 1.0), (-9.0, 7.0, 3.5), (2.0, 1.95, 0.1), (0.0, 0.0, 1.0)])
def test_places_keep_the_formation_spacing_inside_the_geofence(hand):
    # The repro: a hand at x = 11 m gave two drones the same goal [2.5, 0.6, 1.0].
    start = hover(np.array([0.0, 0.0, 0.0]) + NOMINAL)
    plan = plan_approach(hand, NOMINAL, start, LO, HI, min_separation_m=0.25, approach_s=3.0)
    goals = plan.goals_m
    assert np.all(goals >= np.array(LO) - 1e-9) and np.all(goals <= np.array(HI) + 1e-9)
    # A rigid move of the formation: every pairwise distance is the nominal one.
    d = np.linalg.norm(goals[:, None] - goals[None], axis=2)
    d0 = np.linalg.norm(NOMINAL[:, None] - NOMINAL[None], axis=2)
    np.testing.assert_allclose(d, d0, atol=1e-9)
    assert plan.closest_m >= 0.25


def test_a_formation_wider_than_the_geofence_is_refused_naming_the_axis():
    with pytest.raises(ApproachError, match="spans 0.71 m along x, more than the geofence's 0.50 m"):
        fit_inside(NOMINAL, (0.0, -2.0, 0.2), (0.5, 2.0, 2.0))


def test_closest_approach_of_drones_moving_in_step():
    # Two drones swapping places head on meet in the middle.
    d, pair = closest_approach_m(np.array([[0, 0, 1], [1, 0, 1]]), np.array([[1, 0, 1], [0, 0, 1]]))
    assert d == pytest.approx(0.0) and pair == (0, 1)
    # Moving in parallel keeps the distance.
    d, _ = closest_approach_m(np.array([[0, 0, 1], [0, 0.3, 1]]), np.array([[2, 0, 1], [2, 0.3, 1]]))
    assert d == pytest.approx(0.3)


def test_crossing_paths_fly_in_layers_that_keep_min_separation():
    # The drones stand mirrored: straight paths cross in the middle of the room.
    start = hover(np.array([0.0, 0.0, 0.0]) - NOMINAL * np.array([1.0, 1.0, 0.0]))
    plan = plan_approach((0.5, 0.0, 1.0), NOMINAL, start, LO, HI, min_separation_m=0.25, approach_s=3.0,
                         names=("cf1", "cf2", "cf3", "cf4"))
    assert plan.layered and len(plan.legs_m) == 3
    assert plan.closest_m >= 0.25 - 1e-9
    heights = plan.legs_m[1][:, 2]
    assert np.min(np.diff(np.sort(heights))) >= 0.25 - 1e-9
    np.testing.assert_allclose(plan.legs_m[-1], plan.goals_m)
    # The advice is the Hungarian assignment: which drone should stand where for straight paths.
    assert "would pass" in plan.advice and "stand " in plan.advice
    perm = straight_assignment(start, plan.goals_m)
    assert sorted(perm.tolist()) == [0, 1, 2, 3]
    straight, _ = closest_approach_m(start, plan.goals_m[perm])
    assert straight >= 0.25


def test_preflight_names_a_drone_and_a_hand_outside_the_geofence():
    pos = np.array([[0.0, 0.0, 0.0], [2.5, 0.0, 0.0], [0.0, 0.5, 0.0], [0.5, 0.5, 0.0]])
    problems = preflight_position_problems(["cf1", "cf2", "cf3", "cf4"], pos, "hand", (11.0, 0.6, 1.0), LO, HI)
    text = "; ".join(problems)
    assert "cf2 at (2.50, 0.00, 0.00) m" in text and "cf1" not in text.split("hand")[0]
    assert "the hand (hand at (11.00, 0.60, 1.00) m) is outside the geofence" in text
    assert "move them inside it" in text and "step inside the flight area" in text
    # On the floor (z = 0, below the fence's 0.2 m floor) a drone is inside; nothing to say.
    assert preflight_position_problems(["cf1"], [[0, 0, 0]], "hand", (0, 0, 1), LO, HI) == []


def test_preflight_names_a_drone_away_from_its_initial_position():
    problems = preflight_position_problems(["cf1", "cf2"], [[0, 0, 0], [1.0, 0, 0]], "hand", None, LO, HI,
                                           initial_m=[(0, 0, 0), (0.5, 0, 0)])
    assert len(problems) == 1 and "cf2 is 0.50 m from its initial_position (0.5, 0, 0)" in problems[0]


def test_a_config_whose_formation_cannot_fit_the_geofence_is_refused(tmp_path):
    from pathlib import Path

    from swarmtouch.paramsets import ConfigError
    from swarmtouch.runtime.config import load_runtime_config

    lab = Path(__file__).resolve().parents[2] / "host" / "swarmtouch" / "configs" / "paper_lab.toml"
    text = lab.read_text().replace("geofence_min_m = [-2.0, -2.0, 0.2]", "geofence_min_m = [-2.0, 1.8, 0.2]")
    (tmp_path / "lab.toml").write_text(text)
    with pytest.raises(ConfigError, match=r"controller.safety.geofence_min_m: formation 'rhombus' spans 0.71 m along y, "
                                          r"more than the geofence's 0.20 m"):
        load_runtime_config(tmp_path / "lab.toml")
