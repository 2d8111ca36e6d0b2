"""A serial line between the host and the glove emulator that can be cut, garbled or rewritten.

The host opens :attr:`SerialLineProxy.port`; bytes are forwarded to and from the glove's UART.
Per direction, an optional rewrite sees every complete glove frame (the COBS bytes between two
0x00 delimiters) and returns the bytes to forward instead. :func:`foreign_glove_rewrites`
makes the real firmware look like one built from another protocol spec, without editing any
generated code.
"""

from __future__ import annotations

import struct
import threading
from dataclasses import replace
from pathlib import Path
from typing import Callable

from swarmtouch import protocol
from swarmtouch_sim.glove.bridge import PtyBridge

Rewrite = Callable[[bytes], bytes | None]
"""Takes one frame's COBS bytes (no delimiters); returns the bytes to forward, or None to drop it."""


def with_schema_hash(encoded: bytes, schema_hash: int) -> bytes:
    """The same frame under another schema hash, with its CRC made valid again.

    Frames that do not decode (garbage) are returned unchanged.
    """
    try:
        raw = protocol.cobs_decode(encoded)
    except protocol.FrameError:
        return encoded
    if len(raw) < protocol.FRAME_OVERHEAD_BYTES:
        return encoded
    body = struct.pack("<I", schema_hash) + raw[4 : -protocol.FRAME_CRC_BYTES]
    return protocol.cobs_encode(body + struct.pack("<H", protocol.crc16(body)))


def foreign_glove_rewrites(foreign_hash: int, firmware: tuple[int, int, int] | None = None) -> tuple[Rewrite, Rewrite]:
    """Rewrites (to_glove, to_host) that make the glove speak schema ``foreign_hash``.

    Towards the glove, frames under this host's hash get a hash the firmware does not know, so
    the real firmware answers them with Identity, as a foreign glove does. Towards the host,
    Identity claims ``foreign_hash`` (and ``firmware``, if given), and every other frame carries
    ``foreign_hash`` in its header.

    With ``foreign_hash == protocol.SCHEMA_HASH`` and a ``firmware`` version, only the version
    changes: a glove on another firmware release of the same protocol.
    """
    not_the_gloves = foreign_hash ^ 0xFFFFFFFF

    def to_glove(encoded: bytes) -> bytes:
        if foreign_hash == protocol.SCHEMA_HASH:
            return encoded
        try:
            frame = protocol.decode_frame(encoded)
        except protocol.FrameError:
            return encoded
        return encoded if frame.schema_hash == protocol.UNIVERSAL_SCHEMA_HASH else with_schema_hash(encoded, not_the_gloves)

    def to_host(encoded: bytes) -> bytes:
        try:
            frame = protocol.decode_frame(encoded)
        except protocol.FrameError:
            return encoded
        if isinstance(frame.message, protocol.Identity):
            identity = replace(frame.message, schema_hash=foreign_hash)
            if firmware is not None:
                identity = replace(identity, fw_major=firmware[0], fw_minor=firmware[1], fw_patch=firmware[2])
            return protocol.encode_frame(identity, frame.seq)[1:-1]
        return encoded if frame.schema_hash == protocol.UNIVERSAL_SCHEMA_HASH else with_schema_hash(encoded, foreign_hash)

    return to_glove, to_host


class _Direction:
    """Forwarding state of one direction."""

    def __init__(self, rewrite: Rewrite | None) -> None:
        self.rewrite = rewrite
        self.pending = bytearray()

    def process(self, data: bytes) -> bytes:
        if self.rewrite is None:
            return data
        out = bytearray()
        self.pending += data
        while True:
            end = self.pending.find(0)
            if end < 0:
                return bytes(out)
            frame = bytes(self.pending[:end])
            del self.pending[: end + 1]
            if frame:
                rewritten = self.rewrite(frame)
                if rewritten is not None:
                    out += rewritten
            out.append(0)


class SerialLineProxy(PtyBridge):
    """Host pty <-> glove emulator UART, with faults.

    Parameters
    ----------
    glove_port : str
        The glove emulator's pty.
    link_path : str or Path, optional
        Stable symlink to the host-facing pty (survives :meth:`unplug` / :meth:`replug`).
    to_glove, to_host : Rewrite, optional
        Frame rewrites per direction (see :func:`foreign_glove_rewrites`).
    """

    def __init__(self, glove_port: str, *, link_path: str | Path | None = None, to_glove: Rewrite | None = None,
                 to_host: Rewrite | None = None) -> None:
        super().__init__(glove_port, link_path)
        self._to_glove = _Direction(to_glove)
        self._to_host = _Direction(to_host)
        self._cut = threading.Event()

    def _workers(self):
        return [(self._host_loop, "proxy-host-rx"), (self._glove_loop, "proxy-glove-rx")]

    def cut(self) -> None:
        """Lose every byte both ways (a broken wire; the port stays open)."""
        self._cut.set()

    def restore(self) -> None:
        self._cut.clear()

    def inject_to_glove(self, data: bytes) -> None:
        """Raw bytes on the glove's UART, between the host's frames."""
        self._write_glove(data)

    def counters(self) -> dict[str, int]:
        return dict(self._counts)

    def _host_loop(self) -> None:
        while not self._stop.is_set():
            data = self._host.read(0.05)
            if not data:
                continue
            if self._cut.is_set():
                self._counts["bytes_cut"] += len(data)
                continue
            self._write_glove(self._to_glove.process(data))

    def _glove_loop(self) -> None:
        while not self._stop.is_set():
            data = self._read_glove(0.05)
            if data is None:
                return
            if not data:
                continue
            if self._cut.is_set():
                self._counts["bytes_cut"] += len(data)
                continue
            out = self._to_host.process(data)
            self._counts["bytes_to_host"] += len(out)
            self._host.write(out)
