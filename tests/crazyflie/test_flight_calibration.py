"""The simulated Crazyflie against the three shared real flights (issue 17).

Each flight's recorded setpoints are replayed into the simulator; per drone the sim-versus-real
xy RMS must be within 1.1x that of the best dead-time + first-order-lag model fitted to the same
drone and flight, and the z RMS at most 2 cm.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from swarmtouch_sim.swarm.config import CommanderTiming, EstimatorParams, SwarmConfig
from swarmtouch_sim.swarm.flight_replay import (crazyflie_ros_vicon_config, fit_lag_model,
                                                load_flight, replay_flight)
from swarmtouch_sim.swarm.model import SwarmModel

from tests.crazyflie.flights_data import BAG_FLIGHT, FLIGHT_NAMES, flights_dir


@pytest.mark.parametrize("name", FLIGHT_NAMES)
def test_replayed_flight_matches_the_real_drones(name):
    flight = load_flight(flights_dir() / name)
    assert flight.drones == ["cf1", "cf2", "cf3"]
    result = replay_flight(flight)
    for drone in flight.drones:
        _, _, z_rms, xy_rms, _ = result.rms_m(drone)
        lag_rms, dead_s, lag_s = fit_lag_model(flight, drone)
        assert 0.1 < dead_s < 0.35 and 0.05 < lag_s < 0.3  # the fit itself is sane
        assert xy_rms <= 1.1 * lag_rms, f"{name} {drone}: sim {xy_rms:.4f} m vs lag model {lag_rms:.4f} m"
        assert z_rms <= 0.02, f"{name} {drone}: z RMS {z_rms:.4f} m"


def test_the_pid_cascade_does_not_explain_the_fast_flight():
    # The controller choice is what the data decide: with the same latencies the firmware's
    # PID cascade lags the real drones (this is why the calibration flies Mellinger).
    flight = load_flight(flights_dir() / BAG_FLIGHT)
    base = crazyflie_ros_vicon_config(3, ((0.0, 0.0, 1.0),) * 3)
    pid = replace(base, controller=replace(base.controller, kind="pid"))
    mel, pidr = replay_flight(flight), replay_flight(flight, config=pid)
    for drone in flight.drones:
        assert pidr.rms_m(drone)[3] > 1.1 * fit_lag_model(flight, drone)[0]
        assert mel.rms_m(drone)[3] < 0.8 * pidr.rms_m(drone)[3]


def test_bag_and_folder_are_the_same_flight():
    folder = load_flight(flights_dir() / BAG_FLIGHT)
    bag = load_flight(flights_dir() / BAG_FLIGHT / "recording.bag")
    for drone in folder.drones:
        np.testing.assert_allclose(bag.setpoints[drone].pos_m, folder.setpoints[drone].pos_m, atol=1e-9)
        np.testing.assert_allclose(bag.measured[drone].t_s, folder.measured[drone].t_s, atol=1e-6)


def test_tracking_latency_delays_the_estimate_by_whole_control_ticks():
    cfg = SwarmConfig(n_drones=1, initial_positions_m=((0.0, 0.0, 1.0),),
                      estimator=EstimatorParams(measurement_latency_s=0.03, measurement_rate_hz=100.0))
    model = SwarmModel(cfg)
    truth = []
    for _ in range(200):  # free fall: the truth moves every tick
        if model.is_control_boundary():
            truth.append(model.body.pos_m[0, 2])
        model.step()
    model.step()  # one more tick boundary
    est_now = model.est_pos_m[0, 2]
    assert est_now == pytest.approx(truth[-3], abs=1e-12)  # 3 ticks = 30 ms old


def test_setpoint_latency_holds_a_setpoint_back():
    cfg = SwarmConfig(n_drones=1, initial_positions_m=((0.0, 0.0, 1.0),),
                      commander=CommanderTiming(setpoint_latency_s=0.05))
    model = SwarmModel(cfg)
    from swarmtouch_sim.swarm.commander import MODE_ABS, Setpoint

    model.apply_setpoint(0, Setpoint(modes=(MODE_ABS,) * 3 + (0, 0, MODE_ABS), pos_m=(1.0, 0.0, 1.0)))
    for _ in range(24):  # 48 ms
        model.step()
    assert model.commander.active.pos_m[0, 0] == 0.0
    for _ in range(2):
        model.step()
    assert model.commander.active.pos_m[0, 0] == 1.0


def test_mellinger_hovers_and_tracks_a_step_without_overshooting_much():
    cfg = crazyflie_ros_vicon_config(1, ((0.0, 0.0, 1.0),))
    model = SwarmModel(cfg)
    from swarmtouch_sim.swarm.commander import MODE_ABS, MODE_DISABLE, Setpoint

    modes = (MODE_ABS, MODE_ABS, MODE_ABS, MODE_DISABLE, MODE_DISABLE, MODE_ABS)
    xs = []
    for k in range(3000):  # 6 s: 2 s hover, then a 0.5 m step in x
        if k % 25 == 0:
            model.apply_setpoint(0, Setpoint(modes=modes, pos_m=(0.5 if k >= 1000 else 0.0, 0.0, 1.0)))
        model.step()
        if k == 999:
            assert np.allclose(model.body.pos_m[0], (0.0, 0.0, 1.0), atol=0.02)
        xs.append(model.body.pos_m[0, 0])
    xs = np.array(xs[1000:])
    t50 = np.argmax(xs >= 0.25) * model.dt_s
    assert 0.3 < t50 < 1.0  # kd/kp = 0.5 s behind the setpoint, as the real drones
    # The firmware's xy integral (ki_xy 0.05) overshoots by about 10 % and pulls back slowly.
    assert xs.max() < 0.56 and abs(xs[-1] - 0.5) < 0.03


def test_the_lag_model_is_the_first_order_recurrence_from_the_first_setpoint():
    from swarmtouch_sim.swarm.flight_replay import Track, lag_model

    rng = np.random.default_rng(3)
    sp = Track(np.cumsum(rng.uniform(0.005, 0.05, 200)), rng.normal(size=(200, 2)))
    t_s = np.linspace(sp.t_s[0], sp.t_s[-1], 500)
    dt_s, dead_s, lag_s = 0.005, 0.12, 0.08
    grid = np.arange(sp.t_s[0], t_s[-1] + dt_s, dt_s)
    u = sp.pos_m[np.clip(np.searchsorted(sp.t_s, grid - dead_s, side="right") - 1, 0, None)]
    a, y = 1.0 - np.exp(-dt_s / lag_s), [u[0]]
    for k in range(1, len(u)):
        y.append(y[-1] + a * (u[k] - y[-1]))
    expected = np.column_stack([np.interp(t_s, grid, np.array(y)[:, j]) for j in range(2)])
    np.testing.assert_allclose(lag_model(sp, t_s, dead_s, lag_s, dt_s), expected, rtol=0, atol=1e-12)
