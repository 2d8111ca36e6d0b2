"""Enum members from wire numbers that may be unknown (a newer glove, a corrupted log).

The one place that turns a number into an enum member or a printable name: through the enum's
own lookup (``EnumType(value)``), not its private ``_value2member_map_``.
"""

from __future__ import annotations

from enum import Enum
from typing import TypeVar

E = TypeVar("E", bound=Enum)


def member_or_none(enum_type: type[E], value: object) -> E | None:
    """The member of ``enum_type`` whose value is ``value``, or None if it has none.

    Examples
    --------
    >>> from enum import IntEnum
    >>> class Kind(IntEnum):
    ...     START = 1
    >>> member_or_none(Kind, 1), member_or_none(Kind, 9)
    (<Kind.START: 1>, None)
    """
    try:
        return enum_type(value)
    except ValueError:
        return None


def name_or_number(enum_type: type[Enum], value: object) -> str:
    """The member's name for ``value``, or ``value`` as text if ``enum_type`` has no such member
    (so an unknown number still shows in logs and counters).

    Examples
    --------
    >>> from enum import IntEnum
    >>> class Kind(IntEnum):
    ...     START = 1
    >>> name_or_number(Kind, 1), name_or_number(Kind, 9)
    ('START', '9')
    """
    member = member_or_none(enum_type, value)
    return member.name if member is not None else str(value)
