"""Pattern names and custom pattern files: the spec's shape, defaults from the spec, clear errors."""

from __future__ import annotations

import pytest

from swarmtouch import protocol
from swarmtouch.links.glove.patterns import (
    PatternFileError,
    load_custom_patterns,
    parse_custom_patterns,
    pattern_id,
    pattern_name,
)


def test_names_and_ids_resolve_both_ways():
    assert pattern_id("ei") == pattern_id("EI") == pattern_id(protocol.PatternId.EI) == pattern_id("5") == 5
    assert pattern_id("custom2") == protocol.CUSTOM_PATTERN_BASE + 2
    assert [pattern_name(i) for i in (0, 1, 34, 255, 99)] == ["none", "CD", "custom2", "test-motor", "#99"]
    with pytest.raises(ValueError, match="unknown pattern 'EX'; use one of CD, CI, CC, ED, EI, EC"):
        pattern_id("EX")
    with pytest.raises(ValueError, match="custom slot 7"):
        pattern_id("custom7")


def test_every_name_the_logs_print_parses_back_to_its_id():
    """One spelling: what pattern_name writes (logs, status, the CLI) is what configs and play() read."""
    ids = [0, *(p.id for p in protocol.BUILTIN_PATTERNS.values()),
           *range(protocol.CUSTOM_PATTERN_BASE, protocol.CUSTOM_PATTERN_BASE + protocol.MAX_CUSTOM_PATTERNS)]
    assert [pattern_id(pattern_name(i)) for i in ids] == ids


@pytest.mark.parametrize("name, message", [
    ("custom:1", "pattern 'custom:1': write 'custom1' (one spelling in configs, logs and on the command line"),
    ("custom9", "custom slot 9: expected 0..3"),
    ("EX", "unknown pattern 'EX'; use one of CD, CI, CC, ED, EI, EC, CL, CR, EL, ER, none, custom0..custom3"),
    ("XX", "unknown pattern 'XX'"),
    ("custom", "unknown pattern 'custom'"),
    ("256", "expected a pattern name or an id 0..255"),
])
def test_bad_pattern_names_say_what_to_write(name, message):
    with pytest.raises(ValueError) as caught:
        pattern_id(name)
    assert message in str(caught.value)


def test_the_classifier_config_uses_the_same_parser():
    from swarmtouch.controller.classifier import PatternMap, Shape, Trend

    patterns = PatternMap.from_mapping({"regular_constant": "custom3", "extended_constant": "none"})
    assert patterns.pattern(Shape.REGULAR, Trend.CONSTANT) == pattern_id("custom3")
    assert patterns.pattern(Shape.EXTENDED, Trend.CONSTANT) == pattern_id("none") == protocol.PatternId.NONE


def test_fingers_and_level_take_the_levels_pulse_and_the_spec_gap_by_default():
    (pattern,) = parse_custom_patterns({"patterns": [{"slot": 2, "steps": [{"fingers": [1, 5], "level": "low"}]}]})
    assert pattern.steps == (protocol.Step((1, 0, 0, 0, 1), 200, protocol.GAP_MS),)
    assert pattern.pattern_id == protocol.CUSTOM_PATTERN_BASE + 2 and pattern.name == "custom2"


def test_a_spec_pattern_copied_into_a_file_gives_the_builtin_steps(tmp_path):
    path = tmp_path / "ei.toml"
    path.write_text('[[patterns]]\nslot = 0\nname = "EI"\nsteps = [\n'
                    '  { fingers = [3], level = "low" },\n  { fingers = [2, 4], level = "mid" },\n'
                    '  { fingers = [1, 5], level = "high" },\n]\n')
    assert load_custom_patterns(path)[0].steps == protocol.BUILTIN_PATTERNS["EI"].steps


@pytest.mark.parametrize("document, message", [
    ({}, "no [[patterns]] table"),
    ({"pattern": []}, "unknown table 'pattern'"),
    ({"patterns": [{"steps": []}]}, "patterns[0]: add slot = 0..3"),
    ({"patterns": [{"slot": 4, "steps": []}]}, "patterns[0].slot: 4: expected an integer 0..3"),
    ({"patterns": [{"slot": 0, "steps": []}]}, "steps must list 1..8 steps"),
    ({"patterns": [{"slot": 0, "steps": [{"fingers": [6], "level": "low"}]}]}, "steps[0].fingers: 6: expected an integer 1..5"),
    ({"patterns": [{"slot": 0, "steps": [{"fingers": [1]}]}]}, "fingers and level go together"),
    ({"patterns": [{"slot": 0, "steps": [{"levels": ["low"] * 4}]}]}, "levels must list 5 levels"),
    ({"patterns": [{"slot": 0, "steps": [{"fingers": [1], "level": "low", "levels": ["low"] * 5}]}]},
     "give either fingers + level, or levels"),
    ({"patterns": [{"slot": 0, "steps": [{"fingers": [1], "level": "low", "duration": 5}]}]}, "unknown key 'duration'"),
    ({"patterns": [{"slot": 0, "steps": [{"fingers": [1], "level": "low", "gap_ms": 70000}]}]},
     "gap_ms: 70000: expected an integer 0..65535"),
    ({"patterns": [{"slot": 1, "steps": [{"fingers": [1], "level": "low"}]},
                   {"slot": 1, "steps": [{"fingers": [2], "level": "low"}]}]}, "slot 1 is already used"),
])
def test_malformed_files_say_where_and_what_to_fix(document, message):
    with pytest.raises(PatternFileError) as caught:
        parse_custom_patterns(document, "my.toml")
    assert message in str(caught.value) and str(caught.value).startswith("my.toml")


def test_unreadable_or_invalid_toml_names_the_file(tmp_path):
    with pytest.raises(PatternFileError, match="cannot read"):
        load_custom_patterns(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[[patterns]\n")
    with pytest.raises(PatternFileError, match="bad.toml is not valid TOML"):
        load_custom_patterns(bad)
