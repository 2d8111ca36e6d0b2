"""The glove through a local XBee in API mode, with digi-xbee, never waiting on the radio.

digi-xbee's synchronous ``send_data`` waits on a condition variable without a predicate, and
its status callback runs on a thread pool: when the Transmit Status arrives before the sender
starts waiting, the wake-up is lost and the call stalls for the whole timeout (4 s) before
returning success. So this transport sends every Transmit Request (0x10) asynchronously,
matches Transmit Status frames (0x8B) to requests by frame id itself, and retries a failed or
unanswered request a bounded number of times; the link's worker drives it through
:meth:`XBeeTransport.poll`.

A retransmission must never overtake a newer frame: the glove de-duplicates only its last
command, so an old Play sent again after a newer one was acked switches the glove back to it
(issue 11). Hence a frame is retransmitted only while it is still the newest one sent, never
after the link :meth:`~XBeeTransport.cancel`-ed it (its reply came), and a Transmit Status that
comes after the timeout still counts (a slow Zigbee route is not a lost packet). A frame that
could not be retried for being superseded is reported as such, not as a delivery failure: the
link's own end-to-end retry covers it. Received data is taken from digi-xbee's data queue by one thread,
in order (its callbacks run on a thread pool and may reorder a byte stream).
"""

from __future__ import annotations

import collections
import logging
import queue
import threading
import time
from dataclasses import dataclass

import serial
from digi.xbee.devices import XBeeDevice
from digi.xbee.exception import InvalidOperatingModeException, TimeoutException, XBeeException
from digi.xbee.models.address import XBee16BitAddress, XBee64BitAddress
from digi.xbee.models.mode import OperatingMode
from digi.xbee.models.options import TransmitOptions
from digi.xbee.models.status import TransmitStatus
from digi.xbee.packets.common import TransmitPacket, TransmitStatusPacket

from swarmtouch.links.glove.config import XBeeTransportConfig
from swarmtouch.links.glove.transports import (
    DeliveryReport,
    GloveConnectError,
    GloveTransport,
    Post,
    Received,
    TransportError,
    TransportFailed,
    Wake,
)
from swarmtouch.links.glove.xbee_serial_iface import UrlSerialInterface

log = logging.getLogger(__name__)

# AT commands during digi-xbee's open() wait this long each. A local module answers in
# milliseconds, but digi-xbee's lost wake-up (see the module docstring) costs a whole timeout
# even when the answer came: against an instantly answering module about one open() in ten
# stalls once. Short, so a reconnect stays quick.
_AT_TIMEOUT_S = 0.5
_READ_POLL_S = 0.05
_MAX_BACKLOG = 256
# A Transmit Status that comes after the timeout still counts for this long (Zigbee reports
# delivery after its own retries and route discovery, which can take seconds).
_LATE_STATUS_MIN_S = 2.0
_LATE_STATUS_TIMEOUTS = 4


def status_name(code: int) -> str:
    """Digi's description of a delivery status code ("Network ACK Failure")."""
    status = TransmitStatus.get(code)
    return status.description if status is not None else f"status 0x{code:02X}"


@dataclass(eq=False)
class _Job:
    """One glove frame on its way: its RF packets, sent one after the other."""

    token: int
    chunks: list[bytes]
    index: int = 0
    attempts: int = 0  # of the current chunk
    finished: bool = False  # delivered, failed, superseded or cancelled: never sent again


@dataclass
class _InFlight:
    job: _Job
    chunk: int
    deadline_s: float

    @property
    def stale(self) -> bool:
        """Its job has moved on (or ended) since this packet went out."""
        return self.job.finished or self.job.index != self.chunk


class XBeeTransport(GloveTransport):
    """A local XBee (API mode 1 or 2) sending to the glove's XBee by its 64-bit address.

    Parameters
    ----------
    config : XBeeTransportConfig
    post : callable
        The link's inbox (see :class:`GloveTransport`).
    """

    def __init__(self, config: XBeeTransportConfig, post: Post) -> None:
        super().__init__(post)
        self._config = config
        self._remote = XBee64BitAddress.from_hex_string(f"{config.remote:016X}")
        self._device: XBeeDevice | None = None
        self._iface: UrlSerialInterface | None = None
        self._local_address = "unknown"
        self._statuses: queue.SimpleQueue = queue.SimpleQueue()
        self._in_flight: dict[int, _InFlight] = {}
        self._overdue: dict[int, _InFlight] = {}  # timed out; deadline_s = until a late status counts
        self._jobs: dict[int, _Job] = {}  # by token, until finished
        self._newest: _Job | None = None  # the job whose packet went out last
        self._backlog: collections.deque[_Job] = collections.deque()
        self._ready: list[DeliveryReport] = []
        self._reader: threading.Thread | None = None
        self._closing = threading.Event()
        self._failure_posted = False
        self._counters: collections.Counter[str] = collections.Counter()

    @property
    def local_address(self) -> str:
        """The host XBee's 64-bit address (SH+SL), once open: the glove XBee's DH/DL must be this."""
        return self._local_address

    def describe(self) -> str:
        return (f"XBee on {self._config.port} (API mode {self._config.api_mode}, {self._config.baud} baud) "
                f"to the glove's XBee {self._config.remote:016X}")

    def no_answer_hint(self) -> str:
        return (f"is the glove on and in range, and is its XBee {self._config.remote:016X} in transparent mode "
                f"(AP=0) at the glove's baud rate, on this XBee's PAN, with DH/DL = {self._local_address} "
                "(this XBee's SH/SL)?")

    def open(self) -> None:
        port = self._config.port
        iface = UrlSerialInterface(port, self._config.baud)
        device = XBeeDevice(comm_iface=iface, _sync_ops_timeout=_AT_TIMEOUT_S)
        api_hint = (f"is it an XBee in API mode (AP=1 or 2) at {self._config.baud} baud (BD)? "
                    "An XBee in transparent mode (AP=0) is used with transport = \"serial\".")
        try:
            device.open()
        except (serial.SerialException, OSError) as exc:
            device.close()
            raise GloveConnectError(f"cannot open the host XBee's port {port}: {exc}. Check the cable and the "
                                    "port name, and that XCTU or another program does not hold it.") from None
        except (TimeoutException, InvalidOperatingModeException) as exc:
            device.close()
            raise GloveConnectError(f"the XBee on {port} did not answer digi-xbee's AT commands ({exc}): "
                                    f"{api_hint}") from None
        except XBeeException as exc:
            device.close()
            raise GloveConnectError(f"the XBee on {port} could not be opened: {exc}: {api_hint}") from None
        mode = device.operating_mode
        if mode.code != self._config.api_mode:
            log.warning("the XBee on %s is in %s (AP=%d), the config says api_mode = %d: using the module's mode; "
                        "fix the config to silence this", port, mode.description, mode.code, self._config.api_mode)
        self._local_address = str(device.get_64bit_addr())
        self._device, self._iface = device, iface
        self._failure_posted = False
        self._closing.clear()
        device.add_packet_received_callback(self._on_packet)
        self._reader = threading.Thread(target=self._read_loop, name="glove-xbee-rx", daemon=True)
        self._reader.start()
        log.info("opened %s; this XBee is %s (%s)", self.describe(), self._local_address, device.get_protocol())

    @property
    def operating_mode(self) -> OperatingMode | None:
        """The module's API mode as digi-xbee found it (None before open)."""
        return self._device.operating_mode if self._device is not None else None

    def _on_packet(self, packet) -> None:
        # Runs on digi-xbee's callback thread pool: only hand the status over.
        if isinstance(packet, TransmitStatusPacket):
            self._statuses.put((packet.frame_id, packet.transmit_status.code))
            self._post(Wake())

    def _read_loop(self) -> None:
        device = self._device
        assert device is not None
        while not self._closing.is_set():
            try:
                message = device.read_data(timeout=_READ_POLL_S)
            except TimeoutException:
                continue
            except XBeeException as exc:
                if not self._closing.is_set():
                    self._post(TransportFailed(f"the XBee on {self._config.port} stopped: {exc}"))
                return
            if message is None:
                continue
            sender = message.remote_device.get_64bit_addr() if message.remote_device is not None else None
            if sender != self._remote:
                self._counters["rx_from_other_addresses"] += 1
                continue
            self._counters["rx_packets"] += 1
            self._post(Received(bytes(message.data), time.monotonic()))

    def send(self, frame: bytes) -> int:
        if self._device is None:
            raise TransportError(f"the XBee on {self._config.port} is not open")
        size = self._config.max_payload_bytes
        job = _Job(self._token(), [frame[i : i + size] for i in range(0, len(frame), size)])
        self._jobs[job.token] = job
        if len(job.chunks) > 1:
            self._counters["frames_split"] += 1
        if len(self._in_flight) < self._config.max_in_flight:
            self._transmit(job, time.monotonic())
        elif len(self._backlog) < _MAX_BACKLOG:
            self._backlog.append(job)
        else:
            self._counters["backlog_full"] += 1
            self._finish(job)
            self._ready.append(DeliveryReport(job.token, False, "XBee backlog full: the radio is not keeping up"))
            self._post(Wake())
        return job.token

    def cancel(self, token: int) -> None:
        """The glove answered the frame: never send it (or its remaining retries) again."""
        job = self._jobs.get(token)
        if job is None:
            return
        self._finish(job)
        if job in self._backlog:
            self._backlog.remove(job)

    def _finish(self, job: _Job) -> None:
        job.finished = True
        self._jobs.pop(job.token, None)

    def _free_frame_id(self, device: XBeeDevice) -> int:
        for _ in range(256):
            frame_id = device.get_next_frame_id()
            if frame_id not in self._in_flight and frame_id not in self._overdue:
                return frame_id
        # Every id waits for a status: give up on the oldest late one.
        oldest = min(self._overdue, key=lambda fid: self._overdue[fid].deadline_s)
        del self._overdue[oldest]
        return oldest

    def _transmit(self, job: _Job, now_s: float) -> None:
        device = self._device
        if device is None:
            raise TransportError(f"the XBee on {self._config.port} is not open")
        frame_id = self._free_frame_id(device)  # never one a late status may still come for
        packet = TransmitPacket(frame_id, self._remote, XBee16BitAddress.UNKNOWN_ADDRESS, 0,
                                TransmitOptions.NONE.value, rf_data=job.chunks[job.index])
        try:
            device.send_packet(packet, sync=False)
        except XBeeException as exc:
            raise TransportError(f"sending to the XBee on {self._config.port} failed: {exc}") from None
        self._counters["tx_requests"] += 1
        self._newest = job
        self._in_flight[frame_id] = _InFlight(job, job.index, now_s + self._config.status_timeout_ms / 1000.0)

    def poll(self, now_s: float) -> list[DeliveryReport]:
        reports, self._ready = self._ready, []
        while True:
            try:
                frame_id, code = self._statuses.get_nowait()
            except queue.Empty:
                break
            entry = self._in_flight.pop(frame_id, None)
            late = entry is None
            if late:
                entry = self._overdue.pop(frame_id, None)
            if entry is None:
                self._counters["late_statuses"] += 1  # after we stopped waiting for it
                continue
            delivered = code == TransmitStatus.SUCCESS.code
            if delivered:
                self._counters["delivered"] += 1
                if late:
                    self._counters["delivered_late"] += 1
            else:
                self._counters["delivery_failures"] += 1
                self._counters[f"delivery_failures.{status_name(code)}"] += 1
            if entry.stale:
                continue  # its frame was answered, superseded or delivered by another attempt: nothing to do
            if delivered:
                self._advance(entry.job, now_s, reports)
            else:
                self._retry(entry.job, now_s, status_name(code), reports)
        late_for_s = max(_LATE_STATUS_MIN_S, _LATE_STATUS_TIMEOUTS * self._config.status_timeout_ms / 1000.0)
        for frame_id, entry in list(self._in_flight.items()):
            if now_s >= entry.deadline_s:
                del self._in_flight[frame_id]
                if entry.stale:
                    continue
                self._counters["status_timeouts"] += 1
                self._overdue[frame_id] = _InFlight(entry.job, entry.chunk, now_s + late_for_s)  # may still come
                self._retry(entry.job, now_s, f"no Transmit Status within {self._config.status_timeout_ms} ms", reports)
        for frame_id, entry in list(self._overdue.items()):
            if now_s >= entry.deadline_s or entry.stale:
                del self._overdue[frame_id]
        while self._backlog and len(self._in_flight) < self._config.max_in_flight:
            job = self._backlog.popleft()
            if not job.finished:
                self._transmit(job, now_s)
        self._check_health()
        return reports

    def _advance(self, job: _Job, now_s: float, reports: list[DeliveryReport]) -> None:
        job.index += 1
        job.attempts = 0
        if job.index < len(job.chunks):
            self._transmit(job, now_s)  # the next piece only now: pieces must reach the glove in order
        else:
            self._finish(job)
            reports.append(DeliveryReport(job.token, True))

    def _retry(self, job: _Job, now_s: float, why: str, reports: list[DeliveryReport]) -> None:
        if job.finished:
            return
        if job is not self._newest:
            # Sending it now would put it after a newer frame: the glove could act on it again.
            self._counters["retries_superseded"] += 1
            self._finish(job)
            reports.append(DeliveryReport(job.token, False, f"not retried ({why}): a newer frame went out",
                                          superseded=True))
            return
        if job.attempts < self._config.delivery_retries:
            job.attempts += 1
            self._counters["retries"] += 1
            self._transmit(job, now_s)
            return
        self._counters["frames_undelivered"] += 1
        self._finish(job)
        reports.append(DeliveryReport(job.token, False, f"XBee delivery failed: {why}"))

    def _check_health(self) -> None:
        iface = self._iface
        if iface is None or self._failure_posted or self._closing.is_set() or iface.is_interface_open:
            return
        self._failure_posted = True
        self._post(TransportFailed(iface.failure or f"the XBee on {self._config.port} closed"))

    def next_deadline_s(self) -> float | None:
        if not self._in_flight:
            return None
        return min(entry.deadline_s for entry in self._in_flight.values())

    def close(self) -> None:
        self._closing.set()
        device, self._device = self._device, None
        if device is not None:
            try:
                device.close()
            except (XBeeException, serial.SerialException, OSError) as exc:
                log.debug("closing the XBee: %s", exc)
        if self._reader is not None and self._reader is not threading.current_thread():
            self._reader.join(timeout=1.0)
        self._in_flight.clear()
        self._overdue.clear()
        self._jobs.clear()
        self._newest = None
        self._backlog.clear()

    def counters(self) -> dict[str, int]:
        return dict(self._counters)
