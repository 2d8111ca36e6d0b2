"""A digi-xbee communication interface on any pyserial URL, that keeps partial frames.

digi-xbee's own ``XBeeSerialPort`` opens device paths only, drops a frame whose bytes straddle a
read timeout, and, when a USB adapter is pulled out, spins forever on pyserial's "device reports
readiness to read but returned no data". This interface reads through
``serial.serial_for_url`` (device paths, ptys, ``socket://``, ``rfc2217://``), buffers across
timeouts, and turns a vanished port into an error that stops digi-xbee's packet listener, so
the glove link sees the interface closed and reopens it.
"""

from __future__ import annotations

import threading

import serial
from digi.xbee.comm_interface import XBeeCommunicationInterface
from digi.xbee.exception import CommunicationException
from digi.xbee.models.mode import OperatingMode

START_DELIMITER = 0x7E
ESCAPE = 0x7D
ESCAPE_XOR = 0x20


def next_api_frame(buffer: bytearray, escaped: bool) -> bytearray | None:
    """Cut the first complete API frame out of ``buffer``, unescaped.

    Bytes before a start delimiter are discarded. In escaped mode (AP=2) an unescaped start
    delimiter inside a frame starts a new frame, as on the module. The checksum is left for
    digi-xbee to verify.

    Parameters
    ----------
    buffer : bytearray
        Received bytes; consumed bytes are removed in place.
    escaped : bool
        API mode 2.

    Returns
    -------
    bytearray or None
        ``7E len_hi len_lo data... checksum`` without escapes, or None when incomplete.
    """
    while True:
        start = buffer.find(START_DELIMITER)
        if start < 0:
            buffer.clear()
            return None
        del buffer[:start]
        frame, used = _read_frame(buffer, escaped)
        if frame is None and used == 0:
            return None
        del buffer[:used]
        if frame is not None:
            return frame


def _read_frame(buffer: bytearray, escaped: bool) -> tuple[bytearray | None, int]:
    """Read the frame that starts at ``buffer[0]``.

    Returns (frame, bytes used) when complete, (None, 0) when more bytes are needed, and
    (None, offset of the next delimiter) when a new frame cut this one short.
    """
    out = bytearray([START_DELIMITER])
    total = None  # unescaped bytes of the whole frame, once its length is known
    i = 1
    while total is None or len(out) < total:
        if i >= len(buffer):
            return None, 0
        byte = buffer[i]
        if escaped and byte == START_DELIMITER:
            return None, i
        if escaped and byte == ESCAPE:
            if i + 1 >= len(buffer):
                return None, 0
            i += 1
            if buffer[i] == START_DELIMITER:
                return None, i
            byte = buffer[i] ^ ESCAPE_XOR
        out.append(byte)
        i += 1
        if total is None and len(out) == 3:
            total = 3 + ((out[1] << 8) | out[2]) + 1
    return out, i


class UrlSerialInterface(XBeeCommunicationInterface):
    """The local XBee's serial port, opened with ``serial.serial_for_url``.

    Parameters
    ----------
    url : str
        Device path or pyserial URL.
    baud : int
        UART speed of the XBee [bit/s].
    read_timeout_s : float
        How long one :meth:`wait_for_frame` waits for bytes before returning None.
    """

    def __init__(self, url: str, baud: int, read_timeout_s: float = 0.1) -> None:
        self._url = url
        self._baud = baud
        self._timeout_s = read_timeout_s
        self._serial: serial.SerialBase | None = None
        self._buffer = bytearray()
        self._reading = False
        self._write_lock = threading.Lock()
        self.failure: str | None = None
        """Why the port stopped working, once it has."""

    def __str__(self) -> str:
        return f"UrlSerialInterface {self._url!r}"

    def open(self) -> None:
        self._serial = serial.serial_for_url(self._url, baudrate=self._baud, timeout=self._timeout_s,
                                             write_timeout=0.5)
        self._serial.reset_input_buffer()
        self._buffer.clear()
        self.failure = None

    def close(self) -> None:
        port, self._serial = self._serial, None
        if port is not None:
            try:
                port.close()
            except (serial.SerialException, OSError):
                pass

    @property
    def is_interface_open(self) -> bool:
        return self._serial is not None and self._serial.is_open

    def wait_for_frame(self, operating_mode: OperatingMode) -> bytearray | None:
        escaped = operating_mode == OperatingMode.ESCAPED_API_MODE
        self._reading = True
        try:
            while True:
                frame = next_api_frame(self._buffer, escaped)
                if frame is not None:
                    return frame
                port = self._serial
                if port is None or not self._reading:
                    return None
                try:
                    data = port.read(max(1, port.in_waiting))
                except (serial.SerialException, OSError, TypeError, AttributeError) as exc:
                    if self._serial is None:
                        return None  # closed under us: digi-xbee is stopping
                    # Not a SerialException: digi-xbee would retry that one forever.
                    self.failure = f"{self._url} stopped working: {exc}"
                    raise CommunicationException(self.failure) from None
                if not data:
                    return None  # timeout; a partial frame stays buffered for the next call
                self._buffer += data
        finally:
            self._reading = False

    def quit_reading(self) -> None:
        self._reading = False
        port = self._serial
        if port is not None:
            try:
                port.cancel_read()
            except (AttributeError, serial.SerialException, OSError):
                pass

    def write_frame(self, frame: bytes) -> None:
        port = self._serial
        if port is None:
            raise CommunicationException(f"{self._url} is not open")
        try:
            with self._write_lock:
                port.write(frame)
        except (serial.SerialException, OSError) as exc:
            self.failure = f"writing to {self._url} failed: {exc}"
            raise CommunicationException(self.failure) from None

    @property
    def timeout(self) -> float:
        return self._timeout_s

    @timeout.setter
    def timeout(self, timeout: float) -> None:
        self._timeout_s = timeout
        if self._serial is not None:
            self._serial.timeout = timeout
