"""The swarm link (real cflib) flying the simulated swarm over real UDP sockets, in real time."""

from __future__ import annotations

import socket
import threading
import time

import numpy as np
import pytest
from cflib.crazyflie.syncCrazyflie import SyncCrazyflie
from cflib.positioning.position_hl_commander import PositionHlCommander

from swarmtouch.links.crazyflie import (CrazyflieSwarmLink, PreflightError, SwarmConnectError,
                                        SwarmLinkConfig)
from swarmtouch_sim.swarm.config import EstimatorParams

FAST = SwarmLinkConfig(connect_timeout_s=5.0, estimator_settle_timeout_s=5.0)


def hover_goals(swarm, height_m):
    goals = swarm.config.start_positions_m().copy()
    goals[:, 2] = height_m
    return goals


def test_sync_crazyflie_position_hl_commander_flight_ends_within_5cm(make_swarm):
    swarm = make_swarm(1)
    goal = (0.4, -0.3)
    with SyncCrazyflie(swarm.uris[0]) as scf:
        with PositionHlCommander(scf, default_height=0.5, default_velocity=0.6) as pc:
            pc.go_to(goal[0], goal[1], 0.5)
            time.sleep(1.0)
            aloft = swarm.state(0)
    assert aloft.pos_m == pytest.approx((goal[0], goal[1], 0.5), abs=0.05)
    time.sleep(0.3)
    landed = swarm.state(0)
    assert landed.on_ground and not landed.motors_on and not landed.crashed
    assert np.hypot(landed.pos_m[0] - goal[0], landed.pos_m[1] - goal[1]) < 0.05


def test_link_streams_80hz_setpoints_and_extpos_to_4_drones_for_10s_without_loss(make_swarm):
    swarm = make_swarm(4)
    with CrazyflieSwarmLink(swarm.uris, FAST) as link:
        link.preflight()
        link.takeoff(0.5, 1.0)
        goals = hover_goals(swarm, 0.5)
        before = [swarm.counters(i) for i in range(4)]
        period = 1.0 / 80.0
        next_tick = time.monotonic()
        late_ticks = 0
        for k in range(800):
            link.send_extpos(swarm.states().pos_m)
            link.send_setpoints(goals + [0.2 * np.sin(k * period), 0.0, 0.0])
            next_tick += period
            delay = next_tick - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                late_ticks += 1
        assert link.flush(2.0)
        time.sleep(0.2)
        sent = link.counters()
        received = [swarm.counters(i) for i in range(4)]
        link.land()
    for c, r, b in zip(sent, received, before):
        # Every packet that left the host arrived. The sender may replace a setpoint that was
        # still queued when the next tick came (a starved CPU); that is reported, and rare.
        assert r.setpoints_received - b.setpoints_received == c.setpoints_sent, (c, r)
        assert r.extpos_received - b.extpos_received == c.extpos_sent, (c, r)
        assert c.setpoints_sent + c.extpos_sent + c.stream_superseded == 1600, c
        # Superseded setpoints follow CPU starvation: 8 of 800 on an idle machine at most, 10
        # seen with other test suites running beside this one; 2 % is still "rare".
        assert c.stream_superseded <= 16 and c.send_errors == 0, c
    assert not swarm.states().crashed.any()


def test_silent_drone_is_detected_within_the_timeout_and_the_others_land(make_swarm):
    swarm = make_swarm(4)
    lost = []
    detected = threading.Event()
    config = SwarmLinkConfig(connect_timeout_s=5.0, lost_link_timeout_s=0.4)

    def on_lost(event):
        lost.append((event, time.monotonic()))
        detected.set()

    with CrazyflieSwarmLink(swarm.uris, config, on_link_lost=on_lost) as link:
        link.takeoff(0.5, 1.0)
        goals = hover_goals(swarm, 0.5)
        silenced_at = None
        for k in range(240):
            if k == 80:
                swarm.set_responding(2, False)
                silenced_at = time.monotonic()
            link.send_extpos(swarm.states().pos_m)
            link.send_setpoints(goals)
            if detected.is_set():
                break
            time.sleep(1 / 80)
        assert detected.wait(2.0)
        event, seen_at = lost[0]
        assert event.index == 2 and "nothing received" in event.reason
        assert seen_at - silenced_at < config.lost_link_timeout_s + 0.3
        # Streaming is refused while landing; the landing was started by the link itself.
        assert link.send_setpoints(goals) == 0
        time.sleep(3.5)
        st = swarm.states()
        for i in (0, 1, 3):
            assert st.on_ground[i] and not st.motors_on[i] and not st.crashed[i], st.drone(i)
        assert link.drone(2).phase == "lost"
        # A loop that keeps streaming after the automatic landing must not lift them again.
        assert link.send_setpoints(goals) == 0
    assert swarm.state(2).shut_down  # the silent drone's own watchdog stopped it


def test_port_with_nobody_behind_it_fails_fast_with_a_clear_message():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    link = CrazyflieSwarmLink([f"udp://127.0.0.1:{port}"], SwarmLinkConfig(connect_timeout_s=2.0))
    start = time.monotonic()
    with pytest.raises(SwarmConnectError) as err:
        link.connect()
    assert time.monotonic() - start < 3.5
    text = str(err.value)
    assert f"udp://127.0.0.1:{port}" in text and "0/1 drones connected" in text
    assert "is the simulator or CrazySim running?" in text or "no reply within" in text


# connect() may overrun its timeout by this much (cflib's close_link of a dead UDP link takes
# ~1.9 s; it now runs in the background).
CONNECT_SLACK_S = 0.3


def test_silent_endpoint_times_out_instead_of_hanging(make_swarm):
    swarm = make_swarm(2)
    swarm.set_responding(1, False)  # a socket that takes packets and never answers
    start = time.monotonic()
    with pytest.raises(SwarmConnectError) as err:
        CrazyflieSwarmLink(swarm.uris, SwarmLinkConfig(connect_timeout_s=1.5)).connect()
    took_s = time.monotonic() - start
    assert took_s < 1.5 + CONNECT_SLACK_S
    report = err.value.report
    assert report.connected == (0,) and report.missing == (1,)
    assert report.results[1].phase == "no_reply"
    assert "no reply within 1.5 s" in str(err.value)
    assert 1.5 <= report.elapsed_s <= took_s  # the whole call, as the caller waited for it


@pytest.mark.parametrize("dead", ["silent", "nobody_listens"])
def test_connect_with_a_dead_drone_returns_on_time_and_its_link_closes_later(dead, make_swarm):
    swarm = make_swarm(2)
    uris = list(swarm.uris)
    if dead == "silent":
        swarm.set_responding(1, False)  # takes packets, never answers: waits out the timeout
    else:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            uris[1] = f"udp://127.0.0.1:{s.getsockname()[1]}"  # refused at once
    link = CrazyflieSwarmLink(uris, SwarmLinkConfig(connect_timeout_s=1.0, on_missing="continue"))
    start = time.monotonic()
    report = link.connect()
    took_s = time.monotonic() - start
    try:
        assert took_s < 1.0 + CONNECT_SLACK_S
        assert report.connected == (0,) and report.missing == (1,)
        assert took_s - 0.1 <= report.elapsed_s <= took_s  # the whole call
        assert f"in {report.elapsed_s:.2f} s" in report.summary()
        assert link._closers, "the dead link is closed in the background"
    finally:
        link.close()
    assert not any(t.is_alive() for t in link._closers)  # close() waited for the closing


def test_on_missing_continue_flies_the_drones_that_answered(make_swarm):
    swarm = make_swarm(3)
    swarm.set_responding(0, False)
    config = SwarmLinkConfig(connect_timeout_s=1.5, on_missing="continue")
    with CrazyflieSwarmLink(swarm.uris, config) as link:
        assert link.report.missing == (0,)
        link.takeoff(0.4, 1.0)
        time.sleep(1.0)
        st = swarm.states()
        assert not st.flying[0] and st.flying[1] and st.flying[2]
        # Rows of missing drones are ignored: the loop always passes every drone.
        assert link.send_setpoints(hover_goals(swarm, 0.4)) == 2
    assert not swarm.states().flying.any()


def test_emergency_stop_cuts_thrust(make_swarm):
    swarm = make_swarm(2)
    with CrazyflieSwarmLink(swarm.uris, FAST) as link:
        link.takeoff(0.5, 1.0)
        time.sleep(0.5)
        assert swarm.state(0).thrust_cmd_pwm > 0
        link.emergency_stop([0])
        assert link.flush(1.0)
        time.sleep(0.05)
        s0, s1 = swarm.state(0), swarm.state(1)
        assert s0.thrust_cmd_pwm == 0.0 and s0.locked
        assert s1.flying
        assert link.send_setpoints(hover_goals(swarm, 0.5)) == 1  # drone 0 takes no more
    assert swarm.state(0).on_ground


def test_exception_inside_the_with_block_lands_every_drone(make_swarm):
    swarm = make_swarm(2)
    with pytest.raises(KeyboardInterrupt):
        with CrazyflieSwarmLink(swarm.uris, FAST) as link:
            link.takeoff(0.5, 1.0)
            for _ in range(40):
                link.send_setpoints(hover_goals(swarm, 0.5))
                time.sleep(1 / 80)
            raise KeyboardInterrupt  # what Ctrl-C raises in the control loop
    st = swarm.states()
    assert st.on_ground.all() and not st.motors_on.any() and not st.crashed.any()


def test_preflight_reports_an_estimator_that_never_settles(make_swarm):
    swarm = make_swarm(1, estimator=EstimatorParams(position_source="extpos"))
    config = SwarmLinkConfig(connect_timeout_s=5.0, estimator_settle_timeout_s=1.5)
    with CrazyflieSwarmLink(swarm.uris, config) as link:
        with pytest.raises(PreflightError) as err:
            link.preflight()  # no send_extpos: with motion capture nothing would settle
        assert 0 in err.value.failures
        assert "stream send_extpos() before preflight" in str(err.value)
        assert swarm.param(0, "stabilizer.estimator") == 2
        assert swarm.param(0, "kalman.resetEstimation") == 0


def test_preflight_passes_once_extpos_streams(make_swarm):
    swarm = make_swarm(2, estimator=EstimatorParams(position_source="extpos"))
    with CrazyflieSwarmLink(swarm.uris, FAST) as link:
        stop = threading.Event()

        def mocap():
            while not stop.is_set():
                link.send_extpos(swarm.states().pos_m)
                time.sleep(0.01)

        feeder = threading.Thread(target=mocap)
        feeder.start()
        try:
            link.preflight()
        finally:
            stop.set()
            feeder.join()
    assert swarm.counters(0).param_writes >= 4


def test_per_tick_calls_reject_bad_input_and_send_nothing(make_swarm):
    swarm = make_swarm(2, clock="lockstep")
    with CrazyflieSwarmLink(swarm.uris, FAST) as link:
        with pytest.raises(ValueError, match=r"shape \(2, 3\)"):
            link.send_setpoints(np.zeros((3, 3)))
        bad = np.zeros((2, 3))
        bad[1, 2] = np.nan
        with pytest.raises(ValueError, match=r"non-finite values in rows \[1\]"):
            link.send_setpoints(bad)
        with pytest.raises(ValueError, match="positive"):
            link.takeoff(0.5, 0.0)
        assert link.flush(1.0)
        assert all(c.setpoints_sent == 0 for c in link.counters())


def test_config_rejects_unsafe_values():
    with pytest.raises(ValueError, match="on_missing"):
        SwarmLinkConfig(on_missing="ignore")
    with pytest.raises(ValueError, match="ping period"):
        SwarmLinkConfig(lost_link_timeout_s=0.1)


def test_second_interrupt_while_landing_cuts_the_motors(make_swarm):
    import os
    import signal

    swarm = make_swarm(2)
    # Ctrl-C as Python delivers it by default, whatever handler an earlier test of the session
    # left behind (a full CI run once had one that swallowed SIGINT here).
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with CrazyflieSwarmLink(swarm.uris, FAST) as link:
            link.takeoff(0.6, 1.0)
            assert all(c.phase == "airborne" for c in link.counters()), link.counters()
            threading.Timer(0.4, os.kill, args=(os.getpid(), signal.SIGINT)).start()
            with pytest.raises(KeyboardInterrupt):
                link.land(duration_s=3.0)
            assert link.flush(1.0)
            time.sleep(0.05)
            assert swarm.states().locked.all() and not swarm.states().motors_on.any()
    finally:
        signal.signal(signal.SIGINT, previous)
