"""The real binary's link watchdog: a looping pattern stops when the heartbeats stop (in simavr)."""

from __future__ import annotations

import pytest

from swarmtouch import protocol

from swarmtouch_sim import simavr_glove
from swarmtouch_sim.glove_scenarios import BOOT_MS
from swarmtouch_sim.pattern_timeline import DutyChange, expected_timeline, pair_edges, pattern_duration_ms
from tests.simavr.timing import EDGE_TOLERANCE_MS, assert_edges_within_tolerance

PATTERN = protocol.BUILTIN_PATTERNS["CC"]
PLAY_BYTES_MS = 2.5  # a Play frame is 14 bytes: 2.4 ms at 57600 baud
HEARTBEAT_BYTES_MS = 2.0


@pytest.fixture(scope="module")
def watchdog_session(artifacts):
    """Loop CC; the last heartbeat is timed so the watchdog trips in the middle of a pulse."""
    script = simavr_glove.GloveScript()
    play = script.send(BOOT_MS, protocol.Play(pattern=PATTERN.id, repeat=0, priority=1))
    loop_ms = pattern_duration_ms(PATTERN.steps)
    first_pulse_ms = PATTERN.steps[0].duration_ms
    trip_ms = BOOT_MS + PLAY_BYTES_MS + loop_ms + first_pulse_ms / 2  # halfway through the 2nd loop's first pulse
    last_heartbeat_due_ms = trip_ms - protocol.WATCHDOG_TIMEOUT_MS - HEARTBEAT_BYTES_MS
    script.heartbeats(BOOT_MS + protocol.HEARTBEAT_PERIOD_MS, last_heartbeat_due_ms)
    last = script.send(last_heartbeat_due_ms, protocol.Heartbeat())
    run = simavr_glove.run_glove(script, trip_ms + 1500.0, artifacts=artifacts)
    return run, play, last


def test_watchdog_turns_every_motor_off_on_time_and_nothing_restarts(watchdog_session):
    run, play, last = watchdog_session
    start_ms = run.arrival(play).last_ms
    cut_ms = run.arrival(last).last_ms + protocol.WATCHDOG_TIMEOUT_MS
    # the looping pattern exactly as the spec says up to the cut, then off, then nothing at all
    expected = []
    for per_motor in expected_timeline(PATTERN.steps, start_ms, repeat=2):
        kept = [c for c in per_motor if c.t_ms < cut_ms]
        if kept and kept[-1].duty:
            kept.append(DutyChange(kept[-1].motor, cut_ms, 0.0))
        expected.append(tuple(kept))
    cut_motors = [m for m, per_motor in enumerate(expected) if per_motor and per_motor[-1].t_ms == cut_ms]
    assert cut_motors, "the scenario should trip the watchdog while motors are on"
    errors = pair_edges(run.all_duty_changes(play.due_ms), expected)
    assert_edges_within_tolerance(errors, "looping CC cut by the watchdog")
    assert all(per_motor[-1].duty == 0 for per_motor in run.segments), "a motor is still on at the end"


def test_watchdog_trip_is_reported_to_the_host(watchdog_session):
    run, _, last = watchdog_session
    cut_ms = run.arrival(last).last_ms + protocol.WATCHDOG_TIMEOUT_MS
    watchdog = [(t, m) for t, m in run.messages(protocol.Event) if m.kind == protocol.EventKind.WATCHDOG]
    assert len(watchdog) == 1
    sent_ms, event = watchdog[0]
    assert event.pattern == PATTERN.id
    assert abs(event.uptime_ms - cut_ms) <= EDGE_TOLERANCE_MS
    # millis() lags simulated time by up to ~1 ms, so the trip can come that much early
    assert abs(sent_ms - cut_ms) <= EDGE_TOLERANCE_MS
