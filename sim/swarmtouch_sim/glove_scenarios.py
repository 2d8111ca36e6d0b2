"""Ready-made host sessions for the simulated glove, shared by the simavr tests and benchmarks."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from swarmtouch import protocol

from swarmtouch_sim.pattern_timeline import EdgeError, expected_timeline, pair_edges, pattern_duration_ms
from swarmtouch_sim.simavr_glove import GloveRun, GloveScript, Transmission

BOOT_MS = 20.0
"""First transmission time: the firmware enables its UART receiver well before (about 0.5 ms)."""


@dataclass(frozen=True)
class PlayedPattern:
    """A built-in pattern the script asks the glove to play once."""

    pattern: protocol.BuiltinPattern
    play: Transmission
    window_end_ms: float
    """Nothing of this pattern happens after this time (the next Play is due then)."""


@dataclass(frozen=True)
class Scenario:
    """A script, the patterns it plays, and how long to simulate."""

    script: GloveScript
    plays: tuple[PlayedPattern, ...]
    duration_ms: float


def builtin_patterns_in_sequence(
    names: Sequence[str] | None = None,
    *,
    start_ms: float = BOOT_MS,
    pause_ms: float = 100.0,
    priority: int = 1,
) -> Scenario:
    """Play built-in patterns one after the other, each once, with heartbeats keeping the link up.

    Parameters
    ----------
    names : sequence of str, optional
        Pattern names (``"CD"``...); all built-in patterns in spec order by default.
    start_ms : float
        When the first Play is due; shift it by fractions of a millisecond to sample other
        phases of the firmware's millisecond clock.
    pause_ms : float
        Silence between the end of one pattern (its last gap) and the next Play.
    """
    names = list(protocol.BUILTIN_PATTERNS) if names is None else list(names)
    script = GloveScript()
    plays = []
    t_ms = start_ms
    for name in names:
        pattern = protocol.BUILTIN_PATTERNS[name]
        play = script.send(t_ms, protocol.Play(pattern=pattern.id, repeat=1, priority=priority))
        t_ms += pattern_duration_ms(pattern.steps) + pause_ms
        plays.append(PlayedPattern(pattern, play, t_ms))
    script.heartbeats(start_ms + protocol.HEARTBEAT_PERIOD_MS, t_ms)
    return Scenario(script, tuple(plays), t_ms + 20.0)


def pattern_edge_errors(run: GloveRun, played: PlayedPattern, *, repeat: int = 1, until_ms: float | None = None) -> list[EdgeError]:
    """Pair the measured duty changes of ``played`` with the spec's, timed from the Play frame's arrival.

    Parameters
    ----------
    repeat : int
        Plays to expect (for a looping pattern, enough to cover the window).
    until_ms : float, optional
        Only compare changes before this time (defaults to the pattern's window end).

    Raises
    ------
    pattern_timeline.TimelineMismatch
        If a motor has missing or extra changes.
    """
    start_ms = run.arrival(played.play).last_ms
    end_ms = played.window_end_ms if until_ms is None else until_ms
    expected = expected_timeline(played.pattern.steps, start_ms, repeat=repeat)
    expected = tuple(tuple(c for c in per_motor if c.t_ms < end_ms) for per_motor in expected)
    measured = run.all_duty_changes(played.play.due_ms, end_ms)
    return pair_edges(measured, expected)
