"""Which level each glove motor is driven at now, from the pattern the firmware is playing.

The firmware's player (``protocol/swarmtouch.toml``, the same rule the simulator's
``pattern_timeline`` and the plots use): each step drives its fingers at their level for
``duration_ms``, then every motor is off for ``gap_ms``, then the next step; after the last step
of the last repeat every motor is off.  Pure: no clock, no I/O.
"""

from __future__ import annotations

from collections.abc import Sequence

from swarmtouch.protocol import BUILTIN_PATTERNS, MOTOR_COUNT, Step

_OFF: tuple[int, ...] = (0,) * MOTOR_COUNT
_STEPS_BY_ID: dict[int, tuple[Step, ...]] = {p.id: p.steps for p in BUILTIN_PATTERNS.values()}


def pattern_steps(pattern: int, custom: dict[int, Sequence[Step]] | None = None) -> tuple[Step, ...]:
    """The steps pattern id ``pattern`` plays (built-in, or a custom id in ``custom``); () if unknown."""
    if custom and pattern in custom:
        return tuple(custom[pattern])
    return _STEPS_BY_ID.get(int(pattern), ())


def levels_at(steps: Sequence[Step], elapsed_ms: float, repeat: int = 1) -> tuple[int, ...]:
    """Level value (0 off .. 3 high) of each motor ``elapsed_ms`` after the pattern started.

    Parameters
    ----------
    steps : sequence of Step
        The pattern (e.g. ``BUILTIN_PATTERNS["CD"].steps``).
    elapsed_ms : float
        Time since the player started it [ms]; before 0 or after the last repeat all are off.
    repeat : int
        Number of plays.
    """
    period_ms = sum(s.duration_ms + s.gap_ms for s in steps)
    if not steps or period_ms <= 0 or elapsed_ms < 0 or elapsed_ms >= repeat * period_ms:
        return _OFF
    t_ms = elapsed_ms % period_ms
    for step in steps:
        if t_ms < step.duration_ms:
            return tuple(int(v) for v in step.levels)
        t_ms -= step.duration_ms
        if t_ms < step.gap_ms:
            return _OFF
        t_ms -= step.gap_ms
    return _OFF
