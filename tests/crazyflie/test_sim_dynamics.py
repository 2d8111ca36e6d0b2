"""Dynamics and firmware behaviour of the simulated Crazyflies, in lockstep (fast, exact).

Packets are built by cflib's own encoder classes and fed to the simulated firmware directly.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from swarmtouch_sim.swarm import SimulatedSwarm, SwarmConfig
from swarmtouch_sim.swarm.config import BatteryParams, EstimatorParams

DT_S = 0.01


def stream(swarm, cf, positions, seconds, *, extpos=None):
    """Send a position setpoint every 10 ms of simulated time (positions: callable or xyz)."""
    for k in range(int(round(seconds / DT_S))):
        x, y, z = positions(k * DT_S) if callable(positions) else positions
        cf.commander.send_position_setpoint(x, y, z, 0.0)
        if extpos is not None:
            cf.extpos.send_extpos(*extpos())
        swarm.advance(DT_S)


def test_high_level_takeoff_hovers_within_5cm_of_the_target(make_swarm, packets_to):
    swarm = make_swarm(1, clock="lockstep")
    cf = packets_to(swarm, 0)
    cf.high_level_commander.takeoff(0.5, 2.0)
    swarm.advance(8.0)
    s = swarm.state(0)
    assert s.flying and not s.on_ground and s.high_level_state == "flying"
    assert s.pos_m[2] == pytest.approx(0.5, abs=0.05)
    assert np.hypot(s.pos_m[0], s.pos_m[1]) < 0.01


def test_position_step_lags_like_the_firmware_pid_cascade(make_swarm, packets_to):
    swarm = make_swarm(1, clock="lockstep")
    cf = packets_to(swarm, 0)
    stream(swarm, cf, (0.0, 0.0, 0.5), 4.0)
    xs, pitch_deg, speed = [], [], []
    for _ in range(300):
        stream(swarm, cf, (1.0, 0.0, 0.5), DT_S)
        s = swarm.state(0)
        xs.append(s.pos_m[0])
        pitch_deg.append(np.degrees(s.rpy_rad[1]))
        speed.append(np.hypot(*s.vel_mps[:2]))
    t = (np.arange(len(xs)) + 1) * DT_S
    xs = np.array(xs)
    t50, t90 = t[np.argmax(xs >= 0.5)], t[np.argmax(xs >= 0.9)]
    # Position gain 2/s behind a velocity limit of 1 m/s (+10%) and a 20 degree tilt limit:
    # the drone needs most of a second to cover half a metre; it does not overshoot much.
    assert 0.5 < t50 < 1.0
    assert 0.9 < t90 < 1.6
    assert xs.max() < 1.05 and abs(xs[-1] - 1.0) < 0.01
    assert max(np.abs(pitch_deg)) <= 20.0 + 1e-6
    assert 1.0 < max(speed) < 1.3


def test_velocity_world_setpoint_flies_at_the_commanded_speed(make_swarm, packets_to):
    swarm = make_swarm(1, clock="lockstep")
    cf = packets_to(swarm, 0)
    cf.high_level_commander.takeoff(0.5, 1.5)
    swarm.advance(3.0)
    for _ in range(300):
        cf.commander.send_velocity_world_setpoint(0.5, -0.2, 0.0, 0.0)
        swarm.advance(DT_S)
    vx, vy, vz = swarm.state(0).vel_mps
    # Drag against a slow velocity integrator (ki = 1) leaves a few percent of error.
    assert vx == pytest.approx(0.5, rel=0.1) and vy == pytest.approx(-0.2, rel=0.1)
    assert abs(vz) < 0.02


def test_lost_setpoint_stream_levels_after_half_a_second_then_cuts_motors(make_swarm, packets_to):
    swarm = make_swarm(1, clock="lockstep")
    cf = packets_to(swarm, 0)
    stream(swarm, cf, (0.0, 0.0, 0.8), 5.0)
    stream(swarm, cf, (0.5, 0.0, 0.8), 0.3)  # leaning into a move when the stream stops
    swarm.advance(0.4)
    s = swarm.state(0)
    assert not s.levelled and s.motors_on
    swarm.advance(0.2)
    s = swarm.state(0)
    assert s.levelled and s.motors_on and not s.shut_down
    swarm.advance(0.5)
    s = swarm.state(0)
    assert abs(np.degrees(s.rpy_rad[0])) < 1.0 and abs(np.degrees(s.rpy_rad[1])) < 1.0
    assert s.pos_m[2] == pytest.approx(0.8, abs=0.1)  # the levelled drone still holds height
    swarm.advance(1.0)  # 2.1 s after the last setpoint
    s = swarm.state(0)
    assert s.shut_down and not s.motors_on
    swarm.advance(1.0)
    s = swarm.state(0)
    assert s.on_ground and s.crashed  # a free fall from 0.8 m


def test_high_level_hover_needs_no_link(make_swarm, packets_to):
    swarm = make_swarm(1, clock="lockstep")
    packets_to(swarm, 0).high_level_commander.takeoff(0.6, 2.0)
    swarm.advance(10.0)
    s = swarm.state(0)
    assert s.flying and not s.levelled and not s.shut_down
    assert s.pos_m[2] == pytest.approx(0.6, abs=0.05)


def test_notify_setpoint_stop_hands_over_to_high_level_land(make_swarm, packets_to):
    swarm = make_swarm(1, clock="lockstep")
    cf = packets_to(swarm, 0)
    stream(swarm, cf, (0.3, 0.2, 0.7), 5.0)
    cf.commander.send_notify_setpoint_stop(200)
    cf.high_level_commander.land(0.0, 2.5)
    swarm.advance(0.5)
    assert swarm.state(0).high_level_state == "landing"
    swarm.advance(3.0)
    s = swarm.state(0)
    assert s.on_ground and not s.motors_on and not s.crashed
    assert s.high_level_state == "idle"
    assert s.pos_m[0] == pytest.approx(0.3, abs=0.03) and s.pos_m[1] == pytest.approx(0.2, abs=0.03)


def test_notify_setpoint_stop_without_follow_up_stops_after_remain_valid(make_swarm, packets_to):
    swarm = make_swarm(1, clock="lockstep")
    cf = packets_to(swarm, 0)
    stream(swarm, cf, (0.0, 0.0, 0.5), 4.0)
    cf.commander.send_notify_setpoint_stop(100)
    swarm.advance(0.08)
    assert swarm.state(0).motors_on
    swarm.advance(0.06)
    assert swarm.state(0).shut_down


def test_emergency_stop_cuts_thrust_and_locks_until_reboot(make_swarm, packets_to):
    swarm = make_swarm(1, clock="lockstep")
    cf = packets_to(swarm, 0)
    cf.high_level_commander.takeoff(0.5, 1.5)
    swarm.advance(4.0)
    assert swarm.state(0).thrust_cmd_pwm > 30000
    cf.supervisor.send_emergency_stop()
    swarm.advance(0.004)
    s = swarm.state(0)
    assert s.thrust_cmd_pwm == 0.0 and s.locked
    swarm.advance(1.0)
    assert swarm.state(0).on_ground
    cf.high_level_commander.stop()
    cf.high_level_commander.takeoff(0.5, 1.5)
    swarm.advance(2.0)
    assert swarm.state(0).on_ground and not swarm.state(0).motors_on  # locked: no takeoff
    swarm.reboot(0)
    cf.high_level_commander.takeoff(0.5, 1.5)
    swarm.advance(3.0)
    assert swarm.state(0).flying


def test_unfed_emergency_watchdog_stops_the_drone(make_swarm, packets_to):
    swarm = make_swarm(1, clock="lockstep")
    cf = packets_to(swarm, 0)
    cf.high_level_commander.takeoff(0.5, 1.5)
    for _ in range(30):
        cf.supervisor.send_emergency_stop_watchdog()
        swarm.advance(0.1)
    assert swarm.state(0).motors_on
    swarm.advance(1.2)
    assert swarm.state(0).locked and not swarm.state(0).motors_on


def test_drones_closer_than_10cm_raise_the_collision_flag(make_swarm, packets_to):
    swarm = make_swarm(2, clock="lockstep", initial_positions_m=((0.0, 0.0, 0.0), (0.4, 0.0, 0.0)))
    a, b = packets_to(swarm, 0), packets_to(swarm, 1)
    a.high_level_commander.takeoff(0.5, 1.5)
    b.high_level_commander.takeoff(0.5, 1.5)
    swarm.advance(3.0)
    assert not swarm.states().in_collision.any()
    a.high_level_commander.go_to(0.17, 0.0, 0.5, 0.0, 2.0)
    b.high_level_commander.go_to(0.23, 0.0, 0.5, 0.0, 2.0)
    swarm.advance(3.0)
    st = swarm.states()
    assert st.in_collision.all() and (st.min_distance_m < 0.10).all()
    events = swarm.collision_events()
    assert len(events) == 1 and {events[0].drone_a, events[0].drone_b} == {0, 1}


def test_battery_sags_under_thrust_and_drains_with_flight_time(make_swarm, packets_to):
    # A tenth of the real capacity: 10 simulated seconds drain like 100 real ones.
    swarm = make_swarm(1, clock="lockstep", battery=BatteryParams(capacity_mah=25.0))
    cf = packets_to(swarm, 0)
    swarm.advance(0.5)
    resting_v = swarm.state(0).vbat_v
    cf.high_level_commander.takeoff(0.5, 1.5)
    swarm.advance(3.0)
    hover_v = swarm.state(0).vbat_v
    swarm.advance(10.0)
    later_v = swarm.state(0).vbat_v
    assert resting_v > hover_v + 0.15  # sag under ~2 A
    assert hover_v > later_v + 0.02
    assert 3.0 < later_v < 4.1
    assert swarm.state(0).flying


def test_low_battery_reports_low_power_state(make_swarm, connect_cf):
    swarm = make_swarm(1, clock="lockstep")
    swarm.set_battery_charge(0, 0.02)
    cf = connect_cf(swarm.uris[0])
    from cflib.crazyflie.log import LogConfig

    states: list[int] = []
    log = LogConfig(name="pm", period_in_ms=500)
    log.add_variable("pm.state", "int8_t")
    log.add_variable("pm.vbat", "float")
    log.data_received_cb.add_callback(lambda ts, data, _c: states.append((data["pm.state"], data["pm.vbat"])))
    cf.log.add_config(log)
    log.start()
    time.sleep(0.3)
    swarm.advance(6.0)
    deadline = time.monotonic() + 3.0
    while len(states) < 12 and time.monotonic() < deadline:
        time.sleep(0.02)
    assert states[0][1] < 3.2
    assert states[-1][0] == 3  # low power, after 5 s under the low-voltage threshold


def test_takeoff_is_refused_unless_the_planner_is_idle(make_swarm, packets_to):
    swarm = make_swarm(1, clock="lockstep")
    cf = packets_to(swarm, 0)
    cf.high_level_commander.takeoff(0.5, 1.0)
    cf.high_level_commander.takeoff(1.5, 1.0)
    assert [r[-1] for r in cf.replies] == [0, 1]  # the firmware's answer: second refused
    swarm.advance(4.0)
    assert swarm.state(0).pos_m[2] == pytest.approx(0.5, abs=0.05)


def test_legacy_thrust_is_ignored_until_a_zero_thrust_unlocks_it(make_swarm, packets_to):
    swarm = make_swarm(1, clock="lockstep")
    cf = packets_to(swarm, 0)
    for _ in range(20):
        cf.commander.send_setpoint(0.0, 0.0, 0.0, 45000)
        swarm.advance(DT_S)
    assert swarm.state(0).on_ground and not swarm.state(0).motors_on
    cf.commander.send_setpoint(0.0, 0.0, 0.0, 0)
    for _ in range(50):
        cf.commander.send_setpoint(0.0, 0.0, 0.0, 45000)
        swarm.advance(DT_S)
    assert swarm.state(0).flying and swarm.state(0).vel_mps[2] > 0.2


def test_extpos_estimator_follows_measurements_and_drifts_without_them(make_swarm, packets_to):
    swarm = make_swarm(1, clock="lockstep",
                       estimator=EstimatorParams(position_source="extpos", accel_bias_std_mps2=0.05))
    cf = packets_to(swarm, 0)

    def truth():
        return swarm.state(0).pos_m

    stream(swarm, cf, (0.0, 0.0, 0.5), 5.0, extpos=truth)
    s = swarm.state(0)
    assert np.linalg.norm(np.subtract(s.est_pos_m, s.pos_m)) < 0.01
    assert s.pos_m[2] == pytest.approx(0.5, abs=0.06)
    stream(swarm, cf, (0.0, 0.0, 0.5), 4.0)  # motion capture lost, setpoints continue
    s = swarm.state(0)
    assert np.linalg.norm(np.subtract(s.est_pos_m, s.pos_m)) > 0.05


def test_lockstep_runs_with_the_same_seed_repeat_exactly(packets_to):
    def run() -> np.ndarray:
        config = SwarmConfig(n_drones=3, base_port=0, seed=7, disturbance_force_std_n=0.01,
                             estimator=EstimatorParams(position_noise_std_m=0.005))
        with SimulatedSwarm(config, clock="lockstep") as swarm:
            for i in range(3):
                packets_to(swarm, i).high_level_commander.takeoff(0.4 + 0.1 * i, 1.5)
            swarm.advance(3.0)
            packets_to(swarm, 1).high_level_commander.go_to(1.0, 0.0, 0.5, 0.0, 1.0)
            swarm.advance(2.0)
            return swarm.states().pos_m

    first, second = run(), run()
    assert np.array_equal(first, second)
    assert not np.allclose(first[1], SwarmConfig(n_drones=3).start_positions_m()[1])


def test_realtime_clock_follows_the_wall_clock(make_swarm):
    swarm = make_swarm(2)
    t0_sim, t0_wall = swarm.time_s, time.monotonic()
    time.sleep(0.5)
    elapsed_sim, elapsed_wall = swarm.time_s - t0_sim, time.monotonic() - t0_wall
    assert elapsed_sim == pytest.approx(elapsed_wall, abs=0.1)
    with pytest.raises(RuntimeError, match="lockstep"):
        swarm.advance(1.0)


def test_states_are_read_only_snapshots(make_swarm):
    swarm = make_swarm(2, clock="lockstep")
    st = swarm.states()
    with pytest.raises(ValueError):
        st.pos_m[0, 0] = 1.0
    assert st.drone(1).uri == swarm.uris[1]


def test_bad_configuration_is_rejected_with_a_clear_message():
    with pytest.raises(ValueError, match="500 Hz"):
        SwarmConfig(physics_rate_hz=200.0)
    with pytest.raises(ValueError, match="initial_positions_m has 1 rows for 2 drones"):
        SwarmConfig(n_drones=2, initial_positions_m=((0.0, 0.0, 0.0),))
    with pytest.raises(ValueError, match="position_source"):
        SwarmConfig(estimator=EstimatorParams(position_source="gps"))


def test_state_listener_samples_the_truth_at_exact_simulated_times(make_swarm):
    swarm = make_swarm(2, clock="lockstep")
    samples = []
    remove = swarm.add_state_listener(samples.append, 0.01)
    swarm.advance(0.5)
    remove()
    swarm.advance(0.1)
    assert [round(s.t_s, 6) for s in samples] == [round(0.01 * k, 6) for k in range(1, 51)]
    assert samples[-1].pos_m.shape == (2, 3)


def test_truth_datagrams_round_trip_and_reject_foreign_data(make_swarm):
    from swarmtouch_sim.swarm import decode_truth, encode_truth

    swarm = make_swarm(3, clock="lockstep")
    swarm.advance(0.1)
    state = swarm.states()
    sample = decode_truth(encode_truth(state))
    assert sample.t_s == state.t_s
    assert np.allclose(sample.pos_m, state.pos_m, atol=1e-6)
    assert np.allclose(sample.quat_xyzw, state.quat_xyzw, atol=1e-6)
    assert (sample.flags["on_ground"] == state.on_ground).all()
    with pytest.raises(ValueError, match="not a version-1"):
        decode_truth(b"XXXX" + bytes(12))
    with pytest.raises(ValueError, match="has 20 bytes"):
        decode_truth(encode_truth(state)[:20])


def test_body_poses_feed_a_motion_capture_scene_by_name(make_swarm, packets_to):
    swarm = make_swarm(2, clock="lockstep")
    packets_to(swarm, 1).high_level_commander.takeoff(0.5, 1.0)
    swarm.advance(3.0)
    poses = swarm.body_poses()
    assert set(poses) == {"cf1", "cf2"}
    pos, quat = poses["cf2"]
    assert pos[2] == pytest.approx(0.5, abs=0.05) and len(quat) == 4
    assert set(swarm.body_poses(("a", "b"))) == {"a", "b"}
    with pytest.raises(ValueError, match="1 names for 2 drones"):
        swarm.body_poses(("a",))
