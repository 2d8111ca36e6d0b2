"""The trial order: balanced, randomised from a seed, no immediate repeats unless unavoidable."""

from __future__ import annotations

import itertools
from collections import Counter

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmtouch.study.design import can_follow, trial_order

SIX = ("CD", "CI", "CC", "ED", "EI", "EC")


def repeats_in_a_row(order) -> int:
    return sum(a == b for a, b in zip(order, order[1:]))


@pytest.mark.parametrize("mode", ["shuffled", "blocked"])
@given(names=st.lists(st.sampled_from("ABCDEFGHIJ"), min_size=2, max_size=8, unique=True),
       repeats=st.integers(1, 12), seed=st.integers(0, 2**32))
@settings(max_examples=150, deadline=None)
def test_every_pattern_exactly_repeats_times_and_never_twice_in_a_row(mode, names, repeats, seed):
    order = trial_order(names, repeats, seed, mode)
    assert Counter(order) == {name: repeats for name in names}
    assert repeats_in_a_row(order) == 0


@pytest.mark.parametrize("mode", ["shuffled", "blocked"])
def test_same_seed_same_order_and_another_seed_another(mode):
    order = trial_order(SIX, 10, seed=42, mode=mode)
    assert trial_order(SIX, 10, seed=42, mode=mode) == order
    assert trial_order(SIX, 10, seed=43, mode=mode) != order


def test_the_order_of_a_seed_does_not_change_between_versions():
    # Resumed sessions read the order from their plan, but a seed in a paper must keep meaning this order.
    assert trial_order(SIX, 2, seed=2018) == ("ED", "CD", "EI", "CC", "CD", "ED", "CI", "CC", "EC", "CI", "EC", "EI")
    assert trial_order(SIX, 2, seed=2018, mode="blocked") == \
        ("ED", "CC", "EC", "CD", "CI", "EI", "CC", "EI", "EC", "CI", "ED", "CD")


def test_blocked_order_plays_each_pattern_once_per_block():
    order = trial_order(SIX, 10, seed=7, mode="blocked")
    for block in range(10):
        assert sorted(order[block * 6:(block + 1) * 6]) == sorted(SIX)


def test_shuffled_order_is_not_blocked():
    blocks = [trial_order(SIX, 10, seed=s)[:6] for s in range(20)]
    assert any(len(set(first)) < 6 for first in blocks)


def test_shuffled_positions_are_spread_over_patterns():
    # Over many seeds every pattern comes first about as often: no pattern is favoured.
    firsts = Counter(trial_order(SIX, 10, seed=s)[0] for s in range(600))
    assert set(firsts) == set(SIX) and min(firsts.values()) > 60


def test_one_pattern_repeats_because_nothing_else_is_left():
    assert trial_order(["CD"], 3, seed=1) == ("CD", "CD", "CD")


def _brute_force_can_follow(counts: dict[str, int], previous: str | None) -> bool:
    items = [name for name, n in counts.items() for _ in range(n)]
    return any(all(a != b for a, b in zip((previous, *order), order)) for order in set(itertools.permutations(items)))


@given(counts=st.dictionaries(st.sampled_from("ABC"), st.integers(0, 3), min_size=1),
       previous=st.sampled_from(["A", "B", "C", None]))
@settings(max_examples=200, deadline=None)
def test_can_follow_agrees_with_trying_every_arrangement(counts, previous):
    assert can_follow(counts, previous) == _brute_force_can_follow(counts, previous)


@pytest.mark.parametrize("names, repeats, mode, message", [
    ([], 10, "shuffled", r"^patterns: must name at least one pattern, each once, got \[\]$"),
    (["CD", "CD"], 10, "shuffled", "each once, got \\['CD', 'CD'\\]"),
    (["CD", "EI"], 0, "shuffled", r"^repeats: must be a whole number >= 1, got 0$"),
    (["CD", "EI"], 2, "williams", r"^order: must be one of shuffled, blocked, latin, got 'williams'$"),
])
def test_bad_design_arguments_say_what_is_wrong(names, repeats, mode, message):
    with pytest.raises(ValueError, match=message):
        trial_order(names, repeats, 1, mode)


@pytest.mark.parametrize("options, message", [
    ({"iti_ms": -1}, r"^iti_ms: must be >= 0, got -1$"),
    ({"end_margin_s": 0.0}, r"^end_margin_s: must be > 0, got 0\.0$"),
    ({"poll_s": -0.1}, r"^poll_s: must be > 0, got -0\.1$"),
])
def test_bad_run_options_name_the_option(options, message):
    from swarmtouch.study.runner import RunOptions

    with pytest.raises(ValueError, match=message):
        RunOptions(**options)
