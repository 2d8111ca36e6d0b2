"""Byte transports between the host and the glove, and the events they post to the link.

A transport moves whole glove frames one way and a byte stream the other. It never calls the
link: its reader thread posts :class:`Received` and :class:`TransportFailed` into the link's
inbox, and the link's worker thread (the only thread that sends) calls :meth:`send`,
:meth:`poll` and :meth:`close`. Picked by the config's ``transport`` through
:data:`TRANSPORT_TYPES` (see :func:`create_transport`).
"""

from __future__ import annotations

import importlib
import logging
import threading
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Callable, Mapping

import serial

from swarmtouch.links.glove.config import SerialTransportConfig, TransportConfig
from swarmtouch.links.glove.errors import GloveConnectError, GloveLinkError, TransportError

log = logging.getLogger(__name__)

__all__ = ["DeliveryReport", "GloveConnectError", "GloveLinkError", "GloveTransport", "Received", "SerialTransport",
           "TransportError", "TransportFailed", "TRANSPORT_TYPES", "Wake", "create_transport", "transport_class"]

Post = Callable[[object], None]


@dataclass(frozen=True)
class Received:
    """Bytes from the glove and the local time [s, monotonic] they arrived."""

    data: bytes
    t_s: float


@dataclass(frozen=True)
class TransportFailed:
    """The transport stopped working (unplugged, closed); the link will reopen it."""

    reason: str


@dataclass(frozen=True)
class Wake:
    """Something for :meth:`GloveTransport.poll` to look at (a transmit status arrived)."""


@dataclass(frozen=True)
class DeliveryReport:
    """Final outcome of a :meth:`GloveTransport.send` on a transport that confirms delivery.

    Attributes
    ----------
    token : int
        What ``send`` returned.
    delivered : bool
        The remote radio acknowledged every packet of the frame.
    detail : str
        Why it failed, for messages and counters (empty when delivered).
    superseded : bool
        Not delivered as far as the radio knows, and not retried because a newer frame went
        out first (a retransmission must never overtake it): not a radio failure.
    """

    token: int
    delivered: bool
    detail: str = ""
    superseded: bool = False


class GloveTransport(ABC):
    """One way of reaching the glove.

    Parameters
    ----------
    post : callable
        Puts an event (:class:`Received`, :class:`TransportFailed`, :class:`Wake`) in the link's
        inbox; safe to call from any thread, never blocks.
    """

    def __init__(self, post: Post) -> None:
        self._post = post
        self._next_token = 0

    @abstractmethod
    def describe(self) -> str:
        """Where the glove is, for messages ("serial /dev/ttyACM0 at 57600 baud")."""

    @abstractmethod
    def no_answer_hint(self) -> str:
        """What to check when the transport opened but the glove does not answer."""

    @abstractmethod
    def open(self) -> None:
        """Open the port and start receiving; raises :class:`GloveConnectError` saying what to check."""

    @abstractmethod
    def send(self, frame: bytes) -> int:
        """Start sending one complete glove frame; returns a token. Raises :class:`TransportError`."""

    def poll(self, now_s: float) -> list[DeliveryReport]:
        """Advance delivery bookkeeping (retries, timeouts); returns the sends that finished."""
        return []

    def cancel(self, token: int) -> None:
        """The glove answered what ``token`` carried: never send it again (no retries)."""

    def next_deadline_s(self) -> float | None:
        """When :meth:`poll` next has something to do, or None."""
        return None

    @abstractmethod
    def close(self) -> None:
        """Stop receiving and close the port. Safe to call twice."""

    def counters(self) -> dict[str, int]:
        """Transport-level counters (a copy)."""
        return {}

    def _token(self) -> int:
        self._next_token += 1
        return self._next_token


class SerialTransport(GloveTransport):
    """The glove on a serial line through pyserial: the UNO's USB port or a transparent XBee.

    There is no delivery confirmation below the glove's own Ack, so :meth:`poll` reports nothing.
    """

    # Long enough for a reader to notice close() quickly, short enough not to matter.
    _READ_TIMEOUT_S = 0.1
    # A write that cannot drain in this time means the device stopped reading: fail, do not stall.
    _WRITE_TIMEOUT_S = 0.2

    def __init__(self, config: SerialTransportConfig, post: Post) -> None:
        super().__init__(post)
        self._config = config
        self._serial: serial.SerialBase | None = None
        self._reader: threading.Thread | None = None
        self._closing = threading.Event()
        self._bytes_sent = 0

    def describe(self) -> str:
        return f"serial {self._config.port} at {self._config.baud} baud"

    def no_answer_hint(self) -> str:
        return (f"is the glove powered and flashed (`make flash PORT={self._config.port}`), is {self._config.port} "
                f"its port, and does its UART run at {self._config.baud} baud?")

    def open(self) -> None:
        try:
            port = serial.serial_for_url(self._config.port, baudrate=self._config.baud,
                                         timeout=self._READ_TIMEOUT_S, write_timeout=self._WRITE_TIMEOUT_S)
            port.reset_input_buffer()  # replies queued for an earlier session would confuse this one
        except (serial.SerialException, OSError, ValueError) as exc:
            raise GloveConnectError(f"cannot open the glove's serial port {self._config.port}: {exc}. "
                                    "Check the cable and the port name (ls /dev/ttyACM* /dev/ttyUSB*), "
                                    "and that no other program (a serial monitor) holds it.") from None
        self._serial = port
        self._closing.clear()
        self._reader = threading.Thread(target=self._read_loop, name="glove-serial-rx", daemon=True)
        self._reader.start()

    def _read_loop(self) -> None:
        port = self._serial
        assert port is not None
        while not self._closing.is_set():
            try:
                data = port.read(max(1, port.in_waiting))
            except (serial.SerialException, OSError, TypeError, AttributeError) as exc:
                # TypeError/AttributeError: pyserial's internals after a concurrent close().
                if not self._closing.is_set():
                    self._post(TransportFailed(f"{self._config.port} stopped working: {exc}"))
                return
            if data:
                self._post(Received(bytes(data), time.monotonic()))

    def send(self, frame: bytes) -> int:
        port = self._serial
        if port is None:
            raise TransportError(f"{self._config.port} is not open")
        try:
            port.write(frame)
        except (serial.SerialException, OSError) as exc:
            raise TransportError(f"writing to {self._config.port} failed: {exc}") from None
        self._bytes_sent += len(frame)
        return self._token()

    def close(self) -> None:
        self._closing.set()
        port, self._serial = self._serial, None
        if port is None:
            return
        try:
            port.cancel_read()
        except (AttributeError, serial.SerialException, OSError):
            pass  # not every URL handler can cancel; the read timeout ends the reader instead
        if self._reader is not None:
            self._reader.join(timeout=1.0)
        try:
            port.close()
        except (serial.SerialException, OSError):
            pass

    def counters(self) -> dict[str, int]:
        return {"bytes_sent": self._bytes_sent}


# ---------------------------------------------------------------------- registry
# By config kind (the config's ``transport`` key). Modules are imported only when a transport of
# that kind is created, so digi-xbee is needed only by those who use it, and this base module
# never imports its subclasses (no import cycle).
TRANSPORT_TYPES: Mapping[str, str] = {
    "serial": "swarmtouch.links.glove.transports:SerialTransport",
    "xbee": "swarmtouch.links.glove.xbee:XBeeTransport",
}


def transport_class(kind: str) -> type[GloveTransport]:
    """The transport class registered as ``kind`` (``"serial"``, ``"xbee"``)."""
    target = TRANSPORT_TYPES.get(kind)
    if target is None:
        raise TypeError(f"no glove transport of kind {kind!r}; registered: {', '.join(sorted(TRANSPORT_TYPES))}")
    module_name, class_name = target.split(":")
    return getattr(importlib.import_module(module_name), class_name)


def create_transport(config: TransportConfig, post: Post) -> GloveTransport:
    """The transport for ``config``, picked by its ``kind`` (as the config's ``transport`` key says)."""
    return transport_class(config.kind)(config, post)
