"""Ready-made host sessions for the simulated glove, shared by the simavr tests and benchmarks."""

from __future__ import annotations

import random
from collections.abc import Sequence
from dataclasses import dataclass

from swarmtouch import protocol

from swarmtouch_sim.pattern_timeline import EdgeError, expected_timeline, pair_edges, pattern_duration_ms
from swarmtouch_sim.simavr_glove import GloveRun, GloveScript, Transmission

BOOT_MS = 20.0
"""First transmission time: the firmware enables its UART receiver well before (about 0.5 ms)."""

MILLIS_CYCLE_MS = 1.024 * 125 / 3
"""Arduino's millis() gains 1 ms per 1.024 ms Timer0 overflow and catches up the 24 us it loses
each time with an extra millisecond every 125/3 overflows: its error against true time repeats
with this period (about 42.7 ms)."""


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


def first_steps_at_random_phases(
    count: int,
    *,
    seed: int = 1,
    names: Sequence[str] | None = None,
    stop_after_ms: float = 310.0,
    spacing_ms: float = 360.0,
) -> Scenario:
    """Play patterns' first pulses at ``count`` random phases of the firmware's millisecond clock.

    Each Play is followed by a Stop after ``stop_after_ms`` (past every built-in first pulse, in
    its gap), so each played pattern's window holds its first step's onsets and offsets. The due
    times jitter by up to one :data:`MILLIS_CYCLE_MS`, which with the sub-millisecond offsets
    they bring samples every phase of millis() against true time.
    """
    names = list(protocol.BUILTIN_PATTERNS) if names is None else list(names)
    rng = random.Random(seed)
    script = GloveScript()
    plays = []
    for k in range(count):
        pattern = protocol.BUILTIN_PATTERNS[names[k % len(names)]]
        t_ms = start = BOOT_MS + k * spacing_ms + rng.uniform(0.0, MILLIS_CYCLE_MS)
        play = script.send(t_ms, protocol.Play(pattern=pattern.id, repeat=1, priority=1))
        stop = script.send(start + stop_after_ms, protocol.Stop())
        plays.append(PlayedPattern(pattern, play, stop.due_ms))
    return Scenario(script, tuple(plays), BOOT_MS + count * spacing_ms + MILLIS_CYCLE_MS + 20.0)
