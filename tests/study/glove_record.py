"""Which patterns the glove emulator played, read back from its motor changes alone.

Each presentation is recognised by the motors and duties its first step switches on (unique
within a study's pattern set), then checked tick by tick against the timeline the spec says
that pattern produces (``swarmtouch_sim.pattern_timeline``): after every tick that changed a
motor, the motors must be exactly what the timeline says at that tick's glove time. That is
the firmware player's own rule (it keeps its schedule from the Play's arrival), and it holds
however late the real-clock emulator ticks when its process is starved on a busy machine: a
late tick changes the motors late, and a tick late past a whole phase merges that phase's
changes with the next ones (measured under load ~10: ticks up to 190 ms late), but the state
after it is the schedule's; a play whose phases all came, however late, is complete. (Matching
each change within a fixed 20 ms instead split one play in two whenever a tick came later:
fall's late first-step off read as a cut, its second step as the onset of rise.) A real second
play is never read as a late one: it starts the schedule again, so the state stops fitting the
first play's (``test_glove_record``).
A presentation cut short (a pause, a killed run: the host's Stop or the glove's watchdog turns
every motor off) matches a prefix of its timeline.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from swarmtouch_sim.glove import MotorEvent
from swarmtouch_sim.pattern_timeline import expected_timeline

from swarmtouch import protocol
from swarmtouch.study.patterns import StudyPattern

@dataclass(frozen=True)
class Presentation:
    """One pattern as the glove played it: its name, start on the glove clock, and whether it ran to its end."""

    name: str
    start_ms: int
    complete: bool


def read_motor_log(path: Path) -> list[MotorEvent]:
    """The ``--sim-motor-log`` CSV as motor events."""
    with open(path, newline="") as f:
        return [MotorEvent(int(r["t_ms"]), float(r["mono_s"]), int(r["motor"]), int(r["duty"])) for r in csv.DictReader(f)]


def _flat(pattern: StudyPattern, start_ms: int) -> list[tuple[float, int, float]]:
    per_motor = expected_timeline(pattern.steps, start_ms)
    return sorted(((c.t_ms, c.motor, c.duty) for changes in per_motor for c in changes), key=lambda e: (e[0], e[1]))


def _state_at(expected: Sequence[tuple[float, int, float]], t_ms: int) -> list[float]:
    """Every motor's duty at ``t_ms`` by the timeline ``expected`` (changes due at ``t_ms`` made)."""
    duty = [0.0] * protocol.MOTOR_COUNT
    for t, motor, value in expected:
        if t > t_ms:
            break
        duty[motor] = value
    return duty


def _first_step(pattern: StudyPattern) -> frozenset[tuple[int, float]]:
    start = _flat(pattern, 0)
    return frozenset((motor, duty) for t, motor, duty in start if t == 0 and duty)


def presentations(events: Sequence[MotorEvent], patterns: Sequence[StudyPattern]) -> list[Presentation]:
    """Every presentation in ``events`` (in order), named by the pattern it matches.

    Raises
    ------
    AssertionError
        When the changes match no pattern's timeline, or leave the motors on.
    """
    by_onset = {_first_step(p): p for p in patterns}
    assert len(by_onset) == len(patterns), "the patterns' first steps must differ to tell them apart"
    events = sorted(events, key=lambda e: (e.t_ms, e.motor))
    found: list[Presentation] = []
    i = 0
    while i < len(events):
        if events[i].duty == 0:  # power-up, or the rest of a stop
            i += 1
            continue
        t0 = events[i].t_ms
        onset = frozenset((e.motor, float(e.duty)) for e in events[i:] if e.t_ms <= t0 + 1 and e.duty)
        pattern = by_onset.get(onset)
        assert pattern is not None, f"motors {sorted(onset)} at {t0} ms start none of {[p.name for p in patterns]}"
        # A preempted pattern's motors go off in the very millisecond this one starts: those are not its own.
        events = events[:i] + [e for e in events[i:] if e.duty or e.t_ms > t0 + 1]
        expected = _flat(pattern, t0)
        end_ms = expected[-1][0]
        duty = [0.0] * protocol.MOTOR_COUNT
        j = i
        while j < len(events) and events[j].t_ms <= t0 + 1:  # the onset
            duty[events[j].motor] = float(events[j].duty)
            j += 1
        complete = False
        while not complete and j < len(events):
            tick_ms = events[j].t_ms
            after = list(duty)
            k = j
            while k < len(events) and events[k].t_ms == tick_ms:
                after[events[k].motor] = float(events[k].duty)
                k += 1
            if after != _state_at(expected, tick_ms):
                break
            duty, j = after, k
            complete = tick_ms >= end_ms
        if not complete and j < len(events):
            # Cut short: either every motor still on goes off at once (a Stop, the watchdog), or it
            # was stopped in a gap and the next thing is another presentation's onset.
            rest = events[j:]
            cut_ms = rest[0].t_ms
            all_off = all(e.duty == 0 for e in rest if e.t_ms <= cut_ms + 1)
            next_onset = frozenset((e.motor, float(e.duty)) for e in rest if e.t_ms <= cut_ms + 1 and e.duty)
            assert all_off or next_onset in by_onset, \
                f"{pattern.name} from {t0} ms: at {cut_ms} ms the motors are not what it plays then: {rest[0]}"
        found.append(Presentation(pattern.name, t0, complete))
        i = j
    return found
