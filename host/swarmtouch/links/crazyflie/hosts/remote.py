""":class:`HostedSwarmLink`: ``CrazyflieSwarmLink``'s API, with the drones' links in link hosts.

The runtime keeps calling the same methods; each call becomes one Zenoh message per link host
that owns some of the drones named (per tick: one for the setpoints, one for the external
positions, each with all that host's rows). Phases, telemetry and counters come back in the
hosts' state messages (20 Hz). A host that falls silent for ``lost_host_timeout_s`` loses its
drones exactly as silent drones are lost in process: a :class:`LinkLostEvent` per drone, and
``on_link_lost`` applies. A host that stops hearing the runtime lands its own drones.
"""

from __future__ import annotations

import atexit
import dataclasses
import itertools
import logging
import threading
import time
import uuid
from typing import Any, Callable, Sequence

import numpy as np

from swarmtouch.links.crazyflie.config import (PreflightError, SwarmConnectError, SwarmLinkConfig,
                                               SwarmLinkError, host_assignment)
from swarmtouch.links.crazyflie.connect import PHASE_NO_REPLY, ConnectReport, DroneConnectResult
from swarmtouch.links.crazyflie.drone import (AIRBORNE, CLOSED, EMERGENCY, GROUNDED, LANDED, LANDING, LOST)
from swarmtouch.links.crazyflie.hosts import wire
from swarmtouch.links.crazyflie.hosts.host import link_config_fields
from swarmtouch.links.crazyflie.hosts.peers import RemoteDrone, _Host, _spawn_host, _stop_process, _why_not_joined
from swarmtouch.links.crazyflie.link_rules import (LinkLostEvent, SwarmLinkRules, _check_positive, _rows,
                                                   note_high_level_goal)
from swarmtouch.links.crazyflie.swarm_link import CrazyflieSwarmLink, _register_exit_landing

logger = logging.getLogger(__name__)


def open_swarm_link(uris: Sequence[str], config: SwarmLinkConfig | None = None, *,
                    on_link_lost: Callable[[LinkLostEvent], None] | None = None, setups: Sequence | None = None):
    """The swarm link ``config`` asks for: in process, or over link hosts (``hosts`` / ``host``);
    ``setups`` (one :class:`~swarmtouch.links.crazyflie.setup.DroneSetup` or None per drone) go
    to the preflight wherever the drone's link runs."""
    config = config or SwarmLinkConfig()
    cls = HostedSwarmLink if config.uses_hosts else CrazyflieSwarmLink
    return cls(uris, config, on_link_lost=on_link_lost, setups=setups)


class HostedSwarmLink(SwarmLinkRules):
    """:class:`~swarmtouch.links.crazyflie.CrazyflieSwarmLink`'s API over link hosts.

    Parameters
    ----------
    uris, config, on_link_lost
        As for ``CrazyflieSwarmLink``; ``config.hosts`` or ``config.host`` says which host owns
        which drone. Hosts not marked ``remote`` are started here as ``swarmtouch link-host``
        processes; remote ones must join at ``config.listen`` within ``host_start_timeout_s``.
    """

    def __init__(self, uris: Sequence[str], config: SwarmLinkConfig | None = None, *,
                 on_link_lost: Callable[[LinkLostEvent], None] | None = None, setups: Sequence | None = None) -> None:
        self.uris: tuple[str, ...] = self._checked_uris(uris)
        self.config = config or SwarmLinkConfig(hosts=1)
        # Each drone's arming and firmware params travel to its host as plain JSON.
        self._setups = [None if s is None else dataclasses.asdict(s)
                        for s in (setups if setups is not None else (None,) * len(self.uris))]
        self._on_link_lost = on_link_lost
        self._hosts = [_Host(name, remote, ix) for name, remote, ix in host_assignment(self.config, (), self.uris)]
        self._by_name = {h.name: h for h in self._hosts}
        self._drones = [RemoteDrone(i, u, "") for i, u in enumerate(self.uris)]
        for h in self._hosts:
            for i in h.indices:
                self._drones[i].host = h.name
        self._connected: list[bool] = [False] * len(self.uris)
        self._epoch = uuid.uuid4().hex
        self._session: Any = None
        self._replies: dict[int, dict] = {}
        self._reply_cond = threading.Condition()
        self._call_ids = itertools.count(1)
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._watchdog: threading.Thread | None = None
        self.report: ConnectReport | None = None
        self.lost_events: list[LinkLostEvent] = []
        self.firmware: list[dict[str, Any]] = []
        self._atexit = None

    # ------------------------------------------------------------------ connection
    def connect(self) -> ConnectReport:
        """Start/await the link hosts, have each connect its drones; see ``CrazyflieSwarmLink.connect``."""
        if self.report is not None:
            raise SwarmLinkError("connect() was already called; make a new link to reconnect")
        import zenoh

        start = time.monotonic()
        remote = any(h.remote for h in self._hosts)
        listen = self.config.listen if remote else wire.free_loopback_endpoint()
        try:
            self._session = zenoh.open(wire.session_config(listen=[listen]))
        except Exception as exc:
            raise SwarmLinkError(f"swarm_link.listen: cannot listen on {listen!r} ({exc}); pick a free "
                                 "endpoint like \"tcp/0.0.0.0:7448\"") from None
        self._sub = self._session.declare_subscriber(wire.up_key("*"), self._on_sample)
        for h in self._hosts:
            h.pub = self._session.declare_publisher(wire.down_key(h.name))
        local_endpoint = listen.replace("0.0.0.0", "127.0.0.1")
        for h in self._hosts:
            if not h.remote:
                h.process = _spawn_host(h.name, local_endpoint)
        self._atexit = _register_exit_landing(self)  # close() lands what flies
        deadline = start + self.config.host_start_timeout_s
        for h in self._hosts:
            while not h.joined.wait(min(max(deadline - time.monotonic(), 0.0), 0.1)) and time.monotonic() < deadline:
                if h.process is not None and h.process.poll() is not None:
                    break  # it died starting (its stderr says why): no point waiting
        fields = link_config_fields(self.config)
        # Heartbeats from now on: a host that connects its drones for seconds must keep hearing us.
        self._stop.clear()
        self._watchdog = threading.Thread(target=self._watch, name="hosted-link-watchdog", daemon=True)
        self._watchdog.start()
        calls = {}
        for h in self._hosts:
            if h.joined.is_set():
                calls[h.name] = self._send_call(h, "connect", {
                    "uris": [self.uris[i] for i in h.indices], "indices": h.indices, "config": fields,
                    "setups": [self._setups[i] for i in h.indices],
                    "lost_runtime_timeout_s": self.config.lost_runtime_timeout_s})
        results: dict[int, DroneConnectResult] = {}
        for h in self._hosts:
            reply = self._await(calls[h.name], self.config.connect_timeout_s + 10.0) if h.name in calls else None
            if reply is not None and reply["ok"]:
                h.last_heard_s = time.monotonic()
                h.connected = True
                self.firmware += reply["result"]["firmware"]
                for r in reply["result"]["results"]:
                    results[r["index"]] = DroneConnectResult(**r)
            else:
                why = (_why_not_joined(h, self.config) if h.name not in calls else
                       f"link host '{h.name}' did not connect its drones: "
                       f"{reply['error'] if reply else 'no answer'}")
                for i in h.indices:
                    results[i] = DroneConnectResult(i, self.uris[i], PHASE_NO_REPLY, why, time.monotonic() - start)
        report = self.report = ConnectReport(tuple(results[i] for i in range(len(self.uris))),
                                             time.monotonic() - start)
        for r in report.results:
            self._connected[r.index] = r.ok
        abort = self.config.on_missing == "abort"
        if (report.missing and abort) or not report.connected:
            self.close()
            tail = ("All links closed (on_missing='abort'); fix or remove the missing drones, or use "
                    "on_missing='continue'." if report.connected else "No drone connected.")
            raise SwarmConnectError(report.summary() + "\n" + tail, report)
        logger.info(report.summary())
        return report

    @property
    def drones(self) -> list[RemoteDrone]:
        """The connected drones (lost ones included), in URI order."""
        return [d for i, d in enumerate(self._drones) if self._connected[i]]

    def drone(self, index: int) -> RemoteDrone:
        """The connected drone with URI index ``index``."""
        if not (0 <= index < len(self._drones) and self._connected[index]):
            raise SwarmLinkError(f"drone {index} is not connected")
        return self._drones[index]

    # ------------------------------------------------------------------ messages
    def _on_sample(self, sample: Any) -> None:
        try:
            m = wire.decode(sample.payload.to_bytes())
            name = str(sample.key_expr).split("/")[-2]
        except (ValueError, IndexError):
            return
        h = self._by_name.get(name)
        if h is None:
            return
        op = m["op"]
        if op == "hello":
            h.joined.set()
            return
        if m.get("epoch") != self._epoch:
            return
        now = time.monotonic()
        h.last_heard_s = now
        if op == "state":
            with self._lock:
                for key, state in m["drones"].items():
                    self._drones[int(key)].update(state, int(m["acked"]), now)
        elif op == "reply":
            with self._reply_cond:
                self._replies[m["id"]] = m
                self._reply_cond.notify_all()
        elif op == "lost":
            self._declare_lost(self._drones[m["index"]], m["reason"], float(m["silent_s"]))
        elif op == "runtime_lost":
            h.released = True
            logger.error("%s", m["reason"])

    def _send(self, h: _Host, message: dict[str, Any]) -> int:
        seq = next(h.seq)
        if h.pub is not None and not h.lost:
            h.pub.put(wire.encode({**message, "epoch": self._epoch, "seq": seq}))
            h.last_sent_s = time.monotonic()
        return seq

    def _send_call(self, h: _Host, method: str, args: dict[str, Any]) -> int:
        call_id = next(self._call_ids)
        self._send(h, {"op": "call", "method": method, "id": call_id, "args": args})
        return call_id

    def _await(self, call_id: int, timeout_s: float) -> dict | None:
        with self._reply_cond:
            self._reply_cond.wait_for(lambda: call_id in self._replies, timeout_s)
            return self._replies.pop(call_id, None)

    def _by_host(self, indices: Sequence[int]) -> list[tuple[_Host, list[int], list[int]]]:
        """(host, rows into the caller's arrays, drone indices) for each live host with some of ``indices``."""
        out = []
        for h in self._hosts:
            if not h.connected or h.lost:
                continue
            rows = [row for row, i in enumerate(indices) if self._drones[i].host == h.name]
            if rows:
                out.append((h, rows, [indices[r] for r in rows]))
        return out

    def _command(self, method: str, indices: Sequence[int], args: dict[str, Any],
                 phase: str | None = None) -> dict[str, int]:
        seqs = {}
        for h, _, ix in self._by_host(indices):
            call_id = next(self._call_ids)
            seq = self._send(h, {"op": "call", "method": method, "id": None if method != "preflight" else call_id,
                                 "args": {**args, "indices": ix}})
            seqs[h.name] = call_id
            if phase is not None:
                for i in ix:
                    self._drones[i].set_phase(phase, seq)
        return seqs

    # ------------------------------------------------------------------ preflight and moves
    def _active(self, indices: Sequence[int] | None) -> list[RemoteDrone]:
        return [self._drones[i] for i in self._selected(indices)
                if self._connected[i] and self._drones[i].active and self._drones[i].phase != EMERGENCY]

    def preflight(self, *, reset_estimator: bool = True, indices: Sequence[int] | None = None) -> None:
        """Check every drone before takeoff, each host in parallel; see ``CrazyflieSwarmLink.preflight``."""
        targets = [d.index for d in self._active(indices)]
        if not targets:
            raise PreflightError("no connected drone to check", {})
        calls = self._command("preflight", targets, {"reset_estimator": reset_estimator})
        failures: dict[int, str] = {}
        timeout = self.config.estimator_settle_timeout_s + 4 * self.config.param_timeout_s + 10.0
        for name, call_id in calls.items():
            reply = self._await(call_id, timeout)
            if reply is None:
                failures.update({i: f"link host '{name}' did not answer within {timeout:.0f} s"
                                 for i in self._by_name[name].indices if i in targets})
            elif not reply["ok"]:
                failures.update({i: reply["error"] for i in self._by_name[name].indices if i in targets})
            elif reply["result"]:
                failures.update({int(k): v for k, v in reply["result"].items()})
        if failures:
            lines = [f"  drone {i} ({self.uris[i]}): {why}" for i, why in sorted(failures.items())]
            raise PreflightError("preflight failed; do not take off:\n" + "\n".join(lines), failures)

    def takeoff(self, height_m: float = 0.5, duration_s: float = 2.0, *,
                indices: Sequence[int] | None = None, wait: bool = True) -> None:
        """Take off vertically; see ``CrazyflieSwarmLink.takeoff``."""
        _check_positive(duration_s=duration_s, height_m=height_m)
        ix = [d.index for d in self._active(indices) if d.phase in (GROUNDED, LANDED, AIRBORNE)]
        self._command("takeoff", ix, {"height_m": height_m, "duration_s": duration_s}, phase=AIRBORNE)
        for i in ix:
            self._drones[i].streaming = False
            note_high_level_goal(self._drones[i], height_m, duration_s)
        if wait:
            self._stop.wait(duration_s)

    def go_to(self, positions_m: np.ndarray, duration_s: float, *, yaw_rad: float = 0.0,
              relative: bool = False, linear: bool = False,
              indices: Sequence[int] | None = None, wait: bool = True) -> None:
        """Fly each drone to its row with the high-level commander; see ``CrazyflieSwarmLink.go_to``."""
        _check_positive(duration_s=duration_s)
        sel = self._selected(indices)
        pos = _rows(positions_m, len(sel), "positions_m")
        for h, rows, ix in self._by_host(sel):
            self._send(h, {"op": "call", "method": "go_to", "id": None, "args": {
                "indices": ix, "positions_m": pos[rows].tolist(), "duration_s": duration_s, "yaw_rad": yaw_rad,
                "relative": relative, "linear": linear}})
            for row, i in zip(rows, ix):
                if not relative:
                    note_high_level_goal(self._drones[i], float(pos[row][2]), duration_s)
        if wait:
            self._stop.wait(duration_s)

    def land(self, duration_s: float | None = None, height_m: float = 0.0, *,
             indices: Sequence[int] | None = None, wait: bool = True) -> float:
        """Land drones, then stop their motors; returns the longest duration. See ``CrazyflieSwarmLink.land``."""
        drones = [d for d in self._active(indices)
                  if d.phase == AIRBORNE or (d.phase == GROUNDED and d.streaming)]
        if not drones:
            return 0.0
        durations = {d.index: duration_s if duration_s is not None else
                     CrazyflieSwarmLink._landing_duration(self, d, height_m) for d in drones}
        for h, _, ix in self._by_host([d.index for d in drones]):
            seq = self._send(h, {"op": "call", "method": "land", "id": None, "args": {
                "indices": ix, "durations_s": [durations[i] for i in ix], "height_m": height_m}})
            for i in ix:
                self._drones[i].set_phase(LANDING, seq)
        longest = max(durations.values())
        if wait:
            self._stop.wait(longest + 0.3)
        return longest

    # ------------------------------------------------------------------ streaming
    def send_setpoints(self, positions_m: np.ndarray, *, yaw_deg: np.ndarray | float | None = None,
                       velocities_mps: np.ndarray | None = None,
                       accelerations_mps2: np.ndarray | None = None,
                       indices: Sequence[int] | None = None) -> int:
        """One message per host with its drones' setpoints; see ``CrazyflieSwarmLink.send_setpoints``."""
        parts = self._setpoint_parts(positions_m, yaw_deg, velocities_mps, accelerations_mps2, indices)
        for h, part in parts.items():
            self._sent_setpoints(part, self._send(h, {"op": "stream", "kind": "setpoints", **part}))
        return sum(len(p["indices"]) for p in parts.values())

    def send_extpos(self, positions_m: np.ndarray, *, quaternions_xyzw: np.ndarray | None = None,
                    indices: Sequence[int] | None = None) -> int:
        """One message per host with its drones' measured poses; see ``CrazyflieSwarmLink.send_extpos``."""
        parts = self._extpos_parts(positions_m, quaternions_xyzw, indices)
        for h, part in parts.items():
            self._send(h, {"op": "stream", "kind": "extpos", **part})
        return sum(len(p["indices"]) for p in parts.values())

    def send_tick(self, setpoints: dict | None = None, extpos: dict | None = None) -> tuple[int, int]:
        """Setpoints and extpos of one tick in one message per host (Zenoh costs about 0.1 ms of CPU a
        message over both ends at load, more than its contents: bench/bench_runtime.py)."""
        sp = self._setpoint_parts(**setpoints) if setpoints is not None else {}
        ex = self._extpos_parts(**extpos) if extpos is not None else {}
        for h in [h for h in self._hosts if h in sp or h in ex]:
            seq = self._send(h, {"op": "stream", "kind": "tick", "setpoints": sp.get(h), "extpos": ex.get(h)})
            if h in sp:
                self._sent_setpoints(sp[h], seq)
        return sum(len(p["indices"]) for p in sp.values()), sum(len(p["indices"]) for p in ex.values())

    def _setpoint_parts(self, positions_m: np.ndarray, yaw_deg: np.ndarray | float | None = None,
                        velocities_mps: np.ndarray | None = None, accelerations_mps2: np.ndarray | None = None,
                        indices: Sequence[int] | None = None) -> dict[_Host, dict[str, Any]]:
        """Each host's part of a setpoint message (its drones that take setpoints now)."""
        sel, pos, yaw, vel, acc = self._setpoint_rows(positions_m, yaw_deg, velocities_mps, accelerations_mps2, indices)
        parts = {}
        for h, rows, ix in self._by_host([i for i in sel]):
            keep = [(r, i) for r, i in zip(rows, ix) if self._drones[i].active and self._drones[i].accepts_setpoints]
            if not keep:
                continue
            rows, ix = [r for r, _ in keep], [i for _, i in keep]
            part = {"indices": ix, "pos": pos[rows].tolist(), "yaw": yaw[rows].tolist()}
            if vel is not None:
                part["vel"] = vel[rows].tolist()
                part["acc"] = None if acc is None else acc[rows].tolist()
            parts[h] = part
        return parts

    def _sent_setpoints(self, part: dict[str, Any], seq: int) -> None:
        for i in part["indices"]:
            d = self._drones[i]
            d.streaming = True
            if d.phase != AIRBORNE:
                d.set_phase(AIRBORNE, seq)

    def _extpos_parts(self, positions_m: np.ndarray, quaternions_xyzw: np.ndarray | None = None,
                      indices: Sequence[int] | None = None) -> dict[_Host, dict[str, Any]]:
        """Each host's part of an extpos message (its active drones)."""
        sel, pos, quat = self._extpos_rows(positions_m, quaternions_xyzw, indices)
        parts = {}
        for h, rows, ix in self._by_host(sel):
            keep = [(r, i) for r, i in zip(rows, ix) if self._drones[i].active]
            if not keep:
                continue
            rows, ix = [r for r, _ in keep], [i for _, i in keep]
            parts[h] = {"indices": ix, "pos": pos[rows].tolist()}
            if quat is not None:
                parts[h]["quat"] = quat[rows].tolist()
        return parts

    def stop_streaming(self, indices: Sequence[int] | None = None) -> None:
        """Hand streamed drones back to the high-level commander."""
        self._command("stop_streaming", [d.index for d in self._active(indices)], {})

    def emergency_stop(self, indices: Sequence[int] | None = None) -> None:
        """Cut the motors now (they fall)."""
        ix = [i for i in self._selected(indices) if self._connected[i] and self._drones[i].phase != CLOSED]
        self._command("emergency_stop", ix, {}, phase=EMERGENCY)

    # ------------------------------------------------------------------ health
    def _watch(self) -> None:
        while not self._stop.wait(self.config.watchdog_period_s):
            now = time.monotonic()
            for h in self._hosts:
                if not h.joined.is_set() or h.lost:
                    continue
                if now - h.last_sent_s >= wire.RUNTIME_HEARTBEAT_S:
                    self._send(h, {"op": "ping"})
                if not h.connected:
                    continue  # still connecting its drones: it answers the connect call
                silent = now - h.last_heard_s
                if silent > self.config.lost_host_timeout_s:
                    h.lost = True
                    for i in h.indices:
                        self._declare_lost(self._drones[i], f"link host '{h.name}' silent for {silent:.2f} s "
                                           f"(lost_host_timeout_s {self.config.lost_host_timeout_s:.2f})", silent)

    def _declare_lost(self, d: RemoteDrone, reason: str, silent_s: float) -> None:
        with self._lock:
            if d.phase in (LOST, CLOSED) or not self._connected[d.index]:
                return
            d.phase = LOST
        event = LinkLostEvent(d.index, d.uri, reason, silent_s)
        self.lost_events.append(event)
        logger.error("drone %d (%s) lost: %s", d.index, d.uri, reason)
        threading.Thread(target=self._react_to_loss, args=(event,), name="hosted-link-lost", daemon=True).start()

    def flush(self, timeout_s: float = 1.0) -> bool:
        """Messages leave at once (Zenoh queues them); True."""
        return True

    # ------------------------------------------------------------------ closing
    def close(self) -> None:
        """Have every host land and close its drones, then stop the hosts this link started (idempotent)."""
        if self._session is None:
            return
        self._stop.set()
        if self._watchdog is not None:
            self._watchdog.join(timeout=1.0)
        now = time.monotonic()
        # Hosts that fell silent or let their drones go (they lost us) would never answer.
        calls = {h.name: self._send_call(h, "close", {}) for h in self._hosts if h.joined.is_set() and not h.lost
                 and not h.released and now - h.last_heard_s <= self.config.lost_host_timeout_s}
        for name, call_id in calls.items():
            # A host lands what still flies before it closes: its landing timers bound this.
            self._await(call_id, 15.0)
        for d in self._drones:
            d.phase = CLOSED
        for h in self._hosts:
            if h.process is not None:
                _stop_process(h.process)
        session, self._session = self._session, None
        try:
            session.close()
        except Exception:  # noqa: BLE001
            logger.debug("closing the Zenoh session failed", exc_info=True)
        if self._atexit is not None:
            atexit.unregister(self._atexit)
            self._atexit = None
