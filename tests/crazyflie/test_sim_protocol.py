"""Real, unmodified cflib against the simulated swarm's CRTP over UDP sockets."""

from __future__ import annotations

import socket
import struct
import threading
import time

import pytest
from cflib.crazyflie import Crazyflie
from cflib.crazyflie.log import LogConfig

from swarmtouch_sim.swarm.toc import LOG_TOC, PARAM_TOC


@pytest.mark.parametrize("n_drones", [1, 4, 16])
def test_real_cflib_reaches_fully_connected(make_swarm, connect_cf, n_drones):
    swarm = make_swarm(n_drones, clock="lockstep")
    cfs: list[Crazyflie] = []
    threads = [threading.Thread(target=lambda u=u: cfs.append(connect_cf(u, 20.0)))
               for u in swarm.uris]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(cfs) == n_drones
    for cf in cfs:
        assert cf.is_connected()
        assert cf.platform.get_protocol_version() == 12
        assert len([e for g in cf.log.toc.toc.values() for e in g]) == len(LOG_TOC)
        assert cf.param.get_value("commander.enHighLevel") == "1"
        assert float(cf.param.get_value("posCtlPid.zKp")) == pytest.approx(2.0)
    assert {swarm.counters(i).unknown_packets for i in range(n_drones)} == {0}


def test_log_block_delivers_state_estimate_at_requested_period(make_swarm, connect_cf):
    swarm = make_swarm(1, clock="lockstep")
    cf = connect_cf(swarm.uris[0])
    samples: list[tuple[int, dict]] = []
    started = threading.Event()
    log = LogConfig(name="estimate", period_in_ms=20)
    for axis in "xyz":
        log.add_variable(f"stateEstimate.{axis}", "float")
    log.add_variable("stateEstimate.vz", "float")
    log.data_received_cb.add_callback(lambda ts, data, _cfg: samples.append((ts, data)))
    log.started_cb.add_callback(lambda _cfg, ok: ok and started.set())
    cf.log.add_config(log)
    log.start()
    assert started.wait(5.0)

    swarm.advance(1.0)
    swarm.step(1)  # run the control tick at t = 1.0 s too
    deadline = time.monotonic() + 5.0
    while len(samples) < 50 and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.1)

    # Exactly one sample per 20 ms of simulated time, stamped on the firmware's clock.
    assert [ts for ts, _ in samples] == list(range(20, 1001, 20))
    start = swarm.config.start_positions_m()[0]
    assert samples[-1][1]["stateEstimate.x"] == pytest.approx(start[0], abs=1e-6)
    assert samples[-1][1]["stateEstimate.z"] == pytest.approx(0.0, abs=1e-6)


def test_log_blocks_with_too_many_bytes_are_refused_with_e2big(make_swarm, connect_cf):
    swarm = make_swarm(1, clock="lockstep")
    cf = connect_cf(swarm.uris[0])
    errors: list[str] = []
    done = threading.Event()
    log = LogConfig(name="big", period_in_ms=100)
    for name in ("x", "y", "z", "vx", "vy", "vz"):
        log.add_variable(f"stateEstimate.{name}", "float")
    log.add_variable("stateEstimate.roll", "uint16_t")  # 26 bytes: accepted by cflib's check
    cf.log.add_config(log)
    # Forge an APPEND beyond 26 bytes: cflib would refuse locally, the firmware must too.
    log.error_cb.add_callback(lambda _cfg, msg: (errors.append(msg), done.set()))
    log.started_cb.add_callback(lambda _cfg, ok: done.set())
    log.start()
    assert done.wait(5.0)
    assert not errors
    ident = cf.log.toc.get_element_id("stateEstimate.pitch")
    reply = swarm.inject(0, bytes([0x51, 7, log.id, 0x77, ident & 0xFF, ident >> 8]))
    assert reply == [bytes([0x5D, 7, log.id, 7])]  # E2BIG


def test_param_write_is_echoed_and_changes_the_simulated_controller(make_swarm, connect_cf):
    swarm = make_swarm(2, clock="lockstep")
    cf = connect_cf(swarm.uris[1])
    echoed = threading.Event()
    cf.param.add_update_callback(group="posCtlPid", name="zKp", cb=lambda n, v: echoed.set())
    cf.param.set_value("posCtlPid.zKp", 3.5)
    assert echoed.wait(5.0)
    assert cf.param.get_value("posCtlPid.zKp") == "3.5"
    assert swarm.param(1, "posCtlPid.zKp") == pytest.approx(3.5)
    assert swarm.param(0, "posCtlPid.zKp") == pytest.approx(2.0)


def test_read_only_param_is_refused_by_cflib_and_unchanged(make_swarm, connect_cf):
    swarm = make_swarm(1, clock="lockstep")
    cf = connect_cf(swarm.uris[0])
    with pytest.raises(AttributeError):
        cf.param.set_value("firmware.modified", 1)
    ident = [p.name for p in PARAM_TOC].index("firmware.modified")
    assert swarm.inject(0, bytes([0x2E]) + struct.pack("<HB", ident, 1)) == []
    assert swarm.param(0, "firmware.modified") == 0


def test_garbage_is_counted_never_fatal_and_cflib_still_connects(make_swarm, connect_cf):
    swarm = make_swarm(1, clock="lockstep")
    host, port = swarm.uris[0][len("udp://"):].split(":")
    junk = [b"", b"\x7c", b"\x7c\x07\x01", b"\x8c\xff", b"\x1c" + bytes(30), b"\x5d\x06\x01",
            b"\x2d\xff\xff", b"\x3c\x00", b"\x6d\x08" + b"\xff" * 28, b"\xac\x01\x02\x03"]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for raw in junk:
            s.sendto(raw, (host, int(port)))
    time.sleep(0.2)
    c = swarm.counters(0)
    assert c.unknown_packets + c.malformed_packets >= 7
    cf = connect_cf(swarm.uris[0])
    assert cf.is_connected()


def test_null_packet_probe_gets_an_answer_like_cflib_scan_expects(make_swarm):
    swarm = make_swarm(1, clock="lockstep")
    host, port = swarm.uris[0][len("udp://"):].split(":")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.settimeout(1.0)
        s.connect((host, int(port)))
        s.send(b"\xff")
        assert s.recv(64) == b"\xff"


def test_toc_cache_lets_a_second_connection_skip_the_download(make_swarm, tmp_path):
    swarm = make_swarm(1, clock="lockstep")
    for attempt in range(2):
        cf = Crazyflie(rw_cache=str(tmp_path))
        done = threading.Event()
        cf.fully_connected.add_callback(lambda _u: done.set())
        before = swarm.counters(0).rx_by_port.get("log", 0)
        cf.open_link(swarm.uris[0])
        assert done.wait(10.0)
        log_requests = swarm.counters(0).rx_by_port.get("log", 0) - before
        cf.close_link()
        if attempt == 0:
            assert log_requests > len(LOG_TOC)
        else:
            assert log_requests <= 2  # reset and TOC info only: the items came from the cache
