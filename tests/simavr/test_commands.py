"""The real binary's commands at the pins (in simavr): stop, priorities, start kick, raw motor
test, and a calibration that survives a power cycle through the board's EEPROM glue."""

from __future__ import annotations

import pytest

from swarmtouch import protocol

from swarmtouch_sim import simavr_glove
from swarmtouch_sim.glove_scenarios import BOOT_MS, PlayedPattern, pattern_edge_errors
from swarmtouch_sim.pattern_timeline import (
    DutyChange, default_duties, duties_from_calibration, expected_timeline, pair_edges, pattern_duration_ms,
)
from tests.simavr.timing import assert_edges_within_tolerance

CD = protocol.BUILTIN_PATTERNS["CD"]
ED = protocol.BUILTIN_PATTERNS["ED"]
# a calibration unlike the defaults: every motor and level different
CUSTOM_DUTY = tuple(60 + 12 * motor + 50 * level for motor in range(protocol.MOTOR_COUNT) for level in range(3))


def _only(run, cls, start_ms=0.0, end_ms=float("inf")):
    found = run.messages(cls, start_ms, end_ms)
    assert len(found) == 1, f"expected one {cls.__name__}, got {found}"
    return found[0][1]


def test_stop_turns_the_playing_motors_off_at_once(artifacts):
    script = simavr_glove.GloveScript()
    play = script.send(BOOT_MS, protocol.Play(pattern=CD.id, repeat=1, priority=5))
    stop = script.send(BOOT_MS + 100, protocol.Stop())  # mid first pulse; Stop ignores priority
    run = simavr_glove.run_glove(script, BOOT_MS + 1000, artifacts=artifacts)
    start_ms, stop_ms = run.arrival(play).last_ms, run.arrival(stop).last_ms
    expected = [tuple(c for c in per_motor if c.t_ms < stop_ms) for per_motor in expected_timeline(CD.steps, start_ms)]
    expected = [(*e, DutyChange(e[0].motor, stop_ms, 0.0)) if e else e for e in expected]
    assert_edges_within_tolerance(pair_edges(run.all_duty_changes(), expected), "CD stopped after 100 ms")
    stopped = run.all_duty_changes(stop_ms)
    assert max(c.t_ms for per_motor in stopped for c in per_motor) - stop_ms < 0.5, "Stop took effect late"
    assert _only(run, protocol.Ack, stop_ms) == protocol.Ack(seq=stop.seq, msg_id=protocol.Stop.MSG_ID)
    assert _only(run, protocol.Event, stop_ms).kind == protocol.EventKind.STOPPED


def test_lower_priority_is_refused_and_higher_priority_preempts(artifacts):
    script = simavr_glove.GloveScript()
    first = script.send(BOOT_MS, protocol.Play(pattern=CD.id, repeat=1, priority=5))
    refused = script.send(BOOT_MS + 60, protocol.Play(pattern=ED.id, repeat=1, priority=4))
    preempt = script.send(BOOT_MS + 120, protocol.Play(pattern=ED.id, repeat=1, priority=5))
    end_ms = BOOT_MS + 120 + pattern_duration_ms(ED.steps) + 50
    script.heartbeats(BOOT_MS + protocol.HEARTBEAT_PERIOD_MS, end_ms)
    run = simavr_glove.run_glove(script, end_ms, artifacts=artifacts)
    refused_ms, preempt_ms = run.arrival(refused).last_ms, run.arrival(preempt).last_ms
    nack = _only(run, protocol.Nack, refused_ms, preempt_ms)
    assert nack == protocol.Nack(seq=refused.seq, msg_id=protocol.Play.MSG_ID, reason=protocol.NackReason.LOWER_PRIORITY)
    # CD untouched by the refused Play, cut by the preempting one, then ED exactly as the spec says
    cd = [tuple(c for c in per_motor if c.t_ms < preempt_ms) for per_motor in expected_timeline(CD.steps, run.arrival(first).last_ms)]
    ed = expected_timeline(ED.steps, preempt_ms)
    expected = []
    for cut, after in zip(cd, ed):
        changes = list(cut)
        if changes and changes[-1].duty and not (after and after[0].t_ms == preempt_ms):
            changes.append(DutyChange(changes[-1].motor, preempt_ms, 0.0))
        expected.append(tuple(changes) + after)
    assert_edges_within_tolerance(pair_edges(run.all_duty_changes(), expected), "CD preempted by ED")
    events = [(m.kind, m.pattern) for _, m in run.messages(protocol.Event, preempt_ms)]
    assert events[:2] == [(protocol.EventKind.PREEMPTED, CD.id), (protocol.EventKind.STARTED, ED.id)]


def test_start_kick_drives_full_duty_before_each_pulse(artifacts):
    kick_ms = 20
    script = simavr_glove.GloveScript()
    duty = tuple(d for motor in default_duties() for d in motor[1:])
    script.send(BOOT_MS, protocol.SetCalibration(duty=duty, kick_ms=kick_ms, save=0))
    play = script.send(BOOT_MS + 10, protocol.Play(pattern=CD.id, repeat=1, priority=1))
    end_ms = BOOT_MS + 10 + pattern_duration_ms(CD.steps)
    script.heartbeats(BOOT_MS + protocol.HEARTBEAT_PERIOD_MS, end_ms)
    run = simavr_glove.run_glove(script, end_ms + 20, artifacts=artifacts)
    expected = expected_timeline(CD.steps, run.arrival(play).last_ms, kick_ms=kick_ms)
    assert any(c.duty == 255 for per_motor in expected for c in per_motor)
    assert_edges_within_tolerance(pair_edges(run.all_duty_changes(play.due_ms), expected), "CD with a 20 ms kick")


def test_test_motor_drives_one_motor_at_a_raw_duty(artifacts):
    script = simavr_glove.GloveScript()
    test = script.send(BOOT_MS, protocol.TestMotor(motor=3, duty=77, duration_ms=150, priority=1))
    run = simavr_glove.run_glove(script, BOOT_MS + 300, artifacts=artifacts)
    start_ms = run.arrival(test).last_ms
    expected = [(), (), (), (DutyChange(3, start_ms, 77.0), DutyChange(3, start_ms + 150, 0.0)), ()]
    assert_edges_within_tolerance(pair_edges(run.all_duty_changes(), expected), "TestMotor ring at 77")


@pytest.fixture(scope="module")
def saved_calibration(artifacts):
    """First power-up: set a calibration and save it; the EEPROM as the chip keeps it."""
    script = simavr_glove.GloveScript()
    set_cal = script.send(BOOT_MS, protocol.SetCalibration(duty=CUSTOM_DUTY, kick_ms=0, save=1))
    run = simavr_glove.run_glove(script, BOOT_MS + 100, artifacts=artifacts)
    assert _only(run, protocol.Ack) == protocol.Ack(seq=set_cal.seq, msg_id=protocol.SetCalibration.MSG_ID)
    return run.eeprom


def _power_up_and_play(artifacts, eeprom):
    script = simavr_glove.GloveScript()
    script.send(BOOT_MS, protocol.GetStatus())
    script.send(BOOT_MS + 15, protocol.GetCalibration())
    play = script.send(BOOT_MS + 30, protocol.Play(pattern=CD.id, repeat=1, priority=1))
    end_ms = BOOT_MS + 30 + pattern_duration_ms(CD.steps)
    script.heartbeats(BOOT_MS + protocol.HEARTBEAT_PERIOD_MS, end_ms)
    run = simavr_glove.run_glove(script, end_ms + 20, artifacts=artifacts, eeprom=eeprom)
    return run, _only(run, protocol.Status), _only(run, protocol.Calibration), PlayedPattern(CD, play, end_ms + 20)


def test_saved_calibration_survives_a_power_cycle(artifacts, saved_calibration):
    run, status, calibration, played = _power_up_and_play(artifacts, saved_calibration)
    assert status.calibration_source == protocol.CalibrationSource.EEPROM
    assert calibration.duty == CUSTOM_DUTY and calibration.source == protocol.CalibrationSource.EEPROM
    expected = expected_timeline(CD.steps, run.arrival(played.play).last_ms, duties=duties_from_calibration(CUSTOM_DUTY))
    assert_edges_within_tolerance(pair_edges(run.all_duty_changes(played.play.due_ms), expected), "CD with the saved calibration")


def test_corrupt_calibration_in_eeprom_falls_back_to_the_defaults(artifacts, saved_calibration):
    corrupt = bytearray(saved_calibration)
    corrupt[5] ^= 0x01  # one duty bit: the record's CRC no longer matches
    run, status, calibration, played = _power_up_and_play(artifacts, bytes(corrupt))
    assert status.calibration_source == protocol.CalibrationSource.DEFAULTS
    assert calibration.duty == tuple(d for motor in default_duties() for d in motor[1:])
    assert_edges_within_tolerance(pattern_edge_errors(run, played), "CD after a corrupt calibration")
