"""One connected Crazyflie: its cflib object, sender thread, counters, telemetry and phase."""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass
from typing import Sequence

from cflib.crazyflie import Crazyflie
from cflib.crazyflie.commander import Commander
from cflib.crazyflie.localization import Localization
from cflib.crazyflie.log import LogConfig

from swarmtouch.links.crazyflie.sender import DroneSender

logger = logging.getLogger(__name__)

# What the link believes a drone is doing; decides which commands it still accepts.
# GROUNDED: connected, never flown (streaming may take it off); LANDED: brought down by the
# link, streaming refused until takeoff() - so a loop that keeps streaming after an automatic
# landing cannot lift the drone again.
GROUNDED = "grounded"
LANDED = "landed"
AIRBORNE = "airborne"
LANDING = "landing"
EMERGENCY = "emergency"
LOST = "lost"
CLOSED = "closed"

#: A drone is pinged at least this often, for cflib's latency figure [s] (cflib pings every 0.1 s:
#: with 50 drones its 500 pings and replies a second took 22 % of a core, bench/bench_swarm_link.py).
PING_PERIOD_S = 1.0
#: Sender kinds that are not commands (counted apart in :class:`DroneCounters`).
STREAM_KINDS = ("setpoint", "extpos", "ping")

_TELEMETRY_VARIABLES = (("stateEstimate.x", "float"), ("stateEstimate.y", "float"),
                        ("stateEstimate.z", "float"), ("pm.vbat", "float"),
                        ("supervisor.info", "uint16_t"), ("pm.state", "int8_t"))


@dataclass(frozen=True)
class Telemetry:
    """The latest telemetry sample of one drone (NaN until the first arrives)."""

    pos_m: tuple[float, float, float]
    vbat_v: float
    supervisor_bits: int | None
    age_s: float
    pm_state: int | None = None  # pm.state: 0 battery, 1 charging, 2 charged, 3 low power, 4 shut down


@dataclass(frozen=True)
class DroneCounters:
    """Traffic and health of one drone's link.

    Attributes
    ----------
    packets_sent, packets_received
        Every CRTP packet cflib sent to / received from this drone (pings and logs included).
    setpoints_sent, extpos_sent, commands_sent
        Packets of each kind that actually left the host.
    stream_superseded
        Setpoints/positions replaced by a newer one before they could be sent (a slow link).
    send_errors
        Send calls that raised.
    last_contact_age_s
        Seconds since anything arrived from the drone.
    link_quality
        The radio driver's link quality (0-100), None where the driver reports none (UDP).
    latency_ms
        cflib's 95th-percentile ping round trip.
    """

    index: int
    uri: str
    phase: str
    packets_sent: int
    packets_received: int
    setpoints_sent: int
    extpos_sent: int
    commands_sent: int
    stream_superseded: int
    send_errors: int
    last_contact_age_s: float
    link_quality: float | None
    latency_ms: float


class _StreamSink:
    """Where a drone's stream packets go: cflib's own encoders (``Commander``, ``Localization``)
    hand them here, and this puts them straight on the cflib link driver.

    It skips ``Crazyflie.send_packet``'s lock and its ``packet_sent`` callbacks (counted here
    instead): the driver's ``send_packet`` is thread-safe on its own (UDP: one ``socket.send``;
    radio: a queue), and stream packets expect no reply. Other traffic (params, logs, high-level
    commands) still goes through ``Crazyflie.send_packet``. Same bytes on the wire (tests). Only
    for the drivers whose ``send_packet`` is known thread-safe (UDP, Crazyradio); any other link
    (USB, TCP, cflinkcpp) keeps cflib's lock. Saves 1-2 us of about 10 per packet (bench).
    """

    DIRECT = ("udp", "radio")

    def __init__(self, drone: "DroneLink") -> None:
        self._drone = drone
        self._cf = drone.cf
        self._direct = drone.uri.split("://", 1)[0] in self.DIRECT

    def send_packet(self, pk: object) -> None:
        if not self._direct:
            self._cf.send_packet(pk)
            return
        link = self._cf.link
        if link is not None:  # closed: dropped, as Crazyflie.send_packet does
            link.send_packet(pk)
            self._drone._packets_sent += 1

    def add_port_callback(self, _port: int, _cb: object) -> None:
        """Localization registers for incoming packets; the drone's own ``cf.loc`` gets them."""


class PhaseRules:
    """What a drone's phase allows; shared by in-process drones and those behind link hosts."""

    phase: str
    #: The z [m] of the last high-level takeoff or go_to, and until when (monotonic [s]) the
    #: firmware's setpoint may still be on its way there (``link_rules.note_high_level_goal``).
    hl_goal_z_m: float = math.nan
    hl_goal_until_s: float = -math.inf

    @property
    def accepts_setpoints(self) -> bool:
        """Streaming is allowed on the ground (streamed takeoff) and in the air, not else."""
        return self.phase in (GROUNDED, AIRBORNE)

    @property
    def active(self) -> bool:
        """The link is usable (not lost, not closed)."""
        return self.phase not in (LOST, CLOSED)


class DroneLink(PhaseRules):
    """A connected drone as the swarm link manages it."""

    def __init__(self, index: int, uri: str, cf: Crazyflie, sender: DroneSender) -> None:
        self.index = index
        self.uri = uri
        self.cf = cf
        self.sender = sender
        self.phase = GROUNDED
        self.streaming = False
        self.lost_reason: str | None = None
        self._lock = threading.Lock()
        self._packets_sent = 0
        self._packets_received = 0
        self.last_contact_s = time.monotonic()
        self.last_ping_s = -math.inf
        self.link_quality: float | None = None
        self._telemetry_pos = (math.nan, math.nan, math.nan)
        self._telemetry_vbat = math.nan
        self._telemetry_bits: int | None = None
        self._telemetry_pm_state: int | None = None
        self._telemetry_time_s = -math.inf
        self._telemetry_config: LogConfig | None = None
        self.connection_lost = threading.Event()
        sink = _StreamSink(self)
        #: cflib's encoders for the per-tick stream, on the fast path (:class:`_StreamSink`).
        self.stream_commander = Commander(sink)
        self.stream_localization = Localization(sink)
        cf.packet_sent.add_callback(self._on_sent)
        cf.packet_received.add_callback(self._on_received)
        cf.connection_lost.add_callback(self._on_connection_lost)
        cf.link_statistics.link_quality_updated.add_callback(self._on_quality)

    def _on_sent(self, _pk: object) -> None:
        self._packets_sent += 1

    def _on_received(self, _pk: object) -> None:
        self._packets_received += 1
        self.last_contact_s = time.monotonic()

    def _on_connection_lost(self, _uri: str, message: str) -> None:
        head = str(message).strip().split("\n\n")[0] if message else ""
        detail = "; ".join(line.strip() for line in head.splitlines() if line.strip())
        self.lost_reason = f"cflib reported the link lost: {detail}"
        self.connection_lost.set()

    def _on_quality(self, quality: float) -> None:
        self.link_quality = float(quality)

    def ping_if_due(self, now_s: float, silent_after_s: float) -> bool:
        """Ping the drone (through its sender) if it has been silent for ``silent_after_s`` or was
        last pinged :data:`PING_PERIOD_S` ago; True if a ping was posted.

        Replaces cflib's ping thread (one per drone, 10 Hz, stopped by the link after connect):
        a drone that streams telemetry is heard anyway, so it is pinged once a second for the
        latency figure; a silent one as often as cflib would, so loss detection is unchanged.
        """
        if now_s - self.last_contact_s < silent_after_s and now_s - self.last_ping_s < PING_PERIOD_S:
            return False
        self.last_ping_s = now_s
        self.sender.post_stream("ping", self.cf.link_statistics.latency.ping)
        return True

    def start_telemetry(self, period_ms: int) -> None:
        """Start the telemetry log block (variables missing from the TOC are left out)."""
        config = LogConfig(name="swarmtouch_telemetry", period_in_ms=period_ms)
        toc = self.cf.log.toc
        for name, fetch in _TELEMETRY_VARIABLES:
            if toc is not None and toc.get_element_by_complete_name(name) is not None:
                config.add_variable(name, fetch)
        if not config.variables:
            return
        self.cf.log.add_config(config)
        config.data_received_cb.add_callback(self._on_telemetry)
        config.start()
        self._telemetry_config = config

    def _on_telemetry(self, _timestamp: int, data: dict, _config: LogConfig) -> None:
        with self._lock:
            self._telemetry_pos = (data.get("stateEstimate.x", math.nan),
                                   data.get("stateEstimate.y", math.nan),
                                   data.get("stateEstimate.z", math.nan))
            self._telemetry_vbat = data.get("pm.vbat", math.nan)
            bits = data.get("supervisor.info")
            self._telemetry_bits = int(bits) if bits is not None else None
            state = data.get("pm.state")
            self._telemetry_pm_state = int(state) if state is not None else None
            self._telemetry_time_s = time.monotonic()

    def telemetry(self) -> Telemetry:
        """The latest telemetry sample."""
        with self._lock:
            return Telemetry(self._telemetry_pos, self._telemetry_vbat, self._telemetry_bits,
                             time.monotonic() - self._telemetry_time_s, self._telemetry_pm_state)

    def counters(self) -> DroneCounters:
        """A snapshot of this drone's counters."""
        s = self.sender
        latency = getattr(self.cf.link_statistics.latency, "latency", 0.0)
        return DroneCounters(
            index=self.index, uri=self.uri, phase=self.phase,
            packets_sent=self._packets_sent, packets_received=self._packets_received,
            setpoints_sent=s.sent["setpoint"], extpos_sent=s.sent["extpos"],
            commands_sent=sum(v for k, v in s.sent.items() if k not in STREAM_KINDS),
            stream_superseded=s.superseded["setpoint"] + s.superseded["extpos"],
            send_errors=s.errors, last_contact_age_s=time.monotonic() - self.last_contact_s,
            link_quality=self.link_quality, latency_ms=float(latency))


def stop_cflib_pings(cfs: Sequence[Crazyflie]) -> None:
    """Stop cflib's per-drone 10 Hz ping threads (the watchdog pings instead: DroneLink.ping_if_due).

    Only the stop event is set (what cflib 0.1.34's ``Latency.stop()`` does before it joins): each
    thread sleeps 0.1 s between pings and ends by itself, and connect() must not wait for that
    (0.1 s per drone one by one); closing the link joins it. The radio driver's link-quality
    callbacks (link_statistics itself) keep running.
    """
    for cf in cfs:
        cf.link_statistics.latency._stop_event.set()
