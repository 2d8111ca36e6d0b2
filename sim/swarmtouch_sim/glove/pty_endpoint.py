"""A pty that stands in for a serial device: the host opens its slave, a simulator holds the master.

It can be "unplugged" (the host's reads fail, as when a USB cable is pulled) and "plugged in"
again under the same name: give it a ``link_path`` and it keeps a symlink to the current pty,
as udev keeps ``/dev/serial/by-id/...``.
"""

from __future__ import annotations

import errno
import os
import select
import threading
import termios
import tty
from pathlib import Path


def open_raw(path: str, keep_pending: bool = False) -> int:
    """Open a serial device (a pty slave) raw and non-blocking; returns the fd.

    Bytes already waiting are discarded unless ``keep_pending`` (a glove's boot announcement).
    """
    fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    tty.setraw(fd, termios.TCSANOW if keep_pending else termios.TCSAFLUSH)
    return fd


def write_all(fd: int, data: bytes, timeout_s: float = 1.0) -> int:
    """Write ``data`` to a non-blocking fd, waiting while it is full; returns bytes written."""
    view = memoryview(data)
    written = 0
    while written < len(view):
        try:
            written += os.write(fd, view[written:])
        except BlockingIOError:
            if not select.select([], [fd], [], timeout_s)[1]:
                break  # nobody reads this end: the rest is lost, as on a real line
        except OSError as exc:
            if exc.errno in (errno.EIO, errno.EBADF):
                break
            raise
    return written


class PtyEndpoint:
    """The device side of a fake serial port.

    Parameters
    ----------
    link_path : str or Path, optional
        A symlink kept pointing at the current pty.
    """

    def __init__(self, link_path: str | Path | None = None) -> None:
        self._link = Path(link_path) if link_path is not None else None
        self._lock = threading.Lock()
        self._master: int | None = None
        self._slave: int | None = None
        self._generation = 0
        self._path = ""
        self.bytes_lost = 0

    def open(self) -> "PtyEndpoint":
        """Create the pty (plug the device in)."""
        master, slave = os.openpty()
        tty.setraw(slave)  # a serial device delivers bytes untouched
        os.set_blocking(master, False)
        with self._lock:
            self._master, self._slave = master, slave
            self._generation += 1
            self._path = os.ttyname(slave)
        if self._link is not None:
            tmp = self._link.with_name(self._link.name + ".new")
            tmp.unlink(missing_ok=True)
            tmp.symlink_to(self._path)
            tmp.replace(self._link)
        return self

    @property
    def port(self) -> str:
        """What the host opens: the symlink if there is one, else the pty."""
        return str(self._link) if self._link is not None else self._path

    @property
    def plugged_in(self) -> bool:
        return self._master is not None

    def read(self, timeout_s: float) -> bytes:
        """Bytes the host wrote, waiting up to ``timeout_s``; b"" when none (or unplugged)."""
        with self._lock:
            fd, generation = self._master, self._generation
        if fd is None:
            threading.Event().wait(timeout_s)
            return b""
        try:
            ready = select.select([fd], [], [], timeout_s)[0]
        except (OSError, ValueError):
            return b""  # closed by unplug() meanwhile
        if not ready:
            return b""
        with self._lock:
            if self._master != fd or self._generation != generation:
                return b""  # unplugged (the fd number may already belong to something else)
            try:
                return os.read(fd, 4096)
            except (BlockingIOError, OSError):
                return b""

    def write(self, data: bytes) -> None:
        """Send bytes to the host (lost while unplugged, or when the host stops reading)."""
        with self._lock:
            fd = self._master
            if fd is None:
                self.bytes_lost += len(data)
                return
            self.bytes_lost += len(data) - write_all(fd, data)

    def unplug(self) -> None:
        """Close the pty: the host's next read or write fails; the symlink goes away."""
        with self._lock:
            master, slave = self._master, self._slave
            self._master = self._slave = None
            self._generation += 1
        for fd in (master, slave):
            if fd is not None:
                os.close(fd)
        if self._link is not None:
            self._link.unlink(missing_ok=True)

    def replug(self) -> None:
        """A new pty under the same symlink, as a device plugged in again."""
        if self._master is None:
            self.open()

    def close(self) -> None:
        self.unplug()
