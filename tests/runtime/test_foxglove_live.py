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
import time

import numpy as np
from websockets.sync.client import connect

from runtime_testkit import DRONES, read_truth, only_run_dir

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


def test_a_foxglove_client_sees_the_flight_and_lands_it(tmp_path):
    out = tmp_path / "demo.out"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path), "PYTHONUNBUFFERED": "1"}
    with open(out, "w") as sink:
        process = subprocess.Popen([sys.executable, "-m", "swarmtouch", "demo", "--guidance", "60", "--runs",
                                    str(tmp_path / "runs"), "--foxglove", "0"], stdout=sink, stderr=subprocess.STDOUT,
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
            assert 0.7 * TICK_HZ < rate_hz < 1.3 * TICK_HZ, f"/scene at {rate_hz:.1f} Hz"
            ws.send(json.dumps({"op": "unsubscribe", "subscriptionIds": [7]}))
            encoding = b"json"
            ws.send(struct.pack("<BIII", 0x02, by_name["/land_all"]["id"], 1, len(encoding)) + encoding + b"{}")
            deadline = time.monotonic() + 30
            while True:
                frame = ws.recv(timeout=max(0.1, deadline - time.monotonic()))
                if isinstance(frame, bytes) and frame[0] == 0x03:
                    service_id, call_id, n = struct.unpack_from("<III", frame, 1)
                    reply = json.loads(frame[13 + n:])
                    break
                assert not (isinstance(frame, str) and json.loads(frame).get("op") == "serviceCallFailure"), frame
            assert (service_id, call_id) == (by_name["/land_all"]["id"], 1)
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
