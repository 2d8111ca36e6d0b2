"""The study's pattern set: built-ins by default, custom ones from a file, one key each."""

from __future__ import annotations

import pytest

from swarmtouch import protocol
from swarmtouch.links.glove.patterns import parse_custom_patterns
from swarmtouch.study.patterns import StudyPattern, StudyPatternError, study_patterns

CUSTOM = parse_custom_patterns({"patterns": [
    {"slot": 0, "name": "EI-stronger", "steps": [{"fingers": [3], "level": "mid"}, {"fingers": [1, 5], "level": "high"}]},
    {"slot": 2, "name": "pulse", "steps": [{"fingers": [2, 4], "level": "low", "duration_ms": 100, "gap_ms": 0}]},
]})


def test_default_set_is_the_six_builtins_in_the_papers_order_on_keys_1_to_6():
    patterns = study_patterns(None)
    assert [(p.name, p.key, p.pattern_id) for p in patterns] == [
        ("CD", "1", 1), ("CI", "2", 2), ("CC", "3", 3), ("ED", "4", 4), ("EI", "5", 5), ("EC", "6", 6)]
    assert patterns[0].description == "contracted, decreasing" and patterns[0].slot is None
    assert patterns[4].steps == protocol.BUILTIN_PATTERNS["EI"].steps
    assert patterns[4].duration_ms == 200 + 300 + 300 + 3 * protocol.GAP_MS


def test_a_subset_takes_its_keys_in_the_order_given():
    patterns = study_patterns(["ei", "EC", "cd"], keys="JKL")
    assert [(p.name, p.key) for p in patterns] == [("EI", "j"), ("EC", "k"), ("CD", "l")]


def test_a_pattern_file_gives_its_patterns_and_they_mix_with_builtins():
    assert [(p.name, p.pattern_id, p.slot) for p in study_patterns(None, CUSTOM)] == [
        ("EI-stronger", protocol.CUSTOM_PATTERN_BASE, 0), ("pulse", protocol.CUSTOM_PATTERN_BASE + 2, 2)]
    mixed = study_patterns(["EI", "ei-stronger", "custom2"], CUSTOM)
    assert [p.name for p in mixed] == ["EI", "EI-stronger", "pulse"]
    assert mixed[2].description == "custom slot 2" and mixed[2].duration_ms == 100


def test_a_pattern_survives_the_plan_file():
    for pattern in study_patterns(["EI", "pulse"], CUSTOM):
        assert StudyPattern.from_dict(pattern.to_dict()) == pattern


@pytest.mark.parametrize("names, keys, custom, message", [
    (["CD", "XX"], None, (), r"unknown pattern 'XX'.*\(custom patterns need --pattern-file\)"),
    (["CD", "cd"], None, (), "listed twice"),
    (["CD"], None, (), "needs at least two"),
    (["CD", "EI"], "1", (), "gives 1 keys for 2 patterns"),
    (["CD", "EI"], "11", (), "uses a key twice"),
    (["CD", "EI"], "1p", (), "'p' is kept for pause"),
    (["CD", "EI"], "q1", (), "'q' is kept for quit"),
    (["CD", "EI"], "1 ", (), "cannot be typed as one visible key"),
])
def test_unusable_sets_and_keys_say_how_to_fix_them(names, keys, custom, message):
    with pytest.raises(StudyPatternError, match=message):
        study_patterns(names, custom, keys)


def test_a_custom_pattern_named_like_a_builtin_is_refused():
    clash = parse_custom_patterns({"patterns": [{"slot": 1, "name": "ei", "steps": [{"fingers": [3], "level": "low"}]}]})
    with pytest.raises(StudyPatternError, match="has the name of a built-in pattern: rename it"):
        study_patterns(None, clash)


def test_more_than_nine_patterns_need_their_own_keys():
    many = parse_custom_patterns({"patterns": [{"slot": s, "name": f"n{s}", "steps": [{"fingers": [3], "level": "low"}]}
                                               for s in range(protocol.MAX_CUSTOM_PATTERNS)]})
    paper_six = [name for name, p in protocol.BUILTIN_PATTERNS.items() if p.side == "none"]
    names = [*paper_six, *(p.name for p in many)]
    with pytest.raises(StudyPatternError, match="need --keys"):
        study_patterns(names, many)
    assert len(study_patterns(names, many, keys="abcdefghij")) == 10


def test_default_study_is_the_papers_six_and_side_patterns_are_chosen_by_name():
    assert [p.name for p in study_patterns(None)] == ["CD", "CI", "CC", "ED", "EI", "EC"]
    sides = study_patterns(["CL", "CR", "EL", "ER"])
    assert [p.key for p in sides] == ["1", "2", "3", "4"]
    assert [p.description for p in sides] == ["contracted, pushed left", "contracted, pushed right",
                                              "extended, pushed left", "extended, pushed right"]
    assert sides[0].steps == protocol.BUILTIN_PATTERNS["CL"].steps
