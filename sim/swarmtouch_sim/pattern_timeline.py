"""What the glove's motors should do when it plays a pattern, and how far a measurement is off.

The expected timeline comes from the protocol spec's data (``BUILTIN_PATTERNS``, ``LEVELS``),
played the way the firmware's player defines it: for each step, the fingers with a level start
together (optionally with a full-duty start kick), stay at their level's duty for the step's
``duration_ms``, then every motor is off for ``gap_ms``; then the next step, then repeats.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from swarmtouch import protocol

FULL_DUTY = 255


@dataclass(frozen=True)
class DutyChange:
    """Motor ``motor`` is driven at ``duty`` (0..255) from ``t_ms`` on."""

    motor: int
    t_ms: float
    duty: float


@dataclass(frozen=True)
class EdgeError:
    """One expected duty change paired with the measured one.

    Attributes
    ----------
    motor : int
        Motor index (finger number - 1).
    expected : DutyChange
    measured : DutyChange
    """

    motor: int
    expected: DutyChange
    measured: DutyChange

    @property
    def time_error_ms(self) -> float:
        """Measured minus expected time [ms]; positive = late."""
        return self.measured.t_ms - self.expected.t_ms

    @property
    def duty_error(self) -> float:
        """Measured minus expected duty, as a fraction of full duty (0.01 = 1 % duty)."""
        return (self.measured.duty - self.expected.duty) / FULL_DUTY


class TimelineMismatch(AssertionError):
    """The measured changes cannot be paired with the expected ones (a change is missing or extra)."""


def default_duties() -> tuple[tuple[int, ...], ...]:
    """The spec's default duty per motor and level: ``duties[motor][level]`` (level 0 = off)."""
    per_level = tuple(level.default_duty for level in sorted(protocol.LEVELS, key=lambda lv: lv.value))
    return tuple(per_level for _ in range(protocol.MOTOR_COUNT))


def duties_from_calibration(duty: Sequence[int]) -> tuple[tuple[int, ...], ...]:
    """``duties[motor][level]`` from a SetCalibration/Calibration ``duty`` field (motor-major, levels low..high)."""
    active = len(protocol.LEVELS) - 1
    if len(duty) != protocol.MOTOR_COUNT * active:
        raise ValueError(f"a calibration has {protocol.MOTOR_COUNT * active} duties (motor-major), got {len(duty)}")
    return tuple((0, *duty[m * active:(m + 1) * active]) for m in range(protocol.MOTOR_COUNT))


def pattern_duration_ms(steps: Sequence[protocol.Step], repeat: int = 1) -> int:
    """How long ``repeat`` plays of ``steps`` last, gaps included [ms]."""
    return repeat * sum(step.duration_ms + step.gap_ms for step in steps)


def expected_timeline(
    steps: Sequence[protocol.Step],
    start_ms: float,
    *,
    repeat: int = 1,
    duties: Sequence[Sequence[int]] | None = None,
    kick_ms: int = 0,
) -> tuple[tuple[DutyChange, ...], ...]:
    """The duty changes of every motor when ``steps`` start playing at ``start_ms``.

    Parameters
    ----------
    steps : sequence of protocol.Step
        The pattern, e.g. ``protocol.BUILTIN_PATTERNS["CD"].steps``.
    start_ms : float
        When the player starts (the Play frame's arrival).
    repeat : int
        Number of plays (a looping pattern: as many as the window needs).
    duties : duties[motor][level], optional
        The calibration; the spec's defaults when omitted.
    kick_ms : int
        Full-duty start kick at each pulse onset, 0 = none.

    Returns
    -------
    tuple of tuple of DutyChange
        Per motor, the changes in time order; a motor that never changes has an empty tuple.
        Only real changes are listed (a motor idle in a step does not "turn off" again).
    """
    if repeat < 1:
        raise ValueError(f"repeat = {repeat}: give the number of plays (>= 1); for a looping pattern, enough plays to cover the window")
    duties = default_duties() if duties is None else duties
    changes: list[list[DutyChange]] = [[] for _ in range(protocol.MOTOR_COUNT)]
    current = [0.0] * protocol.MOTOR_COUNT

    def drive(t_ms: float, wanted: Sequence[float]) -> None:
        for motor, duty in enumerate(wanted):
            if duty != current[motor]:
                current[motor] = duty
                changes[motor].append(DutyChange(motor, t_ms, duty))

    t_ms = start_ms
    for _ in range(repeat):
        for step in steps:
            on = [float(duties[m][level]) if level else 0.0 for m, level in enumerate(step.levels)]
            kick = min(kick_ms, step.duration_ms)
            if kick:
                drive(t_ms, [FULL_DUTY if d else 0.0 for d in on])
            drive(t_ms + kick, on)
            drive(t_ms + step.duration_ms, [0.0] * protocol.MOTOR_COUNT)
            t_ms += step.duration_ms + step.gap_ms
    return tuple(tuple(c) for c in changes)


def pair_edges(
    measured: Sequence[Sequence[DutyChange]],
    expected: Sequence[Sequence[DutyChange]],
) -> list[EdgeError]:
    """Pair measured and expected changes motor by motor, in order.

    Raises
    ------
    TimelineMismatch
        If a motor has a different number of changes than expected; the message lists both.
    """
    pairs: list[EdgeError] = []
    for motor, (got, want) in enumerate(zip(measured, expected, strict=True)):
        if len(got) != len(want):
            raise TimelineMismatch(
                f"motor {motor} ({protocol.FINGERS[motor].name}): expected {len(want)} duty changes, measured {len(got)}\n"
                f"  expected: {_describe(want)}\n  measured: {_describe(got)}"
            )
        pairs.extend(EdgeError(motor, w, g) for w, g in zip(want, got))
    return pairs


def _describe(changes: Sequence[DutyChange]) -> str:
    return ", ".join(f"{c.t_ms:.2f} ms -> {c.duty:.1f}" for c in changes) or "none"
