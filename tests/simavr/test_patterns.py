"""The real UNO binary plays every built-in pattern as the spec's tables say (in simavr).

One simulation plays all six in sequence, with heartbeats; each pattern is checked in its own
window, timed from the arrival of the last byte of its Play frame.
"""

from __future__ import annotations

import pytest

from swarmtouch import protocol

from swarmtouch_sim import simavr_glove
from swarmtouch_sim.glove_scenarios import first_steps_at_random_phases, pattern_edge_errors
from swarmtouch_sim.pattern_timeline import pattern_duration_ms
from tests.simavr.timing import EDGE_TOLERANCE_MS, assert_edges_within_tolerance


def _played(pattern_session, name):
    scenario, run = pattern_session
    return run, next(p for p in scenario.plays if p.pattern.name == name)


@pytest.mark.parametrize("name", list(protocol.BUILTIN_PATTERNS))
def test_builtin_pattern_matches_spec_timeline(pattern_session, name):
    run, played = _played(pattern_session, name)
    errors = pattern_edge_errors(run, played)
    # three steps: every finger in a step turns on and off once
    assert len(errors) == 2 * sum(1 for step in played.pattern.steps for level in step.levels if level)
    assert_edges_within_tolerance(errors, f"pattern {name}")


@pytest.mark.parametrize("name", list(protocol.BUILTIN_PATTERNS))
def test_builtin_pattern_is_acked_and_reports_start_and_finish(pattern_session, name):
    run, played = _played(pattern_session, name)
    arrival_ms = run.arrival(played.play).last_ms
    window = (played.play.due_ms, played.window_end_ms)
    acks = [m for _, m in run.messages(protocol.Ack, *window)]
    assert acks == [protocol.Ack(seq=played.play.seq, msg_id=protocol.Play.MSG_ID)]
    events = [m for _, m in run.messages(protocol.Event, *window)]
    assert [(e.kind, e.pattern) for e in events] == [
        (protocol.EventKind.STARTED, played.pattern.id),
        (protocol.EventKind.FINISHED, played.pattern.id),
    ]
    started, finished = events
    # uptime is the firmware's millis(): within a couple of ms of simulated time since reset
    assert abs(started.uptime_ms - arrival_ms) <= EDGE_TOLERANCE_MS
    assert abs(finished.uptime_ms - (arrival_ms + pattern_duration_ms(played.pattern.steps))) <= EDGE_TOLERANCE_MS


def test_heartbeats_keep_the_link_watchdog_quiet_for_the_whole_session(pattern_session):
    _, run = pattern_session
    kinds = [m.kind for _, m in run.messages(protocol.Event)]
    assert protocol.EventKind.WATCHDOG not in kinds
    assert not run.warnings and run.rx_backlog == 0
    assert all(isinstance(r.frame, protocol.Frame) for r in run.replies), "the glove sent a frame the host cannot decode"


@pytest.fixture(scope="module")
def phase_sweep(artifacts):
    """First pulses of every pattern at 36 random phases of the firmware's millis() clock."""
    scenario = first_steps_at_random_phases(36)
    return scenario, simavr_glove.run_glove(scenario.script, scenario.duration_ms, artifacts=artifacts)


def test_first_pulse_edges_stay_within_tolerance_at_any_clock_phase(phase_sweep):
    scenario, run = phase_sweep
    errors = [e for played in scenario.plays for e in pattern_edge_errors(run, played)]
    assert len(errors) == 2 * sum(1 for p in scenario.plays for level in p.pattern.steps[0].levels if level)
    assert_edges_within_tolerance(errors, "first pulses at random clock phases")
