"""Parameter sets: paper defaults, and config tables rejected with the key and the fix."""

from __future__ import annotations

import dataclasses
import textwrap

import pytest

from swarmtouch.controller.classifier import ClassifierParams, PatternMap
from swarmtouch.controller.formation_controller import ControllerParams, FormationController, load_controller_config
from swarmtouch.controller.formation import rhombus
from swarmtouch.controller.hand_velocity import HandVelocityParams
from swarmtouch.controller.impedance import ImpedanceParams
from swarmtouch.paramsets import ConfigError
from swarmtouch.protocol import CUSTOM_PATTERN_BASE, PatternId
from swarmtouch.controller.safety import SafetyParams

PARAM_SETS = [ImpedanceParams, HandVelocityParams, SafetyParams, ClassifierParams, PatternMap, ControllerParams]


def test_defaults_are_the_papers():
    imp = ImpedanceParams()
    assert (imp.mass_kg, imp.damping_n_s_per_m, imp.stiffness_n_per_m) == (1.9, 12.6, 21.0)
    assert (imp.velocity_gain_n_s_per_m, imp.limit_m, imp.limit_mode) == (-7.0, 0.25, "axis")
    assert ControllerParams().tick_s == 1.0 / 80.0
    assert ControllerParams().parent_positions == "measured"


@pytest.mark.parametrize("cls", PARAM_SETS, ids=lambda c: c.__name__)
def test_every_parameter_set_is_frozen_and_round_trips_through_a_mapping(cls):
    params = cls()
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(params, dataclasses.fields(cls)[0].name, None)
    assert cls.from_mapping({}) == params
    flat = {f.name: getattr(params, f.name) for f in dataclasses.fields(cls)
            if not dataclasses.is_dataclass(getattr(params, f.name))}
    assert cls.from_mapping({k: list(v) if isinstance(v, tuple) else v for k, v in flat.items()}) == params


@pytest.mark.parametrize("cls", PARAM_SETS, ids=lambda c: c.__name__)
def test_unknown_keys_are_rejected_listing_the_known_ones(cls):
    with pytest.raises(ConfigError, match=r"sec\.bogus: unknown key; known keys: "):
        cls.from_mapping({"bogus": 1}, "sec")


@pytest.mark.parametrize("mapping, message", [
    ({"tick_s": "fast"}, r"controller\.tick_s: must be a number, got 'fast'"),
    ({"tick_s": 0}, r"controller\.tick_s: must be > 0"),
    ({"follow_hand_yaw": 1}, r"controller\.follow_hand_yaw: must be true or false"),
    ({"max_catch_up_ticks": 1.5}, r"controller\.max_catch_up_ticks: must be a whole number"),
    ({"parent_positions": "guessed"}, r"controller\.parent_positions: must be one of 'measured', 'goals'"),
    ({"hand": {"bandwith_hz": 4}}, r"controller\.hand\.bandwith_hz: unknown key; did you mean 'bandwidth_hz'\?"),
    ({"hand": 3}, r"controller\.hand: must be a table of keys"),
    ({"safety": {"geofence_min_m": [0, 0]}}, r"controller\.safety\.geofence_min_m: must have 3 items"),
    ({"safety": {"geofence_min_m": [0, 0, 3]}}, r"controller\.safety\.geofence_min_m: z minimum 3\.0 must be below"),
    ({"safety": {"max_goal_step_m": -0.1}}, r"controller\.safety\.max_goal_step_m: must be > 0"),
    ({"safety": {"min_separation_m": True}}, r"controller\.safety\.min_separation_m: must be a number, got True"),
    ({"classifier": {"metric": "area"}}, r"controller\.classifier\.metric: must be one of 'mean_link_length', 'span'"),
    ({"classifier": {"shape_hysteresis_pct": 20}}, r"controller\.classifier\.shape_hysteresis_pct: must be smaller"),
    ({"classifier": {"span_drones": ["cf1"]}}, r"controller\.classifier\.span_drones: must have 2 items"),
    ({"classifier": {"patterns": {"extended_increasng": "EI"}}},
     r"controller\.classifier\.patterns\.extended_increasng: unknown key; did you mean 'extended_increasing'\?"),
    ({"classifier": {"patterns": {"extended_increasing": "XX"}}},
     r"controller\.classifier\.patterns\.extended_increasing: unknown pattern 'XX'; use one of CD, CI, CC, ED, EI, EC"),
])
def test_bad_controller_config_names_the_key_and_the_fix(mapping, message):
    with pytest.raises(ConfigError, match=message):
        ControllerParams.from_mapping(mapping)


def test_pattern_names_map_to_protocol_ids():
    patterns = PatternMap.from_mapping({"regular_constant": "custom1", "extended_increasing": "EC"})
    from swarmtouch.controller.classifier import Shape, Trend
    assert patterns.pattern(Shape.REGULAR, Trend.CONSTANT) == CUSTOM_PATTERN_BASE + 1
    assert patterns.pattern(Shape.EXTENDED, Trend.INCREASING) == PatternId.EC
    assert patterns.pattern(Shape.CONTRACTED, Trend.DECREASING) == PatternId.CD
    assert patterns.pattern(Shape.REGULAR, Trend.INCREASING) == PatternId.NONE
    with pytest.raises(ValueError, match="regular_constant: custom slot 99: expected 0..3"):
        PatternMap(regular_constant="custom99")
    with pytest.raises(ValueError, match="regular_constant: pattern 'custom:1': write 'custom1'"):
        PatternMap(regular_constant="custom:1")  # the old config spelling, refused with the one spelling


def test_a_whole_config_file_builds_a_controller(tmp_path):
    path = tmp_path / "swarmtouch.toml"
    path.write_text(textwrap.dedent("""
        [formation]
        builtin = "rhombus"
        side_m = 0.6
        [controller]
        tick_s = 0.01
        [controller.safety]
        min_separation_m = 0.3
        [controller.classifier]
        metric = "span"
        span_drones = ["cf1", "cf4"]
        span_axis = "x"
    """))
    formation, params = load_controller_config(path)
    assert formation == rhombus(0.6)
    assert params.tick_s == 0.01 and params.safety.min_separation_m == 0.3
    assert params.classifier.span_drones == ("cf1", "cf4")
    controller = FormationController.from_config(path)
    assert controller.classifier.nominal_m == pytest.approx(0.6 * 2 ** 0.5)


@pytest.mark.parametrize("document, message", [
    ({}, r"formation: missing; add a \[formation\] table"),
    ({"formation": {"builtin": "rhombus"}, "controller": {"classifier": {"metric": "span", "span_drones": ["cf1", "cf9"]}}},
     r"controller\.classifier\.span_drones: unknown drone 'cf9'"),
    ({"formation": {"builtin": "rhombus"}, "controller": {"classifier": {"metric": "span", "span_drones": ["cf2", "cf3"],
                                                                         "span_axis": "x"}}},
     r"controller\.classifier: the nominal span is 0\.0000 m"),
])
def test_a_config_the_classifier_cannot_use_is_rejected_before_flight(document, message):
    with pytest.raises(ConfigError, match=message):
        load_controller_config(document)
