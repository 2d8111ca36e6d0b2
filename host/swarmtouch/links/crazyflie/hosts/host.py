"""The link-host shell: a Zenoh session and an in-process swarm link for its drones.

``swarmtouch link-host --connect tcp/RUNTIME-IP:7447 --name radio1`` runs one on another machine;
the runtime starts ``hosts = N`` of them on its own. Stream messages are applied on Zenoh's
callback thread (they only post to the per-drone senders: microseconds); slow calls (connect,
preflight, close) run on a thread of their own so extpos keeps flowing during preflight.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import queue
import threading
import time
from typing import Any, Callable

import numpy as np

from swarmtouch.links.crazyflie.config import PreflightError, SwarmConnectError, SwarmLinkConfig
from swarmtouch.links.crazyflie.hosts import wire
from swarmtouch.links.crazyflie.hosts.core import LinkHostCore
from swarmtouch.links.crazyflie.setup import DroneSetup
from swarmtouch.links.crazyflie.swarm_link import CrazyflieSwarmLink, LinkLostEvent

logger = logging.getLogger(__name__)

#: Settings that are the runtime's business, not the in-process link's.
_RUNTIME_ONLY = ("hosts", "host", "listen", "lost_runtime_timeout_s", "lost_host_timeout_s", "host_start_timeout_s")
_SLOW = ("connect", "preflight", "close")
#: No setpoints from the runtime for this long: re-send its last ones (4 ticks at 80 Hz) [s].
HOLD_AFTER_S = 0.05


def link_config_fields(config: SwarmLinkConfig) -> dict[str, Any]:
    """The settings a link host's in-process link takes (JSON-ready)."""
    return {f.name: getattr(config, f.name) for f in dataclasses.fields(config) if f.name not in _RUNTIME_ONLY}


class LinkHost:
    """One link host.

    Parameters
    ----------
    name
        Its name (the runtime's config assigns drones to it).
    connect
        Zenoh endpoints of the runtime, e.g. ``["tcp/192.168.1.10:7447"]``.
    once
        Exit after the first runtime closes the link or is lost (hosts the runtime starts);
        otherwise wait for the next runtime.
    clock
        Monotonic seconds (tests may step it).
    """

    def __init__(self, name: str, connect: list[str], *, once: bool = False,
                 clock: Callable[[], float] = time.monotonic,
                 link_factory: Callable[..., CrazyflieSwarmLink] = CrazyflieSwarmLink) -> None:
        self.name = name
        self.connect_endpoints = list(connect)
        self.once = once
        self._clock = clock
        self._link_factory = link_factory
        self.core = LinkHostCore()
        self.link: CrazyflieSwarmLink | None = None
        self._epoch: str | None = None
        self._global: list[int] = []  # local row -> drone index in the runtime's swarm
        self._local: dict[int, int] = {}
        self._acked = 0
        self._lock = threading.RLock()
        self._calls: queue.Queue = queue.Queue()
        self._stop = threading.Event()
        self.finished = threading.Event()
        self._session = self._pub = self._sub = None
        self._threads: list[threading.Thread] = []
        self.lost_runtime_events = 0
        self._last_setpoints: tuple[dict[str, Any], float] | None = None  # held while the runtime pauses
        self.held_setpoints = 0
        self._parent_pid = os.getppid()  # with once: exit when the runtime that started this host dies

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> "LinkHost":
        """Open the Zenoh session and start the loop and call threads."""
        import zenoh

        self._session = zenoh.open(wire.session_config(connect=self.connect_endpoints))
        self._pub = self._session.declare_publisher(wire.up_key(self.name))
        self._sub = self._session.declare_subscriber(wire.down_key(self.name), self._on_sample)
        for target, label in ((self._loop, "loop"), (self._serve_calls, "calls")):
            t = threading.Thread(target=target, name=f"link-host-{self.name}-{label}", daemon=True)
            t.start()
            self._threads.append(t)
        return self

    def stop(self) -> None:
        """Land and close this host's drones, then leave Zenoh."""
        self._stop.set()
        self._calls.put(None)
        for t in self._threads:
            t.join(timeout=15.0)
        with self._lock:
            link, self.link = self.link, None
        if link is not None:
            link.close()
        self._leave()
        self.finished.set()

    def abandon(self) -> None:
        """Fall silent without landing or closing anything, as a crashed host would (tests)."""
        self._stop.set()
        self._calls.put(None)
        self._leave()

    def _leave(self) -> None:
        session, self._session = self._session, None
        if session is not None:
            try:
                session.close()
            except Exception:  # noqa: BLE001 - leaving must not fail the caller
                logger.debug("closing the Zenoh session failed", exc_info=True)

    def _publish(self, message: dict[str, Any]) -> None:
        pub = self._pub
        if pub is not None and not self._stop.is_set():
            try:
                pub.put(wire.encode(message))
            except Exception:  # noqa: BLE001 - a closed session at shutdown
                logger.debug("publish failed", exc_info=True)

    # ------------------------------------------------------------------ the loop
    def _loop(self) -> None:
        # 50 Hz: the timers need 20 ms resolution against a 500 ms timeout, no more.
        while not self._stop.wait(0.02):
            with self._lock:
                actions = self.core.tick(self._clock())
                link = self.link
                assigned = self.core.assigned
            if self.once and not assigned and os.getppid() != self._parent_pid:
                logger.error("link host %s: the runtime that started it is gone; exiting", self.name)
                self._stop.set()
                self.finished.set()
                return
            if actions.hello:
                self._publish({"op": "hello", "name": self.name, "pid": os.getpid()})
            if actions.land_all:
                self.lost_runtime_events += 1
                reason = (f"link host {self.name}: nothing from the runtime for {actions.silent_s:.2f} s "
                          f"(lost_runtime_timeout_s {self.core.lost_runtime_timeout_s:.2f})")
                logger.error("%s: landing its drones", reason)
                if link is not None:
                    link.land_all(wait=False, reason=reason)
                # (Still connecting: the close below waits behind the connect, then closes what it opened.)
                self._publish({"op": "runtime_lost", "epoch": self._epoch, "reason": reason})
                # Once they are down, close their links and wait for a runtime (or exit, with --once):
                # a host kept for a runtime that died would refuse the next one.
                self._calls.put({"op": "call", "method": "close", "id": None, "args": {}})
            if actions.state and link is not None:
                self._publish(self._state(link))
            if link is not None and not self.core.runtime_lost:
                self._hold_last_setpoints(link)

    def _hold_last_setpoints(self, link: CrazyflieSwarmLink) -> None:
        """Re-send the last setpoints while the runtime's stream pauses (a late tick, a short stall),
        so the firmware's 0.5 s setpoint watchdog never levels a drone before this host decides
        to land it; stale extpos is never re-sent (the estimator would trust an old position)."""
        with self._lock:
            last = self._last_setpoints
            now = self._clock()
            if last is None or now - last[1] < HOLD_AFTER_S:
                return
            self._last_setpoints = (last[0], now)
        self.held_setpoints += 1
        self._stream(link, last[0])

    def _state(self, link: CrazyflieSwarmLink) -> dict[str, Any]:
        drones = {}
        for d in link.drones:
            g = self._global[d.index]
            # vars(), not dataclasses.asdict: their fields are flat, and asdict's deep copy made this
            # 20 Hz message cost 0.33 ms a host at 12 drones (bench/bench_runtime.py's hosts).
            counters = {**vars(d.counters()), "index": g, "uri": d.uri}
            drones[str(g)] = {"phase": d.phase, "streaming": d.streaming, "telemetry": vars(d.telemetry()),
                              "counters": counters}
        return {"op": "state", "epoch": self._epoch, "acked": self._acked, "drones": drones,
                "runtime_lost": self.core.runtime_lost}

    # ------------------------------------------------------------------ messages
    def _on_sample(self, sample: Any) -> None:
        try:
            message = wire.decode(sample.payload.to_bytes())
        except ValueError as exc:
            logger.warning("link host %s: ignored a message: %s", self.name, exc)
            return
        try:
            self._handle(message)
        except Exception:  # noqa: BLE001 - a bad message must not kill Zenoh's callback thread
            logger.exception("link host %s: handling %s failed", self.name, message.get("op"))

    def _handle(self, m: dict[str, Any]) -> None:
        op = m["op"]
        with self._lock:
            if op == "call" and m.get("method") == "connect":
                if self._epoch is not None and m["epoch"] != self._epoch:
                    self._reply(m, ok=False, error=f"link host {self.name} already flies for another runtime")
                    return
                self._epoch = m["epoch"]
                self.core.assign(self._clock(), lost_runtime_timeout_s=float(m["args"]["lost_runtime_timeout_s"]))
            elif m.get("epoch") != self._epoch or self._epoch is None:
                return  # another runtime's, or from before this host was assigned
            self.core.heard(self._clock())
            self._acked = max(self._acked, int(m.get("seq", 0)))
            link = self.link
        if op == "stream":
            if link is not None:
                self._stream(link, m)
            setpoints = m if m["kind"] == "setpoints" else m.get("setpoints") if m["kind"] == "tick" else None
            if setpoints is not None:
                with self._lock:
                    self._last_setpoints = ({"kind": "setpoints", **setpoints}, self._clock())
        elif op == "call":
            with self._lock:
                self._last_setpoints = None  # a command takes over from the stream
                if m["method"] == "close":
                    self.core.release()  # the runtime is done with us: its silence from now on is no loss
            if m["method"] in _SLOW:
                self._calls.put(m)
            else:
                self._call(m)

    def _rows(self, indices: list[int]) -> list[int]:
        return [self._local[i] for i in indices]

    def _stream(self, link: CrazyflieSwarmLink, m: dict[str, Any]) -> None:
        kind = m["kind"]
        if kind == "tick":  # both of a tick's streams, the senders woken once
            sp, ex = m.get("setpoints"), m.get("extpos")
            link.send_tick(None if sp is None else self._setpoint_args(sp), None if ex is None else self._extpos_args(ex))
        elif kind == "setpoints":
            link.send_setpoints(**self._setpoint_args(m))
        else:
            link.send_extpos(**self._extpos_args(m))

    def _setpoint_args(self, m: dict[str, Any]) -> dict[str, Any]:
        vel, acc = m.get("vel"), m.get("acc")
        return {"positions_m": np.asarray(m["pos"], dtype=float), "yaw_deg": np.asarray(m["yaw"], dtype=float),
                "indices": self._rows(m["indices"]),
                "velocities_mps": None if vel is None else np.asarray(vel, dtype=float),
                "accelerations_mps2": None if acc is None else np.asarray(acc, dtype=float)}

    def _extpos_args(self, m: dict[str, Any]) -> dict[str, Any]:
        quat = m.get("quat")
        return {"positions_m": np.asarray(m["pos"], dtype=float), "indices": self._rows(m["indices"]),
                "quaternions_xyzw": None if quat is None else np.asarray(quat, dtype=float)}

    def _serve_calls(self) -> None:
        while True:
            m = self._calls.get()
            if m is None:
                return
            try:
                self._call(m)
            except Exception:  # noqa: BLE001 - keep serving
                logger.exception("link host %s: %s failed", self.name, m.get("method"))

    def _call(self, m: dict[str, Any]) -> None:
        method, args = m["method"], m.get("args", {})
        link = self.link
        try:
            if method == "connect":
                self._reply(m, ok=True, result=self._connect(args))
                return
            if method == "close":
                self._close()
                self._reply(m, ok=True)
                if self.once:
                    self._stop.set()
                    self.finished.set()
                return
            if link is None:
                self._reply(m, ok=False, error=f"link host {self.name} has no drones connected")
                return
            result = None
            rows = self._rows(args["indices"]) if args.get("indices") is not None else None
            if method == "preflight":
                try:
                    link.preflight(reset_estimator=args["reset_estimator"], indices=rows)
                except PreflightError as exc:
                    result = {str(self._global[i]): why for i, why in exc.failures.items()}
            elif method == "takeoff":
                link.takeoff(args["height_m"], args["duration_s"], indices=rows, wait=False)
            elif method == "go_to":
                link.go_to(np.asarray(args["positions_m"], dtype=float), args["duration_s"], yaw_rad=args["yaw_rad"],
                           relative=args["relative"], linear=args["linear"], indices=rows, wait=False)
            elif method == "land":
                for row, duration in zip(rows, args["durations_s"]):
                    link.land(duration, args["height_m"], indices=[row], wait=False)
            elif method == "stop_streaming":
                link.stop_streaming(rows)
            elif method == "emergency_stop":
                link.emergency_stop(rows)
            else:
                raise ValueError(f"unknown method {method!r}")
            self._reply(m, ok=True, result=result)
        except Exception as exc:  # noqa: BLE001 - the runtime hears why
            self._reply(m, ok=False, error=f"{type(exc).__name__}: {exc}")

    def _connect(self, args: dict[str, Any]) -> dict[str, Any]:
        config = SwarmLinkConfig(**{**args["config"], "on_missing": "continue", "on_link_lost": "continue"})
        uris, indices = args["uris"], args["indices"]
        setups = [None if d is None else DroneSetup(d["arming_required"], tuple(map(tuple, d["firmware_params"])))
                  for d in args.get("setups") or [None] * len(uris)]
        with self._lock:
            self._global = list(indices)
            self._local = {g: k for k, g in enumerate(indices)}
        link = self._link_factory(uris, config, on_link_lost=self._on_lost,
                                  **({"setups": setups} if any(setups) else {}))
        try:
            report = link.connect()
        except SwarmConnectError as exc:
            report, link = exc.report, None
        from swarmtouch import provenance

        results = []
        for r in report.results:
            results.append({**dataclasses.asdict(r), "index": self._global[r.index]})
        firmware = provenance.swarm_firmware(link) if link is not None else []
        with self._lock:
            self.link = link
        return {"results": results, "firmware": firmware}

    def _on_lost(self, event: LinkLostEvent) -> None:
        self._publish({"op": "lost", "epoch": self._epoch, "index": self._global[event.index], "uri": event.uri,
                       "reason": event.reason, "silent_s": event.silent_s})

    def _close(self) -> None:
        with self._lock:
            link, self.link = self.link, None
        if link is not None:
            link.close()
        with self._lock:
            self._epoch = None
            self.core.release()

    def _reply(self, m: dict[str, Any], *, ok: bool, result: Any = None, error: str | None = None) -> None:
        if m.get("id") is not None:
            self._publish({"op": "reply", "epoch": m.get("epoch"), "id": m["id"], "ok": ok, "result": result,
                           "error": error})
