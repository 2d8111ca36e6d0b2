"""``swarmtouch demo --foxglove``: a client speaking Foxglove's WebSocket protocol (as Foxglove
does, written here with ``websockets``) sees the run's channels, receives /scene at the tick
rate, and its call of the Land all service lands the simulated swarm (issue 14)."""

from __future__ import annotations

import json
import os
import re
import signal
import struct
import subprocess
import sys
import threading
import time

import numpy as np
from websockets.sync.client import connect

from tests.runtime.runtime_testkit import DRONES, QUICK_DEMO_ARGS, read_truth, only_run_dir

TICK_HZ = 80.0
#: foxglove-sdk 0.30 speaks this subprotocol (it refuses the older foxglove.websocket.v1 alone).
SUBPROTOCOL = "foxglove.sdk.v1"


def _wait_for_output(path, pattern: str, process, timeout_s: float = 90.0) -> re.Match:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        found = re.search(pattern, path.read_text())
        if found:
            return found
        assert process.poll() is None, "the demo exited early:\n" + path.read_text()
        time.sleep(0.1)
    raise AssertionError(f"no {pattern!r} within {timeout_s} s:\n" + path.read_text())


def _json_until(ws, predicate, timeout_s: float = 60.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        frame = ws.recv(timeout=max(0.1, deadline - time.monotonic()))
        if isinstance(frame, str):
            message = json.loads(frame)
            if predicate(message):
                return message
    raise AssertionError("no such message from the server")


def call_service(ws, service_id: int, call_id: int, timeout_s: float = 30.0) -> dict:
    """Call a service with an empty JSON request (Foxglove's binary ServiceCallRequest); its reply."""
    encoding = b"json"
    ws.send(struct.pack("<BIII", 0x02, service_id, call_id, len(encoding)) + encoding + b"{}")
    deadline = time.monotonic() + timeout_s
    while True:
        frame = ws.recv(timeout=max(0.1, deadline - time.monotonic()))
        if isinstance(frame, bytes) and frame[0] == 0x03:
            got_service, got_call, n = struct.unpack_from("<III", frame, 1)
            assert (got_service, got_call) == (service_id, call_id)
            return json.loads(frame[13 + n:])
        assert not (isinstance(frame, str) and json.loads(frame).get("op") == "serviceCallFailure"), frame


def services_of(ws) -> dict[str, dict]:
    return {s["name"]: s for s in _json_until(ws, lambda m: m.get("op") == "advertiseServices")["services"]}


def test_a_foxglove_client_sees_the_flight_and_lands_it(tmp_path):
    out = tmp_path / "demo.out"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path), "PYTHONUNBUFFERED": "1"}
    with open(out, "w") as sink:
        process = subprocess.Popen([sys.executable, "-m", "swarmtouch", "demo", "--guidance", "60", "--runs",
                                    str(tmp_path / "runs"), "--foxglove", "0", *QUICK_DEMO_ARGS], stdout=sink, stderr=subprocess.STDOUT,
                                   env=env)
    try:
        port = int(_wait_for_output(out, r"ws://127\.0\.0\.1:(\d+)", process).group(1))
        with connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], open_timeout=30, max_size=None) as ws:
            assert ws.subprotocol == SUBPROTOCOL
            channels: dict[str, dict] = {}
            by_name: dict[str, dict] = {}
            wanted = {"/scene", "/tf", "/goals", "/drones/measured", "/drones/state", "/log"}
            deadline = time.monotonic() + 90
            while not (wanted <= set(channels) and {"/land_all", "/emergency_stop"} <= set(by_name)):
                assert time.monotonic() < deadline, f"advertised only {sorted(channels)}, services {sorted(by_name)}"
                message = _json_until(ws, lambda m: m.get("op") in ("advertise", "advertiseServices"))
                channels.update({c["topic"]: c for c in message.get("channels", [])})
                by_name.update({c["name"]: c for c in message.get("services", [])})
            assert channels["/scene"]["schemaName"] == "foxglove.SceneUpdate"
            assert channels["/scene"]["encoding"] == "protobuf"
            _wait_for_output(out, r"\] guidance", process)
            ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": channels["/scene"]["id"]}]}))
            stamps = []
            start = time.monotonic()
            while time.monotonic() - start < 3.0:
                frame = ws.recv(timeout=5)
                if isinstance(frame, bytes) and frame[0] == 0x01:
                    subscription, log_time_ns = struct.unpack_from("<IQ", frame, 1)
                    assert subscription == 7
                    stamps.append(log_time_ns)
            rate_hz = (len(stamps) - 1) / ((stamps[-1] - stamps[0]) * 1e-9)
            # Every tick's scene (a 4-drone swarm is not decimated): a 3 s window on a loaded shared
            # machine measured 46 Hz once, so the lower bound only tells 80 Hz from a decimated 20 Hz.
            assert 0.5 * TICK_HZ < rate_hz < 1.3 * TICK_HZ, f"/scene at {rate_hz:.1f} Hz"
            ws.send(json.dumps({"op": "unsubscribe", "subscriptionIds": [7]}))
            reply = call_service(ws, by_name["/land_all"]["id"], call_id=1)
            assert reply["ok"] and "landing" in reply["message"]
        process.wait(timeout=90)
    finally:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)  # land, as the user would
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
    run_dir = only_run_dir(tmp_path / "runs")
    events = [json.loads(line) for line in (run_dir / "events.jsonl").read_text().splitlines()]
    commands = [e for e in events if e["kind"] == "command"]
    assert [(e["command"], e["origin"]) for e in commands] == [("land_all", "foxglove")]
    phases = [e["name"] for e in events if e["kind"] == "phase"]
    assert phases[-2:] == ["landing", "done"]
    landing_s = next(e["t_s"] for e in events if e["kind"] == "phase" and e["name"] == "landing")
    assert landing_s - commands[0]["t_s"] < 1.0, "the land command did not start the landing at once"
    truth = read_truth(run_dir / "world_truth.csv")
    for drone in DRONES:
        z = truth[f"{drone}_z_m"]
        assert np.nanmax(z) > 0.5 and z[-1] < 0.05, f"{drone} did not fly and land ({z[-1]:.2f} m at the end)"


def test_the_emergency_stop_service_cuts_the_motors(tmp_path):
    from tests.runtime.runtime_testkit import QUICK_FLIGHT, demo
    from swarmtouch.runtime.outcome import ExitCode
    from swarmtouch.runtime.runner import Phase

    replies = []

    def stop_from_foxglove(runtime, world, phase):
        if phase != Phase.GUIDANCE:
            return

        def client():
            time.sleep(1.0)
            with connect(f"ws://127.0.0.1:{runtime.foxglove.server.port}", subprotocols=[SUBPROTOCOL],
                         open_timeout=30, max_size=None) as ws:
                replies.append(call_service(ws, services_of(ws)["/emergency_stop"]["id"], call_id=3))

        threading.Thread(target=client, daemon=True).start()

    run = demo(tmp_path, guidance_s=20.0, actions=stop_from_foxglove, foxglove=("127.0.0.1", 0), flight=QUICK_FLIGHT)
    assert replies and replies[0]["ok"] and "motors cut" in replies[0]["message"]
    assert run.result.exit_code == ExitCode.EMERGENCY_STOP
    commands = run.run.events_of("command")
    assert [(e["command"], e["origin"]) for e in commands] == [("emergency_stop", "foxglove")]
    assert any("motors cut by Foxglove" in f for f in run.summary()["faults"])
    assert run.summary()["guidance_s"] < 10.0
    for drone in DRONES:  # cut in the air: the world saw each fall, none flew on
        z = run.truth_z(drone)
        assert z[-1] < 0.05, f"{drone} still at {z[-1]:.2f} m"
