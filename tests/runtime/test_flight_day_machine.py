"""The phase machine's flight-day steps in simulated time (issue 12): preflight positions and
batteries, the battery watch in flight, the approach plan's legs (``runtime/core/flight_day.py``).

End-to-end runs of the same paths (real processes, the simulated swarm draining its batteries)
are in ``test_battery_flight.py`` and ``test_approach_flight.py``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from tests.runtime.phase_sim import SimFlight, sim_config
from swarmtouch.runtime.core import GoTo, Land, Phase
from swarmtouch.runtime.outcome import EndedBy, ExitCode

FULL_V = [4.1, 4.1, 4.1, 4.1]


def _drain(i: int, vbat_v: float):
    def action(flight: SimFlight) -> None:
        flight.vbat_v[i] = vbat_v
    return action


def test_a_low_battery_refuses_the_run_before_takeoff():
    flight = SimFlight(sim_config(), vbat_v=[4.1, 3.71, 4.1, 4.1]).run()
    assert flight.exit_code == ExitCode.REFUSED and flight.machine.ended_by == EndedBy.REFUSED
    steps = flight.events_of("preflight")
    assert [e["step"] for e in steps] == ["all bodies tracked", "estimators settled", "batteries"]
    assert steps[-1]["vbat_v"] == [4.1, 3.71, 4.1, 4.1]
    (fault,) = flight.machine.faults
    assert "battery low: cf2 3.71 V (warning 3.80 V)" in fault and "charge or swap" in fault
    assert not [o for _, o in flight.orders if isinstance(o, GoTo)] and "takeoff" not in flight.phases()


def test_a_link_without_battery_readings_is_said_once_and_flies():
    flight = SimFlight(sim_config(guidance_s=1.0), vbat_v=[4.1, float("nan"), 4.1, 4.1]).run()
    assert flight.exit_code == ExitCode.COMPLETED
    assert any("no battery reading from cf2" in f for f in flight.machine.faults)


def test_a_battery_warns_once_then_lands_its_drone_at_critical_and_the_others_hold():
    flight = SimFlight(sim_config(guidance_s=6.0), vbat_v=list(FULL_V))
    # Under load both thresholds sag by 0.35 V: warning 3.45 V, critical 3.35 V, each held 1 s.
    flight.in_phase(Phase.GUIDANCE, 0.5, _drain(3, 3.40))
    flight.in_phase(Phase.GUIDANCE, 2.5, _drain(3, 3.30))
    flight.run()
    m = flight.machine
    (warning,) = flight.events_of("battery_warning")
    assert warning["drone"] == "cf4" and warning["vbat_v"] == 3.4
    (fault,) = [f for f in m.faults if "critical" in f]
    assert fault.startswith("drone cf4 landed (battery of cf4 critical (3.30 V under load") and fault.endswith(
        "from battery): the others hold")
    assert [o for _, o in flight.orders if isinstance(o, Land)][0] == Land((3,), reason=fault.split(" (", 1)[1]
                                                                               .rsplit(", from", 1)[0])
    assert flight.phases() == ["preflight", "takeoff", "guidance", "hold", "landing", "done"]
    assert flight.exit_code == ExitCode.FAULT and m.drones_landed == 1
    t_warn = warning["t_s"]
    t_land = next(t for t, o in flight.orders if isinstance(o, Land))
    assert t_land - t_warn >= 1.0  # the critical voltage counted only once held for battery_hold_s
    assert m.battery.min_v[3] == 3.3
    assert flight.z(3)[-1] < 0.05 and not any(d.crashed for d in flight.drones)


def test_a_battery_critical_lands_every_drone_with_land_all():
    flight = SimFlight(sim_config(guidance_s=6.0, flight={"on_drone_land": "land_all"}), vbat_v=list(FULL_V))
    flight.in_phase(Phase.GUIDANCE, 0.5, _drain(0, 3.0))
    flight.run()
    assert flight.machine.ended_by == EndedBy.FAULT
    assert any(f.endswith("landing every drone") for f in flight.machine.faults)
    assert "hold" not in flight.phases()


def test_the_telemetry_goes_into_the_log_rows():
    flight = SimFlight(sim_config(guidance_s=0.5), vbat_v=[4.1, 4.0, 3.9, 4.05])
    rows = []
    m = flight.machine
    step = m.step
    m.step = lambda inputs: rows.append(step(inputs)) or rows[-1]
    flight.run()
    last = [o.row for o in rows if o.row is not None][-1]
    assert last.vbat_v.tolist() == [4.1, 4.0, 3.9, 4.05]


def test_the_hand_at_a_wall_moves_the_formation_whole_inside_the_geofence():
    cfg = sim_config(guidance_s=1.0)
    flight = SimFlight(cfg, hand_before_m=(-1.6, 0.0, 1.0)).run()
    (approach,) = flight.events_of("approach")
    goals = np.asarray(approach["goals_m"])
    lo, hi = cfg.controller.safety.geofence_min_m, cfg.controller.safety.geofence_max_m
    assert np.all(goals >= np.asarray(lo) - 1e-9) and np.all(goals <= np.asarray(hi) + 1e-9)
    # The formation's spacing is kept (clipping each place would have collapsed some together).
    nominal = np.asarray(cfg.formation.nominal_m)
    assert np.allclose(goals - goals[0], nominal - nominal[0], atol=2e-3)  # the event rounds to 1 mm
    assert approach["shift_m"][0] > 0 and not approach["layered"]
    assert flight.exit_code == ExitCode.COMPLETED


def test_crossing_paths_fly_in_layers_one_leg_after_the_other():
    cfg = sim_config(guidance_s=1.0)
    flight = SimFlight(cfg)
    flight.drones[0].pos, flight.drones[1].pos = flight.drones[1].pos.copy(), flight.drones[0].pos.copy()
    flight.run()
    (approach,) = flight.events_of("approach")
    assert approach["layered"] and len(approach["legs_s"]) == 3
    assert "cf1 and cf2 would pass" in approach["advice"]
    legs = [(t, o) for t, o in flight.orders if isinstance(o, GoTo)]
    assert np.allclose([o.duration_s for _, o in legs], approach["legs_s"], atol=1e-3)
    # Each leg is sent once the one before is flown.
    starts = [t for t, _ in legs]
    assert all(b - a >= d - 1e-3 for a, b, d in zip(starts, starts[1:], approach["legs_s"]))
    heights = legs[0][1].goals_m[:, 2]
    assert len(set(np.round(heights, 3))) == 4  # a layer each
    guidance = next(e["t_s"] for e in flight.events_of("phase") if e["name"] == "guidance")
    assert guidance - starts[0] >= sum(approach["legs_s"]) - 1e-3
    assert flight.exit_code == ExitCode.COMPLETED


def test_a_drone_away_from_its_initial_position_is_refused_by_name():
    doc_cfg = sim_config()
    drones = list(doc_cfg.drones)
    drones[2] = dataclasses.replace(drones[2], initial_position_m=(1.5, 1.5, 0.0))
    flight = SimFlight(dataclasses.replace(doc_cfg, drones=tuple(drones))).run()
    assert flight.exit_code == ExitCode.REFUSED
    (fault,) = flight.machine.faults
    assert fault.startswith("run stopped: preflight: ") and "cf3" in fault
    assert [e["step"] for e in flight.events_of("preflight")] == ["all bodies tracked"]


def test_a_hand_outside_the_geofence_is_refused():
    flight = SimFlight(sim_config(), hand_before_m=(11.0, 0.0, 1.0)).run()
    assert flight.exit_code == ExitCode.REFUSED
    assert "outside the geofence" in flight.machine.faults[0]
