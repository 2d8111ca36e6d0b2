"""Value ranges: every config table refuses NaN, infinity and absurd values, naming the key, the
allowed range and the value, in one message format (``paramsets.ranged``)."""

from __future__ import annotations

import copy
import dataclasses
import math
import tomllib
import types
import typing
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmtouch.controller.classifier import ClassifierParams
from swarmtouch.controller.formation_controller import ControllerParams
from swarmtouch.controller.hand_velocity import HandVelocityParams
from swarmtouch.controller.impedance import ImpedanceParams
from swarmtouch.links.crazyflie.config import SwarmLinkConfig
from swarmtouch.links.glove.config import GloveLinkConfig, SerialTransportConfig
from swarmtouch.mocap.motioncapture_source import MotionCaptureConfig
from swarmtouch.mocap.natnet_source import NatNetConfig
from swarmtouch.mocap.replay_source import ReplayConfig, SyntheticConfig
from swarmtouch.paramsets import ConfigError, from_mapping
from swarmtouch.runtime.config import FlightParams, LoopParams, load_runtime_config
from swarmtouch.controller.safety import SafetyParams

EXAMPLE = Path(__file__).resolve().parents[2] / "host" / "swarmtouch" / "configs" / "paper_lab.toml"
DOCUMENT = tomllib.loads(EXAMPLE.read_text())

CONFIG_CLASSES = {
    LoopParams: {}, FlightParams: {}, ImpedanceParams: {}, HandVelocityParams: {}, SafetyParams: {},
    ClassifierParams: {}, ControllerParams: {}, SwarmLinkConfig: {}, NatNetConfig: {}, SyntheticConfig: {},
    MotionCaptureConfig: {"backend": "mock"}, ReplayConfig: {"path": __file__},
}


def _float_fields():
    """(class, base mapping, field, tuple length or 0) of every float field of every config table."""
    rows = []
    for cls, base in CONFIG_CLASSES.items():
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            hint = hints[f.name]
            args = [a for a in typing.get_args(hint) if a is not type(None)]
            optional_float = typing.get_origin(hint) in (typing.Union, types.UnionType) and args == [float]
            if hint is float or optional_float:
                rows.append((cls, base, f.name, 0))
            elif typing.get_origin(hint) is tuple and args and all(a is float for a in args):
                rows.append((cls, base, f.name, len(args)))
    return rows


FLOAT_FIELDS = _float_fields()


def test_the_property_covers_every_table():
    assert len(FLOAT_FIELDS) >= 50
    assert {cls for cls, *_ in FLOAT_FIELDS} == set(CONFIG_CLASSES)


@settings(max_examples=200, deadline=None)
@given(row=st.sampled_from(FLOAT_FIELDS), bad=st.sampled_from([math.nan, math.inf, -math.inf]), data=st.data())
def test_nan_or_infinity_in_any_float_field_is_refused_naming_its_key(row, bad, data):
    cls, base, name, length = row
    if length:
        index = data.draw(st.integers(0, length - 1))
        value = [0.5] * length
        value[index] = bad
        key = rf"sec\.{name}(\[{index}\])?"
    else:
        value, key = bad, rf"sec\.{name}"
    with pytest.raises(ConfigError, match=rf"^{key}: must be a finite number"):
        from_mapping(cls, {**base, name: value}, "sec")


def _edited(edit) -> dict:
    document = copy.deepcopy(DOCUMENT)
    edit(document)
    return document


@pytest.mark.parametrize("edit, message", [
    # infinite timeouts
    (lambda d: d["swarm_link"].update(connect_timeout_s=math.inf),
     r"^swarm_link\.connect_timeout_s: must be a finite"),
    (lambda d: d["mocap"].update(connect_timeout_s=math.inf), r"^mocap\.connect_timeout_s: must be a finite number"),
    (lambda d: d["loop"].update(mocap_wait_s=math.inf), r"^loop\.mocap_wait_s: must be a finite number"),
    (lambda d: d["flight"].update(land_timeout_s=1e9),
     r"^flight\.land_timeout_s: must be > 0 and <= 600, got 1000000000\.0"),
    # negative or NaN durations and thresholds
    (lambda d: d["loop"].update(guidance_s=-1.0),
     r"^loop\.guidance_s: must be >= 0 and <= 86400, got -1\.0 \(0 = until"),
    (lambda d: d["loop"].update(status_period_s=math.nan), r"^loop\.status_period_s: must be a finite number"),
    (lambda d: d["swarm_link"].update(min_landing_duration_s=-1.0),
     r"^swarm_link\.min_landing_duration_s: must be > 0"),
    (lambda d: d["swarm_link"].update(notify_stop_remain_valid_ms=-5),
     r"^swarm_link\.notify_stop_remain_valid_ms: must be"),
    (lambda d: d.setdefault("controller", {}).setdefault("classifier", {}).update(extended_above_pct=math.nan),
     r"^controller\.classifier\.extended_above_pct: must be a finite number"),
    (lambda d: d.setdefault("controller", {}).setdefault("classifier", {}).update(contracted_below_pct=100.0),
     r"^controller\.classifier\.contracted_below_pct: must be > 0 and < 100, got 100\.0"),
    (lambda d: d.setdefault("controller", {}).setdefault("classifier", {}).update(min_hold_s=-0.1),
     r"^controller\.classifier\.min_hold_s: must be >= 0"),
    # absurd impedance and filter parameters
    (lambda d: d["formation"].setdefault("impedance", {}).update(mass_kg=1e9),
     r"^formation\.impedance\.mass_kg: must be > 0 and <= 100, got 1000000000\.0 \(paper 1\.9\)"),
    (lambda d: d["formation"].setdefault("impedance", {}).update(stiffness_n_per_m=2e6),
     r"^formation\.impedance\.stiffness_n_per_m: must be > 0 and <= 10000"),
    (lambda d: d["formation"].setdefault("impedance", {}).update(velocity_gain_n_s_per_m=-1e6),
     r"^formation\.impedance\.velocity_gain_n_s_per_m: must be >= -1000 and <= 1000"),
    (lambda d: d["formation"].setdefault("impedance", {}).update(limit_m=50.0),
     r"^formation\.impedance\.limit_m: must be > 0 and <= 10, got 50\.0"),
    (lambda d: d.setdefault("controller", {}).setdefault("hand", {}).update(bandwidth_hz=1e6),
     r"^controller\.hand\.bandwidth_hz: must be > 0 and <= 50"),
    (lambda d: d.setdefault("controller", {}).setdefault("classifier", {}).update(filter_bandwidth_hz=0.0),
     r"^controller\.classifier\.filter_bandwidth_hz: must be > 0"),
    (lambda d: d.setdefault("controller", {}).setdefault("hand", {}).update(reacquire_after_frames=10**9),
     r"^controller\.hand\.reacquire_after_frames: must be >= 1 and <= 1000, got 1000000000$"),
    # geofence floor below 0
    (lambda d: d.setdefault("controller", {}).setdefault("safety", {}).update(geofence_min_m=[-2.5, -2.5, -0.5]),
     r"^controller\.safety\.geofence_min_m\[2\]: must be >= 0 and <= 100, got -0\.5 \(the floor is at z = 0\)"),
    (lambda d: d.setdefault("controller", {}).setdefault("safety", {}).update(geofence_max_m=[1e6, 2.5, 2.5]),
     r"^controller\.safety\.geofence_max_m\[0\]: must be >= -100 and <= 100"),
    # formations: a builtin of a million drones or a kilometre-wide rhombus is a typo
    (lambda d: d.update(formation={"builtin": "line", "n": 10**6}), r"^formation\.n: must be >= 1 and <= 256"),
    (lambda d: d.update(formation={"builtin": "rhombus", "side_m": 1e9}), r"^formation\.side_m: must be > 0 and <= 20"),
    # glove link
    (lambda d: d["glove"].update(link_timeout_ms=10**9), r"^glove\.link_timeout_ms: must be >= 1 and <= 600000"),
    (lambda d: d["glove"].update(baud=10**9), r"^glove\.baud: must be >= 1 and <= 4000000"),
])
def test_values_out_of_range_are_refused_with_the_key_range_and_value(edit, message):
    with pytest.raises(ConfigError, match=message):
        load_runtime_config(_edited(edit))


def test_nan_centres_and_offsets_of_motion_sources_are_refused():
    with pytest.raises(ConfigError, match=r"^mocap\.center_m(\[1\])?: must be a finite number"):
        load_runtime_config(_edited(lambda d: d.update(mocap={"type": "synthetic", "center_m": [0.0, math.nan, 1.0]})))
    with pytest.raises(ConfigError, match=r"^mocap\.offset_m\[0\]: must be >= -100 and <= 100, got 1e\+300"):
        load_runtime_config(_edited(lambda d: d.update(mocap={"type": "replay", "path": __file__,
                                                               "offset_m": [1e300, 0.0, 0.0]})))


def test_a_formation_offset_out_of_the_room_is_refused():
    def far_offset(d):
        d["formation"] = {"drones": ["cf1", "cf2", "cf3", "cf4"], "links": [
            {"child": n, "parent": "hand", "offset_m": [-0.5, 1e9 if n == "cf4" else 0.0, 0.0]}
            for n in ("cf1", "cf2", "cf3", "cf4")]}
    with pytest.raises(ConfigError, match=r"^formation\.links\[3\]\.offset_m\[1\]: must be >= -100 and <= 100"):
        load_runtime_config(_edited(far_offset))


def test_a_nan_formation_offset_is_refused():
    def nan_offset(d):
        d["formation"] = {"drones": ["cf1", "cf2", "cf3", "cf4"], "links": [
            {"child": n, "parent": "hand", "offset_m": [math.nan if n == "cf3" else -0.5, 0.0, 0.0]}
            for n in ("cf1", "cf2", "cf3", "cf4")]}
    with pytest.raises(ConfigError, match=r"^formation\.links\[2\]\.offset_m"):
        load_runtime_config(_edited(nan_offset))


@pytest.mark.parametrize("build, message", [
    (lambda: ImpedanceParams(mass_kg=1e9), r"^mass_kg: must be > 0 and <= 100"),
    (lambda: SafetyParams(geofence_min_m=(-1.0, -1.0, -0.2)), r"^geofence_min_m\[2\]: must be >= 0"),
    (lambda: LoopParams(guidance_s=math.inf), r"^guidance_s: must be a finite number >= 0"),
    (lambda: SwarmLinkConfig(param_timeout_s=math.nan), r"^param_timeout_s: must be a finite number > 0"),
    (lambda: GloveLinkConfig(SerialTransportConfig("/dev/null"), reply_timeout_ms=10**8),
     r"^reply_timeout_ms: must be"),
])
def test_parameter_sets_built_in_code_obey_the_same_ranges(build, message):
    with pytest.raises(ValueError, match=message):
        build()


def test_glove_range_errors_are_value_errors_like_every_parameter_set():
    with pytest.raises(ValueError, match=r"^max_queued_commands: must be >= 1"):
        GloveLinkConfig(SerialTransportConfig("/dev/null"), max_queued_commands=0)


def test_the_shipped_example_is_inside_every_range():
    load_runtime_config(EXAMPLE)


from swarmtouch.obstacle_field import AvoidanceParams, ObstacleSpec  # noqa: E402

README_SECTIONS = [("loop", LoopParams), ("flight", FlightParams), ("controller", ControllerParams),
                   ("controller.hand", HandVelocityParams), ("controller.safety", SafetyParams),
                   ("controller.classifier", ClassifierParams), ("formation.impedance", ImpedanceParams),
                   ("controller.obstacles", AvoidanceParams), ("obstacles", ObstacleSpec),
                   ("swarm_link", SwarmLinkConfig), ("glove", GloveLinkConfig)]


def test_the_readme_lists_every_declared_range():
    from swarmtouch.links.glove.config import XBeeTransportConfig
    from swarmtouch.paramsets import range_summary

    readme = " ".join((Path(__file__).resolve().parents[2] / "README.md").read_text().split())
    expected = [f"- `[{section}]`: {range_summary(cls)}" for section, cls in README_SECTIONS]
    expected.append(f'- `[glove]` with `transport = "xbee"`: {range_summary(XBeeTransportConfig)}')
    expected.append(f"- `[mocap]`: synthetic {range_summary(SyntheticConfig)}; replay {range_summary(ReplayConfig)};"
                    f" natnet {range_summary(NatNetConfig)}; motioncapture {range_summary(MotionCaptureConfig)}")
    from swarmtouch.controller.formation_config import BUILTIN_COUNT_RANGE, BUILTIN_LENGTH_RANGE, OFFSET_RANGE

    lengths, counts, offsets = BUILTIN_LENGTH_RANGE.interval(), BUILTIN_COUNT_RANGE.interval(), OFFSET_RANGE.interval()
    expected.append(f"- `[formation]`: builtin `side_m`, `hand_distance_m`, `spacing_m` {lengths}; `n`, "
                    f"`rows`, `cols` {counts}; each link's `offset_m` {offsets}")
    missing = [line for line in expected if " ".join(line.split()) not in readme]
    assert not missing, "README.md's value ranges are out of date; put in:\n" + "\n".join(missing)
