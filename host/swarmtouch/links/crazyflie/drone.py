"""One connected Crazyflie: its cflib object, sender thread, counters, telemetry and phase."""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass

from cflib.crazyflie import Crazyflie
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
        self.link_quality: float | None = None
        self._telemetry_pos = (math.nan, math.nan, math.nan)
        self._telemetry_vbat = math.nan
        self._telemetry_bits: int | None = None
        self._telemetry_pm_state: int | None = None
        self._telemetry_time_s = -math.inf
        self._telemetry_config: LogConfig | None = None
        self.connection_lost = threading.Event()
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
            commands_sent=sum(v for k, v in s.sent.items() if k not in ("setpoint", "extpos")),
            stream_superseded=s.superseded["setpoint"] + s.superseded["extpos"],
            send_errors=s.errors, last_contact_age_s=time.monotonic() - self.last_contact_s,
            link_quality=self.link_quality, latency_ms=float(latency))

