"""The simulator's per-step shortcuts for large swarms change nothing a client or test can see.

Three shortcuts (issue 16): pairwise distances one axis at a time, log blocks sampled only on the
drones that have one due, and body poses read without a whole snapshot. Each is checked against
the code it replaced, kept here as the reference: two swarms with the same seed fly the same
scripted run (drones flown into each other, one going silent, one rebooted, log blocks started
and stopped over real UDP), and every state array, every log datagram and every collision event
must be identical.
"""

from __future__ import annotations

import math
import socket
import struct
import time

import numpy as np
import pytest

from swarmtouch_sim.mocap import scene as mocap_scene
from swarmtouch_sim.swarm import SimulatedSwarm, SwarmConfig, crtp
from swarmtouch_sim.swarm.model import CollisionEvent, pairwise_distance2_m2
from swarmtouch_sim.swarm.toc import LOG_TOC

N = 8
_LOG_IDS = {v.name: k for k, v in enumerate(LOG_TOC)}


class ReferenceSwarm(SimulatedSwarm):
    """The simulator as it was: every drone asked for log data on every control tick."""

    def _step_once(self) -> None:
        with self._lock:
            if self._model.is_control_boundary():
                for i, fw in enumerate(self._firmware):
                    if self._responding[i] and self._front.has_peer(i):
                        packets = fw.due_log_packets()
                        if packets:
                            self._front.send(i, packets)
            self._model.step()
            if self._listeners:
                self._notify_listeners()


def _reference_collisions(model, t: float) -> None:
    """``SwarmModel._detect_collisions`` with the ``(n, n, 3)`` difference array it had."""
    pos = model.body.pos_m
    diff = pos[:, None, :] - pos[None, :, :]
    d2 = (diff * diff).sum(axis=2)
    np.fill_diagonal(d2, np.inf)
    model.min_distance_m = np.sqrt(d2.min(axis=1))
    close = d2 < model.config.collision_distance_m ** 2
    if not (close.any() or model._pair_close.any()):
        model.in_collision[:] = False
        return
    for a, b in np.argwhere(np.triu(close & ~model._pair_close, k=1)):
        model.collision_events.append(CollisionEvent(t, int(a), int(b), float(np.sqrt(d2[a, b]))))
        model.collision_count[[a, b]] += 1
    model._pair_close = close
    model.in_collision = close.any(axis=1)


def _log_block(block_id: int, names: tuple[str, ...], period_10ms: int) -> list[bytes]:
    types = {"supervisor.info": 2, "pm.state": 4}
    spec = b"".join(bytes([types.get(n, 7)]) + struct.pack("<H", _LOG_IDS[n]) for n in names)
    return [crtp.encode(crtp.PORT_LOG, 1, bytes([6, block_id]) + spec),
            crtp.encode(crtp.PORT_LOG, 1, bytes([3, block_id, period_10ms]))]


def _setpoint(x: float, y: float, z: float) -> bytes:
    return crtp.encode(crtp.PORT_GENERIC_SETPOINT, 0, bytes([7]) + struct.pack("<ffff", x, y, z, 0.0))


def _extpos(pos) -> bytes:
    return crtp.encode(crtp.PORT_LOCALIZATION, 0, struct.pack("<fff", *pos))


def _drain(sock: socket.socket) -> list[bytes]:
    out = []
    try:
        while True:
            out.append(sock.recv(64))
    except BlockingIOError:
        return out


class Run:
    """One swarm, its UDP peers (log blocks on every other drone) and what they received."""

    def __init__(self, cls: type[SimulatedSwarm], reference: bool) -> None:
        start = [(0.6 * (i % 4), 0.6 * (i // 4), 0.0) for i in range(N)]
        self.swarm = cls(SwarmConfig(n_drones=N, base_port=0, initial_positions_m=tuple(start),
                                     disturbance_force_std_n=0.002), clock="lockstep").start()
        if reference:
            model = self.swarm._model
            model._detect_collisions = lambda t: _reference_collisions(model, t)
        self.peers: list[socket.socket] = []
        self.received: list[list[bytes]] = [[] for _ in range(N)]
        for i in range(N):
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.setblocking(False)
            self.peers.append(sock)
            packets = [crtp.encode(crtp.PORT_LINK, 0, b"hi")]
            if i % 2 == 0:
                packets += _log_block(1, ("stateEstimate.x", "stateEstimate.z", "pm.vbat",
                                          "supervisor.info", "pm.state"), 1 + i)
                packets += _log_block(2, ("stateEstimate.y",), 3)
            self.send(i, packets)

    def send(self, i: int, packets: list[bytes]) -> None:
        """Send over UDP and wait until the drone has answered every packet."""
        before = self.swarm.counters(i).datagrams_received
        for packet in packets:
            self.peers[i].sendto(packet, ("127.0.0.1", self.swarm.base_port + i))
        deadline = time.monotonic() + 30.0
        while self.swarm.counters(i).datagrams_received < before + len(packets):
            assert time.monotonic() < deadline, "the simulated drone did not receive its packets"
            time.sleep(0.002)
        self.collect()

    def collect(self) -> None:
        for i, sock in enumerate(self.peers):
            self.received[i] += _drain(sock)

    def close(self) -> None:
        for sock in self.peers:
            sock.close()
        self.swarm.close()


def _script(run: Run, states: list) -> None:
    """3 s: take off, fly drones 0 and 1 into each other, drone 2 silent, drone 4 rebooted."""
    swarm = run.swarm
    for k in range(1500):
        if k % 6 == 0:
            pos = swarm.states().pos_m
            for i in range(N):
                goal = (0.6 * (i % 4), 0.6 * (i // 4), 1.0)
                if i in (0, 1) and k > 500:
                    goal = (0.3, 0.0, 1.0)
                swarm.inject(i, _setpoint(*goal))
                swarm.inject(i, _extpos(pos[i]))
        if k == 700:
            swarm.set_responding(2, False)
        if k == 1100:
            swarm.set_responding(2, True)
        if k == 900:
            swarm.reboot(4)
        if k == 1000:  # drone 4 gets a fresh block after its reboot; drone 6 stops block 1
            run.send(4, _log_block(3, ("stateEstimate.z",), 2))
            run.send(6, [crtp.encode(crtp.PORT_LOG, 1, bytes([4, 1]))])
        swarm.step()
        if k % 10 == 0:
            states.append(swarm.states())
    run.collect()


def _assert_same_state(a, b) -> None:
    for name, value in vars(a).items():
        other = getattr(b, name)
        if isinstance(value, np.ndarray):
            assert np.array_equal(value, other, equal_nan=value.dtype.kind == "f"), name
        else:
            assert value == other or name == "uris", name


def test_large_swarm_shortcuts_match_the_reference_step_for_step():
    new, ref = Run(SimulatedSwarm, False), Run(ReferenceSwarm, True)
    try:
        new_states: list = []
        ref_states: list = []
        _script(new, new_states)
        _script(ref, ref_states)
        assert len(new_states) == len(ref_states) == 150
        for a, b in zip(new_states, ref_states):
            _assert_same_state(a, b)
        final = new_states[-1]
        assert final.collision_count[0] > 0 and final.collision_count[1] > 0  # the run did collide
        assert new.swarm.collision_events() == ref.swarm.collision_events()
        assert new.received == ref.received
        log_data = [[d for d in got if d[0] >> 4 == crtp.PORT_LOG and d[0] & 3 == 2] for got in new.received]
        assert all(len(log_data[i]) > 20 for i in (0, 2, 4, 6))  # log blocks really streamed
        assert not any(log_data[i] for i in (1, 3, 5, 7))
        assert [new.swarm.counters(i) for i in range(N)] == [ref.swarm.counters(i) for i in range(N)]
    finally:
        new.close()
        ref.close()


def test_body_poses_equal_the_snapshot_they_used_to_come_from():
    swarm = SimulatedSwarm(SwarmConfig(n_drones=5, base_port=0), clock="lockstep").start()
    try:
        for i in range(5):
            swarm.inject(i, _setpoint(0.2 * i, -0.1 * i, 0.8))
        swarm.advance(1.5)
        st = swarm.states()
        names = tuple(f"d{i}" for i in range(5))
        expected = {name: (tuple(map(float, st.pos_m[i])), tuple(map(float, st.quat_xyzw[i])))
                    for i, name in enumerate(names)}
        assert swarm.body_poses(names) == expected
        assert list(swarm.body_poses()) == [f"cf{i + 1}" for i in range(5)]
        with pytest.raises(ValueError, match="4 names for 5 drones"):
            swarm.body_poses(names[:4])
    finally:
        swarm.close()


@pytest.mark.parametrize("n", [2, 3, 50, 100])
def test_pairwise_distances_are_bit_identical_to_the_difference_array(n):
    rng = np.random.default_rng(n)
    for scale in (1e-3, 1.0, 1e3):
        pos = rng.normal(0.0, 2.0, (n, 3)) * scale
        diff = pos[:, None, :] - pos[None, :, :]
        ref = (diff * diff).sum(axis=2)
        np.fill_diagonal(ref, np.inf)
        assert np.array_equal(pairwise_distance2_m2(pos), ref)


@pytest.mark.parametrize("value", [0.0, -1.5, 1e30, mocap_scene.WIRE_LIMIT_M, -mocap_scene.WIRE_LIMIT_M,
                                   math.nextafter(mocap_scene.WIRE_LIMIT_M, math.inf), 3e38, -3.4e38,
                                   math.inf, -math.inf, math.nan])
def test_wire_check_agrees_with_isfinite_and_abs(value):
    values = (0.1, value, -0.2)
    reference = all(math.isfinite(v) and abs(v) <= mocap_scene.WIRE_LIMIT_M for v in values)
    assert mocap_scene._on_the_wire(values) is reference


def test_scene_streams_unsendable_bodies_as_not_tracked_and_the_rest_as_given():
    good = ((0.5, -1.0, 1.2), (0.0, 0.0, 0.38268343236, 0.92387953251))
    bad = {"nan": ((math.nan, 0.0, 1.0), good[1]), "inf": (good[0], (0.0, 0.0, math.inf, 1.0)),
           "huge": ((3.0e38, 0.0, 0.0), good[1])}
    feed = {"a": good, **bad, "b": (np.array(good[0]), np.array(good[1]))}
    scene = mocap_scene.MocapScene(None, extra_bodies=lambda: feed)
    bodies, changed = scene.sample(0.0, with_markers=False)
    assert changed and [b.name for b in bodies] == ["a", "nan", "inf", "huge", "b"]
    by_name = {b.name: b for b in bodies}
    for name in bad:
        assert not by_name[name].tracking_valid and by_name[name].pos_m == mocap_scene.LOST_POS_M
    for name in ("a", "b"):
        assert by_name[name].tracking_valid and by_name[name].pos_m == good[0] and by_name[name].quat_xyzw == good[1]
    scene.set_tracking_lost("b")
    assert [b.tracking_valid for b in scene.sample(0.1, with_markers=False)[0]] == [True, False, False, False, False]


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("kind, fmt, slot", [(7, "<ffff", 2), (10, "<ffff", 3), (1, "<ffff", 0), (11, "<fffHB", 1)])
def test_a_non_finite_setpoint_is_counted_malformed_and_changes_nothing(kind, fmt, slot, bad):
    swarm = SimulatedSwarm(SwarmConfig(n_drones=1, base_port=0), clock="lockstep")
    try:
        values = [0.0, 0.0, 0.0, 0, 0] if fmt.endswith("HB") else [0.0, 0.0, 1.0, 0.0]
        values[slot] = bad
        before = swarm._model.commander.active.copy()
        assert swarm.inject(0, crtp.encode(crtp.PORT_GENERIC_SETPOINT, 0, bytes([kind]) + struct.pack(fmt, *values))) == []
        counters = swarm.counters(0)
        assert counters.malformed_packets == 1 and counters.setpoints_received == 0
        assert np.array_equal(swarm._model.commander.active.pos_m, before.pos_m)
        values[slot] = 3.0e38  # large but finite float32 values still pass
        swarm.inject(0, crtp.encode(crtp.PORT_GENERIC_SETPOINT, 0, bytes([kind]) + struct.pack(fmt, *values)))
        assert swarm.counters(0).setpoints_received == 1
    finally:
        swarm.close()


def _reference_supervisor_bits(m, i: int) -> int:
    """``SwarmModel.supervisor_bits`` as it was, from the whole-swarm properties."""
    from swarmtouch_sim.swarm import model as mdl
    hl_state = int(m.planner.state[i])
    hl_active = hl_state in (mdl.FLYING, mdl.LANDING) and m.commander.priority[i] == mdl.PRIORITY_HIGHLEVEL
    bits = {mdl.BIT_IS_ARMED: m.armed[i], mdl.BIT_CAN_BE_ARMED: not m.locked[i] and not m.armed[i],
            mdl.BIT_AUTO_ARMED: m.auto_armed[i], mdl.BIT_CAN_FLY: m.can_fly(i), mdl.BIT_IS_FLYING: m.flying[i],
            mdl.BIT_TUMBLED: m.tumbled[i], mdl.BIT_LOCKED: m.locked[i], mdl.BIT_CRASHED: m.crashed[i],
            mdl.BIT_HL_ACTIVE: hl_active,
            mdl.BIT_HL_FINISHED: hl_active and bool(m.planner.trajectory_finished(m.t_s)[i]),
            mdl.BIT_HL_DISABLED: hl_state == mdl.DISABLED}
    return sum(1 << bit for bit, on in bits.items() if on)


def test_one_drone_supervisor_bits_and_power_state_match_the_whole_swarm_arrays():
    n = 6
    swarm = SimulatedSwarm(SwarmConfig(n_drones=n, base_port=0, arming_required=(False,) * 5 + (True,)),
                           clock="lockstep")
    m = swarm._model
    seen_bits, seen_power = set(), set()
    try:
        swarm.set_battery_charge(3, 0.02)
        for i in (0, 1, 2):  # high-level takeoff, then drone 1 lands and drone 2 is stopped
            swarm.inject(i, crtp.encode(crtp.PORT_HIGH_LEVEL, 0, bytes([7, 0]) + struct.pack("<ff?f", 0.8, 0.0, True, 1.0)))
        for k in range(4000):
            if k % 10 == 0:
                swarm.inject(3, _setpoint(0.0, 0.0, 0.6))
                swarm.inject(4, _setpoint(0.5, 0.5, 0.9))
            if k == 1500:
                swarm.inject(1, crtp.encode(crtp.PORT_HIGH_LEVEL, 0, bytes([8, 0]) + struct.pack("<ff?f", 0.0, 0.0, True, 1.0)))
                swarm.inject(2, crtp.encode(crtp.PORT_HIGH_LEVEL, 0, bytes([3, 0])))
            if k == 2500:
                swarm.inject(4, crtp.encode(crtp.PORT_LOCALIZATION, 1, bytes([3])))  # emergency stop
            swarm.step()
            if k % 25 == 0:
                ref_power = m.batteries.power_state(m.t_s)
                for i in range(n):
                    bits = m.supervisor_bits(i)
                    assert bits == _reference_supervisor_bits(m, i), (k, i)
                    assert m.power_state(i) == int(ref_power[i]), (k, i)
                    seen_bits.add(bits)
                    seen_power.add(m.power_state(i))
        assert len(seen_bits) >= 6 and len(seen_power) >= 2  # the run went through many states
    finally:
        swarm.close()
