"""A fake Arduino bootloader (STK500v1, as the UNO's optiboot speaks it) on a pty.

avrdude ``-c arduino`` talks to it like to a real UNO: sync, signature, page writes, then reads
every page back to verify. What was flashed is left in ``flash``, so a test can compare it with
the HEX file. Only the serial line is faked; USB, the reset pulse and the real chip are not.
"""

from __future__ import annotations

import os
import select
import threading
import tty

OK, IN_SYNC, EOP = 0x10, 0x14, 0x20
SIGNATURE_ATMEGA328P = bytes((0x1E, 0x95, 0x0F))
FLASH_BYTES = 32 * 1024
# Argument bytes after each command byte (before CRC_EOP); None = until CRC_EOP.
ARGUMENT_BYTES = {0x30: 0, 0x41: 1, 0x42: 20, 0x45: None, 0x50: 0, 0x51: 0, 0x52: 0, 0x55: 2, 0x56: 4, 0x75: 0}


class FakeBootloader:
    """Serve STK500v1 on a pty until closed; ``port`` is the device path to give avrdude."""

    def __init__(self) -> None:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.port = os.ttyname(self._slave)
        self.flash = bytearray(b"\xff" * FLASH_BYTES)
        self.pages_written = 0
        self.commands: list[int] = []
        self._address = 0
        self._buffer = bytearray()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)

    def __enter__(self) -> "FakeBootloader":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=10)
        os.close(self._master)
        os.close(self._slave)

    def _read(self, n: int) -> bytes:
        while len(self._buffer) < n:
            if self._stop.is_set():
                raise EOFError
            ready, _, _ = select.select([self._master], [], [], 0.1)
            if ready:
                try:
                    self._buffer += os.read(self._master, 4096)
                except OSError:  # avrdude closed the port; our own slave fd keeps the pty alive
                    continue
        data, self._buffer = bytes(self._buffer[:n]), self._buffer[n:]
        return data

    def _reply(self, payload: bytes = b"") -> None:
        os.write(self._master, bytes((IN_SYNC,)) + payload + bytes((OK,)))

    def _serve(self) -> None:
        try:
            while True:
                self._command(self._read(1)[0])
        except EOFError:
            return

    def _command(self, cmd: int) -> None:
        if cmd == 0x64 or cmd == 0x74:  # program / read page: length (big-endian), memory type
            hi, lo, memory = self._read(3)
            length = (hi << 8) | lo
            data = self._read(length) if cmd == 0x64 else b""
            if self._read(1)[0] != EOP:
                return
            self.commands.append(cmd)
            if memory != ord("F"):  # EEPROM is not modelled
                self._reply(b"\xff" * length if cmd == 0x74 else b"")
            elif cmd == 0x64:
                self.flash[self._address:self._address + length] = data
                self.pages_written += 1
                self._reply()
            else:
                self._reply(bytes(self.flash[self._address:self._address + length]))
            return
        if cmd not in ARGUMENT_BYTES:
            return  # noise (avrdude drains the line before syncing)
        count = ARGUMENT_BYTES[cmd]
        if count is None:
            args = bytearray()
            while (byte := self._read(1)[0]) != EOP:
                args.append(byte)
        else:
            args = self._read(count)
            if self._read(1)[0] != EOP:
                return
        self.commands.append(cmd)
        if cmd == 0x41:
            self._reply(bytes((0x04,)))  # every parameter, e.g. firmware version 4.4 (optiboot)
        elif cmd == 0x55:
            self._address = 2 * (args[0] | (args[1] << 8))  # word address
            self._reply()
        elif cmd == 0x56:
            self._reply(b"\x00")
        elif cmd == 0x75:
            self._reply(SIGNATURE_ATMEGA328P)
        else:
            self._reply()


def intel_hex_image(text: str) -> dict[int, int]:
    """Address -> byte for the data records of an Intel HEX file."""
    image: dict[int, int] = {}
    base = 0
    for line in text.split():
        record = bytes.fromhex(line[1:])
        count, address, kind, data = record[0], (record[1] << 8) | record[2], record[3], record[4:4 + record[0]]
        if kind == 0:
            image.update({base + address + i: b for i, b in enumerate(data[:count])})
        elif kind == 2:
            base = ((data[0] << 8) | data[1]) << 4
    return image
