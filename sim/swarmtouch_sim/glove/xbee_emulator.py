"""An XBee pair on ptys: the host's module in API mode, and the glove's module in transparent mode.

The host opens :attr:`XBeeModuleEmulator.port` with digi-xbee as it would a Digi XBee Pro S2B
(Zigbee coordinator firmware). The emulator answers the AT commands digi-xbee's ``open()``
sends (AP, HV, VR, SH, SL, NI, MY, CE, then SM if CE=0; as 0x08 or queued 0x09 frames, answered
by 0x88), in API mode 1 or 2 (escaped). A Transmit Request (0x10) to the glove's 64-bit address
is delivered, after the radio latency, as raw bytes on the glove emulator's UART (the glove's
XBee is transparent) and answered with a Transmit Status (0x8B). Bytes the glove writes come
back as Receive Packets (0x90), cut as a transparent XBee cuts them: after ``RO`` character
times of silence, or when ``NP`` bytes have gathered.

Faults to inject: one-way latency, random loss, a radio link that is down, forced delivery
failures with a chosen status, Transmit Status frames that come late or never (the request
itself delivered), and raw bytes injected on the glove's UART.
"""

from __future__ import annotations

import collections
import heapq
import itertools
import random
import threading
import time
from pathlib import Path
from typing import Callable

from swarmtouch_sim.glove.bridge import PtyBridge
from swarmtouch_sim.glove.xbee_api import FrameReader, encode_frame

# Frame types (Digi's API reference).
AT_COMMAND = 0x08
AT_COMMAND_QUEUE = 0x09
TRANSMIT_REQUEST = 0x10
AT_RESPONSE = 0x88
TRANSMIT_STATUS = 0x8B
RECEIVE_PACKET = 0x90

# Delivery statuses of a Transmit Status.
DELIVERED = 0x00
NETWORK_ACK_FAILURE = 0x21
ADDRESS_NOT_FOUND = 0x24
PAYLOAD_TOO_LARGE = 0x74

AT_OK = 0x00
AT_INVALID_COMMAND = 0x02

BROADCAST_64 = 0x000000000000FFFF
UNKNOWN_16 = 0xFFFE
RECEIVE_ACKNOWLEDGED = 0x01

# XBee Pro S2B (hardware 0x1E) running Zigbee coordinator API firmware 21A7.
HARDWARE_VERSION = bytes((0x1E, 0x42))
FIRMWARE_VERSION = bytes((0x21, 0xA7))
BAUD_INDEX = {1200: 0, 2400: 1, 4800: 2, 9600: 3, 19200: 4, 38400: 5, 57600: 6, 115200: 7}
# A failed unicast: the module gives up after its MAC and network retries.
FAILURE_REPORT_S = 0.02


class XBeeModuleEmulator(PtyBridge):
    """The host's XBee (API mode) and the glove's (transparent), with a radio between them.

    Parameters
    ----------
    glove_port : str
        The glove emulator's UART (its pty).
    api_mode : int
        1 or 2, the host module's AP.
    local_address, glove_address : int
        64-bit addresses of the host's and the glove's modules.
    glove_address16 : int
        The glove module's 16-bit network address, as reported in Transmit Status.
    node_id : str
        The host module's NI.
    max_payload_bytes : int
        NP: the largest RF payload; longer Transmit Requests fail with status 0x74.
    glove_baud : int
        The glove UART's speed, which sets the packetization timeout.
    packetization_chars : int
        RO: character times of silence that end a packet from the glove.
    seed : int
        Seed of the loss model.
    link_path : str or Path, optional
        A stable symlink to the host-facing pty.
    """

    def __init__(self, glove_port: str, *, api_mode: int = 2, local_address: int = 0x0013A20040B0C0D0,
                 glove_address: int = 0x0013A20041E2F301, glove_address16: int = 0x5A17,
                 node_id: str = "SWARMTOUCH HOST", max_payload_bytes: int = 84, glove_baud: int = 57600,
                 packetization_chars: int = 3, seed: int = 0, link_path: str | Path | None = None) -> None:
        if api_mode not in (1, 2):
            raise ValueError(f"api_mode = {api_mode!r}: the host module runs API mode 1 or 2")
        super().__init__(glove_port, link_path)
        self.local_address = local_address
        self.glove_address = glove_address
        self.glove_address16 = glove_address16
        self.max_payload_bytes = max_payload_bytes
        self._params: dict[str, bytes] = {
            "AP": bytes((api_mode,)),
            "HV": HARDWARE_VERSION,
            "VR": FIRMWARE_VERSION,
            "SH": (local_address >> 32).to_bytes(4, "big"),
            "SL": (local_address & 0xFFFFFFFF).to_bytes(4, "big"),
            "NI": node_id.encode("ascii"),
            "MY": bytes(2),  # the coordinator is 0x0000
            "CE": bytes((1,)),
            "SM": bytes((0,)),
            "ID": bytes(8),
            "AI": bytes((0,)),  # associated
            "NP": max_payload_bytes.to_bytes(2, "big"),
            "BD": bytes((BAUD_INDEX.get(glove_baud, 6),)),
            "RO": bytes((packetization_chars,)),
        }
        self._ro_s = packetization_chars * 10.0 / glove_baud
        self._reader = FrameReader(escaped=api_mode == 2)
        self._rng = random.Random(seed)
        self._faults_lock = threading.Lock()
        self._latency_s = 0.0
        self._loss = 0.0
        self._link_down = False
        self._forced_failures: collections.deque[int] = collections.deque()
        self._status_delay_s = 0.0
        self._statuses_to_lose = 0
        self._schedule: list[tuple[float, int, Callable[[], None]]] = []
        self._schedule_cv = threading.Condition()
        self._order = itertools.count()

    # ------------------------------------------------------------------ lifecycle

    @property
    def api_mode(self) -> int:
        return self._params["AP"][0]

    def _workers(self):
        return [(self._host_loop, "xbee-host-rx"), (self._glove_loop, "xbee-glove-rx"),
                (self._schedule_loop, "xbee-radio")]

    def close(self) -> None:
        self._stop.set()
        with self._schedule_cv:
            self._schedule_cv.notify_all()
        super().close()

    # ------------------------------------------------------------------ faults

    def set_latency(self, one_way_s: float) -> None:
        """Radio latency each way [s]."""
        with self._faults_lock:
            self._latency_s = max(0.0, one_way_s)

    def set_loss(self, probability: float) -> None:
        """Chance that one RF packet is lost, each way (a lost Transmit Request reports 0x21)."""
        with self._faults_lock:
            self._loss = min(1.0, max(0.0, probability))

    def set_link_down(self, down: bool) -> None:
        """The glove out of range (or off): nothing crosses the radio either way."""
        with self._faults_lock:
            self._link_down = down

    def fail_next_transmits(self, count: int, status: int = NETWORK_ACK_FAILURE) -> None:
        """The next ``count`` Transmit Requests to the glove are not delivered and report ``status``."""
        with self._faults_lock:
            self._forced_failures.extend([status] * count)

    def set_status_delay(self, extra_s: float) -> None:
        """Every Transmit Status comes ``extra_s`` later than the remote's ack (a slow Zigbee route)."""
        with self._faults_lock:
            self._status_delay_s = max(0.0, extra_s)

    def lose_next_statuses(self, count: int) -> None:
        """The next ``count`` delivered Transmit Requests reach the glove, but their status never comes."""
        with self._faults_lock:
            self._statuses_to_lose += count

    def inject_to_glove(self, data: bytes) -> None:
        """Raw bytes on the glove's UART, as if the radio had delivered them."""
        self._at(self._latency(), lambda: self._write_glove(data))

    def counters(self) -> dict[str, int]:
        """What crossed the emulator: AT commands, transmit requests, deliveries, escapes, ..."""
        counts = dict(self._counts)
        counts.update(escaped_bytes_from_host=self._reader.escaped_bytes, bad_checksums=self._reader.bad_checksums,
                      frames_from_host=self._reader.frames, bytes_lost_to_host=self._host.bytes_lost)
        return counts

    def _latency(self) -> float:
        with self._faults_lock:
            return self._latency_s

    def _radio_loses(self) -> bool:
        with self._faults_lock:
            return self._link_down or (self._loss > 0.0 and self._rng.random() < self._loss)

    # ------------------------------------------------------------------ host side

    def _host_loop(self) -> None:
        while not self._stop.is_set():
            data = self._host.read(0.05)
            if data:
                for frame in self._reader.feed(data):
                    self._on_frame(frame)

    def _on_frame(self, frame: bytes) -> None:
        kind = frame[0]
        if kind in (AT_COMMAND, AT_COMMAND_QUEUE) and len(frame) >= 4:
            self._on_at_command(frame[1], frame[2:4].decode("ascii", "replace").upper(), frame[4:])
        elif kind == TRANSMIT_REQUEST and len(frame) >= 14:
            self._on_transmit(frame[1], int.from_bytes(frame[2:10], "big"), frame[14:])
        else:
            self._counts["unsupported_frames"] += 1

    def _on_at_command(self, frame_id: int, command: str, parameter: bytes) -> None:
        self._counts["at_commands"] += 1
        self._counts[f"at.{command}"] += 1
        if command in ("AC", "WR", "FR"):
            status, value = AT_OK, b""
        elif command not in self._params:
            status, value = AT_INVALID_COMMAND, b""
        elif parameter:
            self._params[command] = bytes(parameter)
            status, value = AT_OK, b""
        else:
            status, value = AT_OK, self._params[command]
        if frame_id:
            self._at(0.0, lambda: self._to_host(bytes((AT_RESPONSE, frame_id)) + command.encode("ascii")
                                                + bytes((status,)) + value))
        if command == "AP" and parameter:
            self._reader.escaped = self.api_mode == 2

    def _on_transmit(self, frame_id: int, destination: int, data: bytes) -> None:
        self._counts["transmit_requests"] += 1
        latency = self._latency()
        if len(data) > self.max_payload_bytes:
            self._counts["payload_too_large"] += 1
            self._report(frame_id, 0.0, PAYLOAD_TOO_LARGE, UNKNOWN_16)
            return
        if destination not in (self.glove_address, BROADCAST_64):
            self._counts["unknown_destinations"] += 1
            self._report(frame_id, FAILURE_REPORT_S, ADDRESS_NOT_FOUND, UNKNOWN_16)
            return
        with self._faults_lock:
            forced = self._forced_failures.popleft() if self._forced_failures else None
        if forced is not None or self._radio_loses():
            self._counts["delivery_failures"] += 1
            self._report(frame_id, max(2 * latency, FAILURE_REPORT_S),
                         NETWORK_ACK_FAILURE if forced is None else forced, self.glove_address16)
            return
        self._counts["delivered_to_glove"] += 1
        self._at(latency, lambda: self._write_glove(data))
        with self._faults_lock:
            lose_status = self._statuses_to_lose > 0
            self._statuses_to_lose -= lose_status
            status_delay_s = self._status_delay_s
        if lose_status:
            self._counts["statuses_lost"] += 1
            return
        # The remote's ack comes back.
        self._report(frame_id, 2 * latency + status_delay_s, DELIVERED, self.glove_address16)

    def _report(self, frame_id: int, delay_s: float, status: int, address16: int) -> None:
        if frame_id:
            frame = bytes((TRANSMIT_STATUS, frame_id)) + address16.to_bytes(2, "big") + bytes((0, status, 0))
            self._at(delay_s, lambda: self._to_host(frame))

    def _to_host(self, data: bytes) -> None:
        frame, escaped = encode_frame(data, self.api_mode == 2)
        self._counts["escaped_bytes_to_host"] += escaped
        self._counts["frames_to_host"] += 1
        self._host.write(frame)

    # ------------------------------------------------------------------ glove side

    def _glove_loop(self) -> None:
        pending = bytearray()
        while not self._stop.is_set():
            data = self._read_glove(self._ro_s if pending else 0.05)
            if data is None:
                return
            if data:
                pending += data
                # A full packet goes at once; the rest waits for RO of silence.
                while len(pending) >= self.max_payload_bytes:
                    self._from_glove(bytes(pending[: self.max_payload_bytes]))
                    del pending[: self.max_payload_bytes]
            elif pending:
                self._from_glove(bytes(pending))
                pending.clear()

    def _from_glove(self, data: bytes) -> None:
        self._counts["packets_from_glove"] += 1
        if self._radio_loses():
            self._counts["packets_lost_from_glove"] += 1
            return
        frame = (bytes((RECEIVE_PACKET,)) + self.glove_address.to_bytes(8, "big")
                 + self.glove_address16.to_bytes(2, "big") + bytes((RECEIVE_ACKNOWLEDGED,)) + data)
        self._at(self._latency(), lambda: self._to_host(frame))

    # ------------------------------------------------------------------ radio timing

    def _at(self, delay_s: float, action: Callable[[], None]) -> None:
        with self._schedule_cv:
            heapq.heappush(self._schedule, (time.monotonic() + delay_s, next(self._order), action))
            self._schedule_cv.notify()

    def _schedule_loop(self) -> None:
        while not self._stop.is_set():
            with self._schedule_cv:
                while not self._stop.is_set():
                    now = time.monotonic()
                    if self._schedule and self._schedule[0][0] <= now:
                        _, _, action = heapq.heappop(self._schedule)
                        break
                    self._schedule_cv.wait(self._schedule[0][0] - now if self._schedule else 0.1)
                else:
                    return
            action()
