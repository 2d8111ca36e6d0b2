"""Every fault path of the runtime's phase machine, in simulated time (milliseconds a flight).

The rows mirror ``test_fault_matrix.py`` (same injection times: 1 s into the phase, 3 s of
guidance, the demo's quicker takeoff), with the same checks of exit code, events, fault lines and
counters, and of the drones' fate in the simulated world (landed gently, cut, or down); the matrix
keeps one end-to-end run per kind of link. The rest: the commands (hold, resume, land one drone,
land all, emergency stop), the preflight's refusals, the formation not reached, a landing that
times out, a failed landing order, an abort.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pytest

from tests.runtime.phase_sim import DRONES, SimFlight, sim_config
from swarmtouch.runtime.core import (CutMotors, EmergencyStop, HoldGuidance, Land, LandAll, LandDrone, Phase,
                                     PlayPattern, ResumeGuidance, StopGlove, TakeOff)
from swarmtouch.runtime.core.io import GloveNote, TickInputs
from swarmtouch.runtime.outcome import EndedBy, ExitCode

INJECT_S = 1.0
LANDED, CUT, DOWN = "landed", "cut", "down"


def _hide(body: str, for_s: float | None = None):
    def act(flight: SimFlight) -> None:
        flight.visible[body] = False
        if for_s is not None:
            flight.at(flight.now + for_s, lambda f: f.visible.__setitem__(body, True))
    return act


def _pause_mocap(for_s: float | None):
    def act(flight: SimFlight) -> None:
        flight.mocap = "paused" if for_s is not None else "dead"
        if for_s is not None:
            flight.at(flight.now + for_s, lambda f: setattr(f, "mocap", "on"))
    return act


def _command(*commands):
    return lambda flight: flight.commands.extend(commands)


def _twice(first, second):
    """``first``, then ``second`` 0.3 s later (two presses of Ctrl-C)."""
    def act(flight: SimFlight) -> None:
        flight.commands.append(first)
        flight.at(flight.now + 0.3, _command(second))
    return act


def _glove(note: str, **fields):
    return lambda flight: flight.notes_glove.append(GloveNote(note, fields))


def _goals_held(flight: SimFlight, t0: float, t1: float, drones) -> None:
    rows = [(t, goals) for t, _, goals, _ in flight.rows if t0 < t < t1 and goals is not None]
    assert len(rows) > 10
    goals = np.stack([g for _, g in rows])
    for i in drones:
        assert np.ptp(goals[:, i], axis=0).max() < 1e-9, f"{DRONES[i]}'s goal moved while it should hold"


def _hand_held(flight: SimFlight) -> None:
    lost = next(e for e in flight.events_of("fault") if "hand not tracked" in e["text"])
    found = flight.events_of("hand_found")[0]
    assert 0.4 < found["t_s"] - lost["t_s"] < 1.5  # lost for 1.5 s, noticed after 0.5 s
    _goals_held(flight, lost["t_s"] + 0.02, found["t_s"] - 0.02, range(4))


def _others_held(flight: SimFlight) -> None:
    hold = [t for t, phase, _, _ in flight.rows if phase == "hold"]
    assert len(hold) > 40
    _goals_held(flight, hold[0], hold[-1] + 1e-6, range(3))


def _silence_reported(flight: SimFlight) -> None:
    gaps = [e["gap_ms"] for e in flight.events_of("mocap_silence")]
    assert any(250 < g < 600 for g in gaps), gaps
    timing = flight.timer.summary()
    assert timing.mocap_silences == len(gaps)
    assert timing.mocap_longest_gap_ms == pytest.approx(max(gaps), abs=20)


def _latency_counts_ticks_only(flight: SimFlight) -> None:
    timing = flight.timer.summary()
    assert timing.latency_max_ms < 100, timing
    assert timing.mocap_silent_s > 1.0 and timing.mocap_longest_gap_ms > 1000


def _one_glove_fault(text: str):
    def check(flight: SimFlight) -> None:
        faults = [f for f in flight.machine.faults if "glove" in f]
        assert len(faults) == 1 and text in faults[0], faults
    return check


def _not_crashed(flight: SimFlight) -> None:
    # Landed from a climb cut short: down, not crashed.
    assert not any(d.crashed for d in flight.drones), [d.crashed for d in flight.drones]


@dataclass
class Row:
    id: str
    inject: Callable
    code: int
    event: str
    drones: dict = field(default_factory=lambda: dict.fromkeys(range(4), LANDED))
    ends_run: bool = True
    guidance_s: float = 3.0
    phase: Phase = Phase.GUIDANCE
    check: Callable | None = None
    last_phase: str = "done"


ROWS = [
    Row("sigint", _command(LandAll("terminal", "SIGINT")), ExitCode.INTERRUPTED, r"stop_requested: .*interrupt.*SIGINT"),
    Row("second-sigint", _twice(LandAll("terminal", "SIGINT"), EmergencyStop("terminal")), ExitCode.EMERGENCY_STOP,
        r"fault: emergency stop: motors cut by a second Ctrl-C", drones=dict.fromkeys(range(4), CUT),
        last_phase="landing"),
    Row("console-emergency-stop", _command(EmergencyStop("console")), ExitCode.EMERGENCY_STOP,
        r"fault: emergency stop: motors cut by the console console", drones=dict.fromkeys(range(4), CUT),
        last_phase="guidance"),
    Row("sigterm", _command(LandAll("terminal", "SIGTERM")), ExitCode.INTERRUPTED, r"stop_requested: .*interrupt.*SIGTERM"),
    Row("console-land-all", _command(LandAll("console")), ExitCode.INTERRUPTED,
        r"stop_requested: interrupt request_stop console guidance"),
    Row("interrupt-during-takeoff", _command(LandAll("terminal", "SIGINT")), ExitCode.INTERRUPTED,
        r"stop_requested: .*interrupt.*takeoff", phase=Phase.TAKEOFF, drones=dict.fromkeys(range(4), LANDED),
        check=_not_crashed),
    Row("glove-killed", _glove("lost", reason="port vanished"), ExitCode.COMPLETED, r"fault: glove link lost",
        ends_run=False, check=_one_glove_fault("flight goes on without feedback")),
    Row("glove-restarted", _glove("restarted"), ExitCode.COMPLETED, r"fault: the glove restarted", ends_run=False,
        check=_one_glove_fault("calibration came back")),
    Row("hand-lost", _hide("hand", 1.5), ExitCode.COMPLETED, r"fault: hand not tracked", ends_run=False,
        guidance_s=4.0, check=_hand_held),
    Row("mocap-paused", _pause_mocap(0.35), ExitCode.COMPLETED, r"mocap_silence", ends_run=False,
        check=_silence_reported),
    Row("mocap-killed", _pause_mocap(None), ExitCode.FAULT, r"fault: drone cf\d lost .*every drone is lost",
        drones=dict.fromkeys(range(4), DOWN), check=_latency_counts_ticks_only),
    Row("drone-link-lost", lambda f: f.kill_link(3), ExitCode.FAULT, r"fault: drone cf4 lost .*link", ends_run=False,
        drones={0: LANDED, 1: LANDED, 2: LANDED, 3: DOWN}, check=_others_held),
    Row("drone-lost-in-mocap", _hide("cf2"), ExitCode.FAULT, r"fault: drone cf2 lost .*not tracked", ends_run=False,
        drones={0: LANDED, 1: DOWN, 2: LANDED, 3: LANDED}),
    Row("drone-lost-during-takeoff", _hide("cf3"), ExitCode.FAULT, r"fault: drone cf3 lost .*during takeoff",
        phase=Phase.TAKEOFF, drones=dict.fromkeys(range(4), DOWN), check=_not_crashed),
    Row("all-drones-lost-guidance-0", lambda f: [_hide(d)(f) for d in DRONES], ExitCode.FAULT, r"every drone is lost",
        guidance_s=0.0, drones=dict.fromkeys(range(4), DOWN)),
    Row("every-link-lost", lambda f: [f.kill_link(i) for i in range(4)], ExitCode.FAULT, r"every drone is lost",
        drones=dict.fromkeys(range(4), DOWN)),
]


def _check_drones(row: Row, flight: SimFlight) -> None:
    for i, how in row.drones.items():
        z = flight.z(i)
        assert z.max() > 0.1, f"{DRONES[i]} never flew"
        assert z[-1] < 0.05, f"{DRONES[i]} is still up ({z[-1]:.2f} m)"
        if how == LANDED:
            assert flight.fastest_descent_mps(i, above_m=0.1) < 1.0, f"{DRONES[i]} dropped"
            assert not flight.drones[i].crashed
        elif how == CUT:
            assert flight.fastest_descent_mps(i) > 2.0, f"{DRONES[i]}: its motors were not cut"
        # DOWN: on the ground either way (landed, or fell when its link died)


@pytest.mark.parametrize("row", ROWS, ids=[r.id for r in ROWS])
def test_fault(row: Row):
    flight = SimFlight(sim_config(guidance_s=row.guidance_s)).in_phase(row.phase, INJECT_S, row.inject).run()
    m = flight.machine
    assert m.finished, "the run never ended"
    assert flight.exit_code == row.code, f"exit code {flight.exit_code}, expected {row.code}; faults: {m.faults}"
    assert flight.phases()[-1] == row.last_phase
    assert any(re.search(row.event, line) for line in flight.event_lines()), flight.event_lines()
    guidance = next((t for t, _, f in flight.events if f.get("name") == "guidance"), None)
    injected = (guidance if row.phase == Phase.GUIDANCE else flight.events_of("phase")[1]["t_s"]) + INJECT_S
    end_condition = injected if row.ends_run else injected - INJECT_S + row.guidance_s
    assert flight.now - end_condition < 10.0, f"ended {flight.now - end_condition:.1f} s after its end condition"
    _check_drones(row, flight)
    if row.check is not None:
        row.check(flight)


def test_a_nominal_flight_completes_with_patterns_and_every_phase():
    flight = SimFlight(sim_config(guidance_s=3.0)).run()
    assert flight.exit_code == ExitCode.COMPLETED and flight.machine.completed
    assert flight.phases() == ["preflight", "takeoff", "guidance", "landing", "done"]
    assert [e["step"] for e in flight.events_of("preflight")] == ["all bodies tracked", "estimators settled", "batteries"]
    assert any(isinstance(o, PlayPattern) for _, o in flight.orders), "no pattern sent"
    assert [type(o) for _, o in flight.orders if isinstance(o, (TakeOff, Land, StopGlove))] == [TakeOff, Land, StopGlove]
    _check_drones(Row("nominal", None, 0, ""), flight)


def test_the_interrupted_run_is_the_first_origin_and_signal():
    flight = SimFlight(sim_config()).in_phase(Phase.GUIDANCE, 1.0, _command(LandAll("console"), LandAll("terminal", "SIGINT")))
    stop = flight.run().events_of("stop_requested")
    assert len(stop) == 1 and stop[0]["origin"] == "console" and stop[0]["signal"] == "request_stop"


def test_hold_keeps_the_goals_and_resume_guides_on():
    flight = (SimFlight(sim_config(guidance_s=5.0))
              .in_phase(Phase.GUIDANCE, 1.0, _command(HoldGuidance("keys")))
              .in_phase(Phase.HOLD, 1.0, _command(ResumeGuidance("keys"))).run())
    assert flight.exit_code == ExitCode.COMPLETED
    assert flight.phases() == ["preflight", "takeoff", "guidance", "hold", "guidance", "landing", "done"]
    hold = [t for t, phase, _, _ in flight.rows if phase == "hold"]
    assert 0.95 < hold[-1] - hold[0] < 1.05
    _goals_held(flight, hold[0], hold[-1] + 1e-6, range(4))
    after = [g for t, phase, g, _ in flight.rows if phase == "guidance" and t > hold[-1]]
    assert np.ptp(np.stack(after)[:, 0], axis=0).max() > 0.1, "guidance did not go on after the resume"
    assert [(e["command"], e["origin"]) for e in flight.events_of("command")] == [("hold", "keys"), ("resume", "keys")]
    # The plan's guidance_s counts the hold: it lands 5 s after guidance started.
    guidance, landing = (next(e["t_s"] for e in flight.events_of("phase") if e["name"] == n) for n in ("guidance", "landing"))
    assert landing - guidance == pytest.approx(5.0, abs=0.02)


def test_hold_outside_guidance_and_resume_after_a_fault_are_ignored():
    flight = (SimFlight(sim_config(guidance_s=4.0))
              .in_phase(Phase.TAKEOFF, 0.5, _command(HoldGuidance("keys")))
              .in_phase(Phase.GUIDANCE, 1.0, _hide("cf2"))
              .in_phase(Phase.HOLD, 0.5, _command(ResumeGuidance("keys"))).run())
    commands = flight.events_of("command")
    assert commands[0]["command"] == "hold" and commands[0]["ignored"] == "in takeoff"
    assert commands[1]["command"] == "resume" and commands[1]["ignored"] == "a fault holds the drones"
    assert flight.phases() == ["preflight", "takeoff", "guidance", "hold", "landing", "done"]
    assert flight.exit_code == ExitCode.FAULT


@pytest.mark.parametrize("policy", ["hold", "continue", "land_all"])
def test_land_one_drone_then_the_others_follow_the_config(policy):
    flight = SimFlight(sim_config(guidance_s=4.0, flight={"on_drone_land": policy}))
    flight.in_phase(Phase.GUIDANCE, 1.0, _command(LandDrone(1, "battery 3.05 V")))
    flight.run()
    m = flight.machine
    assert flight.exit_code == ExitCode.FAULT and not m.completed and m.drones_landed == 1
    lands = [o for _, o in flight.orders if isinstance(o, Land)]
    assert lands[0] == Land((1,), reason="battery 3.05 V")
    (fault,) = [f for f in m.faults if "cf2" in f]
    assert "battery 3.05 V, from battery" in fault
    _check_drones(Row("land-one", None, 0, ""), flight)  # every drone landed gently, cf2 first
    landed = next(t for t, z in zip(flight.truth_t, flight.z(1)) if t > 1 and z < 0.05)
    if policy == "continue":
        assert "the others go on" in fault and m.ended_by == EndedBy.PLAN
        assert flight.phases() == ["preflight", "takeoff", "guidance", "landing", "done"]
        # The others were guided on while cf2 went down, and cf2 got no more setpoints.
        moving = [g for t, phase, g, _ in flight.rows if phase == "guidance" and t > landed]
        assert np.ptp(np.stack(moving)[:, 0], axis=0).max() > 0.1
    elif policy == "hold":
        # The default: the others hold their places (the formation's children would follow cf2 to
        # the floor), and the operator cannot resume that hold; they land at the plan's end.
        assert "the others hold" in fault and m.ended_by == EndedBy.PLAN
        assert flight.phases() == ["preflight", "takeoff", "guidance", "hold", "landing", "done"]
        held = [g for t, phase, g, _ in flight.rows if phase == "hold"]
        assert np.ptp(np.stack(held), axis=0).max() < 1e-9
        assert not m.operator_hold
    else:
        assert "landing every drone" in fault and m.ended_by == EndedBy.FAULT
        assert [type(o) for o in lands] == [Land, Land] and lands[1].indices is None


def test_a_hold_for_a_drone_landed_on_command_cannot_be_resumed():
    flight = SimFlight(sim_config(guidance_s=4.0))
    flight.in_phase(Phase.GUIDANCE, 1.0, _command(LandDrone(2, "battery 3.05 V")))
    flight.in_phase(Phase.HOLD, 0.5, _command(ResumeGuidance("keys")))
    flight.run()
    (resume,) = [e for e in flight.events_of("command") if e["command"] == "resume"]
    assert resume["origin"] == "keys" and resume["ignored"] == "a fault holds the drones"
    assert flight.phases() == ["preflight", "takeoff", "guidance", "hold", "landing", "done"]


def test_land_drone_before_takeoff_refuses_the_run():
    flight = SimFlight(sim_config(), preflight_s=2.0).at(0.5, _command(LandDrone(0, "battery 3.0 V")))
    flight.run()
    assert flight.exit_code == ExitCode.REFUSED and flight.machine.ended_by == EndedBy.REFUSED
    assert any("must land before takeoff" in f for f in flight.machine.faults)
    assert not any(isinstance(o, TakeOff) for _, o in flight.orders)


def test_preflight_refuses_a_body_it_never_sees():
    flight = SimFlight(sim_config(loop={"mocap_wait_s": 1.0}))
    flight.visible["cf3"] = False
    flight.run()
    assert flight.exit_code == ExitCode.REFUSED
    (fault,) = flight.machine.faults
    assert fault.startswith("run stopped: preflight: motion capture does not track cf3 after 1.0 s")
    assert flight.events_of("fault")[0]["error"] == "RunAborted"
    assert not any(isinstance(o, (TakeOff, Land)) for _, o in flight.orders)


def test_preflight_waits_for_the_hand():
    flight = SimFlight(sim_config(loop={"mocap_wait_s": 1.0}))
    flight.visible["hand"] = False
    flight.run()
    assert flight.machine.faults[0].startswith("run stopped: preflight: motion capture does not track hand after")


def test_failed_preflight_refuses():
    flight = SimFlight(sim_config(), preflight_error="cf2: estimator did not settle").run()
    assert flight.exit_code == ExitCode.REFUSED
    assert flight.machine.faults == ["run stopped: preflight failed: cf2: estimator did not settle"]


def test_a_dry_run_completes_after_the_preflight():
    flight = SimFlight(sim_config(), dry_run=True).run()
    assert flight.exit_code == ExitCode.COMPLETED and flight.phases() == ["preflight", "done"]
    assert not any(isinstance(o, TakeOff) for _, o in flight.orders)


def test_drone_link_lost_before_takeoff_refuses():
    flight = SimFlight(sim_config(), preflight_s=2.0).at(0.5, lambda f: f.kill_link(2))
    flight.run()
    assert flight.exit_code == ExitCode.REFUSED
    assert flight.machine.faults[0].startswith("run stopped: drone cf3 lost before takeoff (link lost")


def test_formation_not_reached_lands():
    flight = SimFlight(sim_config(flight={"arrive_timeout_s": 1.0}))
    flight.in_phase(Phase.TAKEOFF, 1.2, lambda f: f.drones[0].__setattr__("mode", "stuck"))  # cf1 ignores go_to
    flight.run()
    assert flight.exit_code == ExitCode.FAULT
    assert any(f.startswith("formation not reached after 1.0 s (worst cf1") for f in flight.machine.faults)
    assert flight.phases()[-2:] == ["landing", "done"]


def test_landing_that_times_out_ends_the_run():
    flight = SimFlight(sim_config(guidance_s=1.0, flight={"land_timeout_s": 4.0}))
    flight.in_phase(Phase.LANDING, 0.0, lambda f: f.drones[3].__setattr__("mode", "stuck"))  # cf4 stays up
    flight.run()
    m = flight.machine
    assert m.land_timed_out and flight.exit_code == ExitCode.FAULT and m.ended_by == EndedBy.PLAN
    assert any(f.startswith("landing took longer than 4.0 s (cf4 not seen down)") for f in m.faults)


def test_a_failed_landing_order_is_one_fault():
    flight = SimFlight(sim_config())
    m = flight.machine
    out = m.landing_failed(2.0, Land(None), "radio gone")
    assert m.faults == ["landing command failed: radio gone"] and out.events[0][0] == "fault"
    out = m.landing_failed(2.0, Land((1,)), "radio gone")
    assert out.say == ["  could not land cf2: radio gone"] and len(m.faults) == 1


def test_an_abort_in_flight_lands_every_drone_and_waits():
    out = SimFlight(sim_config()).machine
    out.phase = Phase.GUIDANCE
    orders = out.abort(3.0, "link exploded", "SwarmLinkError").orders
    assert orders == [Land(None, reason="link exploded", wait=True)]
    before = SimFlight(sim_config()).machine
    assert before.abort(0.1, "no radio").orders == [] and before.ended_by == EndedBy.REFUSED


def test_emergency_stop_after_the_loop_is_recorded_and_cuts():
    m = SimFlight(sim_config()).machine
    out = m.command(5.0, EmergencyStop("foxglove"))
    assert m.ended_by == EndedBy.EMERGENCY_STOP and m.finished
    assert m.faults == ["emergency stop: motors cut by Foxglove"] and out.orders == [CutMotors()]
    m.command(5.1, EmergencyStop("console"))
    assert len(m.faults) == 1  # once


def test_glove_supply_low_and_restored_are_events():
    flight = (SimFlight(sim_config())
              .in_phase(Phase.GUIDANCE, 0.5, _glove("supply_low", supply_mv=3300))
              .in_phase(Phase.GUIDANCE, 0.6, _glove("restored"))
              .in_phase(Phase.GUIDANCE, 0.7, _glove("event", kind=1, pattern=1, uptime_ms=1234))).run()
    (low,) = flight.events_of("glove_supply_low")
    assert low["supply_mv"] == 3300 and low["threshold_mv"] == flight.config.glove.link.supply_warning_mv
    assert len(flight.events_of("glove_restored")) == 1
    (event,) = flight.events_of("glove_event")
    assert event["glove_uptime_ms"] == 1234
    assert flight.exit_code == ExitCode.COMPLETED



def test_the_hand_rule_comes_from_the_config():
    flight = SimFlight(sim_config(loop={"hand_lost_hold_s": 0.8}))
    rule = flight.machine.hand_rule
    assert (rule.stale_after_s, rule.lost_after_s) == (flight.config.controller.hand.lost_after_s, 0.8)
    assert rule.fresh(0.2) and not rule.fresh(0.21) and not rule.lost(0.8) and rule.lost(0.81)


def test_a_stale_hand_frame_is_not_given_to_the_controller():
    """Between stale (0.2 s) and lost (0.5 s) guidance goes on, but the controller sees a gap:
    its hand estimate has zero velocity and is not tracked, so the goals stop following."""
    flight = SimFlight(sim_config(guidance_s=3.0)).in_phase(Phase.GUIDANCE, 1.0, _hide("hand", 0.4))
    given = []
    original = flight.machine.prepare

    def prepare(now_s):
        out = original(now_s)
        real = flight.machine.controller.step

        def spy(time_s, pose, *args):
            given.append((time_s, pose is not None))
            return real(time_s, pose, *args)

        flight.machine.controller.step = spy
        return out

    flight.machine.prepare = prepare
    flight.run()
    guidance = next(e["t_s"] for e in flight.events_of("phase") if e["name"] == "guidance")
    hidden = guidance + 1.0
    seen = {round(t - hidden, 4): has for t, has in given if hidden - 0.1 < t < hidden + 0.4}
    assert all(has for dt, has in seen.items() if dt <= 0.2 - 0.0125)  # fresh: the last frame, repeated
    assert not any(has for dt, has in seen.items() if dt > 0.2 + 1e-9)  # stale: no frame
    assert flight.events_of("hand_found") == [] and flight.exit_code == ExitCode.COMPLETED  # never lost


def test_a_drone_lost_while_landing_is_landed_and_the_run_ends_as_planned():
    flight = SimFlight(sim_config(guidance_s=1.0)).in_phase(Phase.LANDING, 0.2, lambda f: f.kill_link(0))
    flight.run()
    m = flight.machine
    assert any(f.startswith("drone cf1 lost (link lost: drone 0: link lost) while landing: landing it") for f in m.faults)
    assert m.ended_by == EndedBy.PLAN and flight.exit_code == ExitCode.FAULT and flight.phases()[-1] == "done"


def test_obstacles_unseen_are_a_warning_then_placed_when_seen():
    post = {"name": "post", "body": "post", "radius_m": 0.15}
    flight = SimFlight(sim_config(guidance_s=2.0, obstacles=[post]))
    flight.in_phase(Phase.GUIDANCE, 0.5, lambda f: f.extra_bodies.__setitem__("post", (3.0, 3.0, 0.0)))
    flight.run()
    (obstacles,) = flight.events_of("obstacles")
    assert obstacles["obstacles"][0]["name"] == "post"
    (warning,) = [f for f in flight.machine.faults if "obstacles not seen" in f]
    assert "post" in warning
    (placed,) = flight.events_of("obstacle_positions")
    assert placed["centers_m"][0][:2] == [3.0, 3.0]
    assert flight.exit_code == ExitCode.COMPLETED


def test_land_drone_during_takeoff_lands_every_drone_and_a_repeat_or_a_wrong_index_is_ignored():
    flight = (SimFlight(sim_config())
              .in_phase(Phase.TAKEOFF, 0.5, _command(LandDrone(7, "battery"), LandDrone(0, "battery 3.0 V"),
                                                      LandDrone(0, "battery 2.9 V"))))
    flight.run()
    m = flight.machine
    commands = flight.events_of("command")
    assert commands[0]["ignored"] == "no drone 7 (there are 4)" and len(commands) == 3
    assert m.drones_landed == 1 and m.ended_by == EndedBy.FAULT and flight.exit_code == ExitCode.FAULT
    assert [f for f in m.faults if "cf1" in f] == ["drone cf1 landed (battery 3.0 V, from battery): landing every drone"]
    assert flight.phases() == ["preflight", "takeoff", "landing", "done"]
    _not_crashed(flight)


def test_the_last_drone_landed_on_command_ends_the_run_even_with_continue():
    flight = SimFlight(sim_config(guidance_s=5.0, flight={"on_drone_land": "continue"}))
    flight.in_phase(Phase.GUIDANCE, 1.0, _command(*(LandDrone(i, "battery") for i in range(4))))
    flight.run()
    m = flight.machine
    assert m.drones_landed == 4 and m.ended_by == EndedBy.FAULT
    assert m.faults[-1].endswith(": landing every drone") and all(f.endswith("the others go on") for f in m.faults[:3])
    assert flight.phases()[-2:] == ["landing", "done"]


def test_resume_without_a_hold_and_unknown_inputs_are_refused():
    flight = SimFlight(sim_config()).in_phase(Phase.GUIDANCE, 0.5, _command(ResumeGuidance("keys"))).run()
    assert flight.events_of("command")[0]["ignored"] == "in guidance"
    m = SimFlight(sim_config()).machine
    with pytest.raises(TypeError, match="not a runtime command"):
        m.command(1.0, "land")
    with pytest.raises(ValueError, match="not a glove note"):
        m.step(TickInputs(1.0, glove=(GloveNote("exploded"),)))
