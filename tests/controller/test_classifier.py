"""Formation state and glove pattern: the six states, hysteresis, debounce, refresh."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarmtouch.controller.classifier import ClassifierParams, FormationClassifier, Shape, Trend
from swarmtouch.controller.formation import line, rhombus
from swarmtouch.protocol import BUILTIN_PATTERNS, PatternId

from tests.controller.support import TICK_S

HAND = np.array([1.0, 0.0, 1.2])
NOMINAL = rhombus().nominal_m
CENTRE = NOMINAL.mean(axis=0)


def scaled_rhombus(deviation_pct):
    """Rhombus positions whose every link is ``deviation_pct`` longer than nominal."""
    return HAND + CENTRE + (NOMINAL - CENTRE) * (1.0 + deviation_pct / 100.0)


def run_profile(knots_s, deviation_pct, params=ClassifierParams(), noise_pct=None, seed=0):
    classifier = FormationClassifier(rhombus(), params)
    rng = np.random.default_rng(seed)
    states = []
    for k in range(int(knots_s[-1] / TICK_S) + 1):
        t = k * TICK_S
        d = float(np.interp(t, knots_s, deviation_pct))
        if noise_pct is not None:
            d += noise_pct(t, rng)
        states.append(classifier.update(t, scaled_rhombus(d), HAND))
    return states


SCENARIOS = {
    # name: knots, deviations; the state at the end of the profile is the named one.
    "CD": ([0, 1, 2.5], [0, 0, -30]),
    "CI": ([0, 1, 2.5, 4, 5.5], [0, 0, -30, -30, -15]),
    "CC": ([0, 1, 2.5, 5], [0, 0, -30, -30]),
    "ED": ([0, 1, 2.5, 4, 5.5], [0, 0, 30, 30, 15]),
    "EI": ([0, 1, 2.5], [0, 0, 30]),
    "EC": ([0, 1, 2.5, 5], [0, 0, 30, 30]),
}


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_each_of_the_six_states_is_recognised_and_its_pattern_sent(name):
    states = run_profile(*SCENARIOS[name])
    expected = BUILTIN_PATTERNS[name]
    last = states[-1]
    assert (last.shape.value, last.trend.value) == (expected.state, expected.trend)
    sent = [s.pattern for s in states if s.pattern is not None]
    assert sent[-1] == PatternId[name] == expected.id
    assert last.deviation_pct == pytest.approx(SCENARIOS[name][1][-1], abs=1.0)


def test_deviation_is_the_metric_against_its_nominal_value():
    classifier = FormationClassifier(rhombus())
    assert classifier.nominal_m == pytest.approx(0.5)
    assert classifier.metric_m(scaled_rhombus(20.0)) == pytest.approx(0.6)
    state = classifier.update(0.0, scaled_rhombus(20.0))
    assert state.metric_m == pytest.approx(0.6) and state.deviation_pct == pytest.approx(20.0)


def test_leaving_a_patterned_state_for_regular_sends_none_once():
    states = run_profile([0, 1, 2.5, 4, 5.5, 8], [0, 0, 30, 30, 0, 0])
    sent = [s.pattern for s in states if s.pattern is not None]
    assert sent[-1] == PatternId.NONE
    assert sent.count(PatternId.NONE) == 1
    assert states[-1].shape is Shape.REGULAR


def dithering_around(level_pct, wobble_hz=0.2):
    """Noise plus a slow wobble that carries the filtered value back and forth across a level."""
    def noise(t, rng):
        return level_pct + 1.5 * math.sin(2 * math.pi * wobble_hz * t) + rng.normal(0.0, 1.5)
    return noise


def count_changes(values):
    return sum(a != b for a, b in zip(values, values[1:]))


def test_hysteresis_prevents_chatter_at_the_shape_threshold():
    knots, zero = [0, 20], [0, 0]
    calm = run_profile(knots, zero, ClassifierParams(refresh_s=0.0), noise_pct=dithering_around(10.0))
    bare = run_profile(knots, zero, ClassifierParams(shape_hysteresis_pct=0.0, min_hold_s=0.0),
                       noise_pct=dithering_around(10.0))
    assert count_changes([s.shape for s in bare]) >= 6, "without hysteresis the shape flips with the noise"
    assert count_changes([s.shape for s in calm]) <= 1
    assert len([s for s in calm if s.pattern is not None]) <= 3


def test_hysteresis_prevents_chatter_at_the_trend_dead_band():
    knots = [0, 1, 20]
    # A slow rise at 5 %/s (the dead band) with noise on top.
    calm = run_profile(knots, [0, 0, 95], noise_pct=dithering_around(0.0, wobble_hz=0.5))
    bare = run_profile(knots, [0, 0, 95], ClassifierParams(trend_hysteresis_pct_per_s=0.0, min_hold_s=0.0),
                       noise_pct=dithering_around(0.0, wobble_hz=0.5))
    assert count_changes([s.trend for s in bare]) > 3 * max(1, count_changes([s.trend for s in calm]))


def test_a_short_excursion_is_debounced():
    states = run_profile([0, 1, 1.05, 1.1, 1.15, 3], [0, 0, 30, 30, 0, 0],
                         ClassifierParams(filter_bandwidth_hz=20.0, measurement_std_pct=0.1))
    assert all(s.shape is Shape.REGULAR for s in states), "a 0.15 s spike is shorter than min_hold_s"


def test_a_holding_state_is_refreshed_periodically_and_only_then():
    knots, dev = [0, 1, 2.5, 12], [0, 0, 30, 30]
    refreshed = run_profile(knots, dev, ClassifierParams(refresh_s=3.0))
    times = [k * TICK_S for k, s in enumerate(refreshed) if s.pattern == PatternId.EC]
    assert len(times) >= 3
    np.testing.assert_allclose(np.diff(times), 3.0, atol=TICK_S)
    once = [s.pattern for s in run_profile(knots, dev, ClassifierParams(refresh_s=0.0)) if s.pattern is not None]
    assert once.count(PatternId.EC) == 1


def test_patterns_can_be_remapped_including_regular_states():
    params = ClassifierParams.from_mapping({"patterns": {"regular_constant": "custom2", "extended_increasing": "none"}})
    states = run_profile([0, 1, 2.5], [0, 0, 30], params)
    sent = [s.pattern for s in states if s.pattern is not None]
    assert sent[0] == 34, "regular and constant at start: custom slot 2"
    assert PatternId.EI not in sent


def test_span_metric_along_an_axis_follows_drone_1_to_drone_4():
    params = ClassifierParams(metric="span", span_drones=("cf1", "cf4"), span_axis="x")
    classifier = FormationClassifier(rhombus(), params)
    assert classifier.nominal_m == pytest.approx(0.5 * math.sqrt(2))
    pos = HAND + rhombus().nominal_m
    pos[3, 0] -= 0.1
    pos[3, 1] += 0.3
    assert classifier.metric_m(pos) == pytest.approx(0.5 * math.sqrt(2) + 0.1)


def test_a_lost_drone_is_left_out_of_the_metric():
    classifier = FormationClassifier(rhombus())
    pos = scaled_rhombus(10.0)
    pos[3] = math.nan
    assert classifier.metric_m(pos) == pytest.approx(0.55)
    state = classifier.update(0.0, pos)
    assert state.valid


def test_with_no_finite_position_the_state_holds_and_is_marked_invalid():
    classifier = FormationClassifier(rhombus())
    for k in range(100):
        classifier.update(k * TICK_S, scaled_rhombus(30.0))
    state = classifier.update(100 * TICK_S, np.full((4, 3), math.nan))
    assert not state.valid and math.isnan(state.metric_m)
    assert state.shape is Shape.EXTENDED


def test_a_single_drone_is_judged_by_its_hand_link():
    classifier = FormationClassifier(line(1))
    assert classifier.uses_hand_links and classifier.nominal_m == pytest.approx(0.5)
    assert classifier.metric_m(HAND + [[-0.6, 0.0, 0.0]], HAND) == pytest.approx(0.6)


def test_before_any_valid_sample_the_state_is_regular_and_constant():
    state = FormationClassifier(rhombus()).update(0.0, np.full((4, 3), math.nan))
    assert (state.shape, state.trend, state.pattern) == (Shape.REGULAR, Trend.CONSTANT, None)
    assert math.isnan(state.deviation_pct)
