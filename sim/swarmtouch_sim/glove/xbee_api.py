"""XBee API frames as the module writes and reads them: ``7E len(2) data checksum``.

Written from Digi's frame format, independently of digi-xbee, so the emulator checks the host's
library instead of agreeing with it by construction. API mode 2 escapes 0x7E, 0x7D, 0x11 and
0x13 after the start delimiter as ``7D (byte ^ 0x20)``.
"""

from __future__ import annotations

START = 0x7E
ESCAPE = 0x7D
XON = 0x11
XOFF = 0x13
NEEDS_ESCAPE = frozenset((START, ESCAPE, XON, XOFF))


def checksum(data: bytes) -> int:
    """0xFF minus the low byte of the sum of the frame data."""
    return 0xFF - (sum(data) & 0xFF)


def escape(data: bytes) -> tuple[bytes, int]:
    """API-mode-2 escaping of ``data``; returns the bytes and how many were escaped."""
    out = bytearray()
    count = 0
    for byte in data:
        if byte in NEEDS_ESCAPE:
            out += bytes((ESCAPE, byte ^ 0x20))
            count += 1
        else:
            out.append(byte)
    return bytes(out), count


def encode_frame(data: bytes, escaped: bool) -> tuple[bytes, int]:
    """A complete frame for ``data`` (API identifier + fields); returns it and its escaped-byte count."""
    body = len(data).to_bytes(2, "big") + bytes(data) + bytes((checksum(data),))
    if not escaped:
        return bytes((START,)) + body, 0
    body, count = escape(body)
    return bytes((START,)) + body, count


class FrameReader:
    """Byte stream to frame data, as the module parses its UART.

    Parameters
    ----------
    escaped : bool
        API mode 2.

    Attributes
    ----------
    frames, bad_checksums, cut_short, escaped_bytes, junk_bytes : int
        Counters since creation.
    """

    def __init__(self, escaped: bool) -> None:
        self.escaped = escaped
        self._frame: bytearray | None = None
        self._escape_next = False
        self.frames = 0
        self.bad_checksums = 0
        self.cut_short = 0
        self.escaped_bytes = 0
        self.junk_bytes = 0

    def feed(self, data: bytes) -> list[bytes]:
        """Consume ``data``; return the data of every complete, checksum-valid frame."""
        out: list[bytes] = []
        for byte in data:
            if byte == START and (self.escaped or self._frame is None):
                if self._frame is not None:
                    self.cut_short += 1  # a new delimiter before this frame was complete
                self._frame = bytearray()
                self._escape_next = False
                continue
            if self._frame is None:
                self.junk_bytes += 1
                continue
            if self.escaped and byte == ESCAPE:
                self._escape_next = True
                continue
            if self._escape_next:
                byte ^= 0x20
                self._escape_next = False
                self.escaped_bytes += 1
            self._frame.append(byte)
            frame = self._frame
            if len(frame) >= 2 and len(frame) == 2 + ((frame[0] << 8) | frame[1]) + 1:
                data_bytes = bytes(frame[2:-1])
                self._frame = None
                if checksum(data_bytes) != frame[-1]:
                    self.bad_checksums += 1
                    continue
                self.frames += 1
                out.append(data_bytes)
        return out
