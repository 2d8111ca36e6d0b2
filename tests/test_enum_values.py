"""Wire numbers to enum members or names, unknown numbers included (swarmtouch.enum_values)."""

from __future__ import annotations

import doctest

from swarmtouch import enum_values, protocol
from swarmtouch.enum_values import member_or_none, name_or_number


def test_known_numbers_give_members_and_names():
    for member in protocol.NackReason:
        assert member_or_none(protocol.NackReason, int(member)) is member
    assert name_or_number(protocol.EventKind, int(protocol.EventKind.WATCHDOG)) == "WATCHDOG"


def test_an_unknown_number_gives_none_and_its_digits():
    unknown = max(int(m) for m in protocol.EventKind) + 1
    assert member_or_none(protocol.EventKind, unknown) is None
    assert name_or_number(protocol.EventKind, unknown) == str(unknown)


def test_the_docstring_examples_hold():
    assert doctest.testmod(enum_values).failed == 0
