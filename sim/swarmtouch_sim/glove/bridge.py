"""What the XBee emulator and the line proxy share: a pty the host opens, the glove's UART, and
worker threads between them."""

from __future__ import annotations

import collections
import os
import select
import threading
from pathlib import Path
from typing import Callable

from swarmtouch_sim.glove.pty_endpoint import PtyEndpoint, open_raw, write_all


class PtyBridge:
    """Sits between a host-facing pty and the glove emulator's UART.

    Subclasses list their threads in :meth:`_workers` and use :meth:`_read_glove` /
    :meth:`_write_glove` and ``self._host`` (a :class:`PtyEndpoint`).

    Parameters
    ----------
    glove_port : str
        The glove emulator's pty.
    link_path : str or Path, optional
        Stable symlink to the host-facing pty (survives :meth:`unplug` / :meth:`replug`).
    """

    def __init__(self, glove_port: str, link_path: str | Path | None = None) -> None:
        self.glove_port = glove_port
        self._host = PtyEndpoint(link_path)
        self._glove_fd: int | None = None
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._counts: collections.Counter[str] = collections.Counter()

    def _workers(self) -> list[tuple[Callable[[], None], str]]:
        """(target, thread name) of every worker thread."""
        raise NotImplementedError

    @property
    def port(self) -> str:
        """What the host opens."""
        return self._host.port

    def start(self):
        self._host.open()
        self._glove_fd = open_raw(self.glove_port)
        for target, name in self._workers():
            thread = threading.Thread(target=target, name=name, daemon=True)
            thread.start()
            self._threads.append(thread)
        return self

    def close(self) -> None:
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=2.0)
        self._threads.clear()
        self._host.close()
        if self._glove_fd is not None:
            os.close(self._glove_fd)
            self._glove_fd = None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc_info) -> None:
        self.close()

    def unplug(self) -> None:
        """The host's port disappears, as when its USB cable is pulled."""
        self._host.unplug()

    def replug(self) -> None:
        """Plugged in again: a new pty under the same symlink."""
        self._host.replug()

    def attach_glove(self, glove_port: str) -> None:
        """Connect the glove side to another UART (a restarted glove emulator); the host's port stays."""
        new_fd = open_raw(glove_port, keep_pending=True)  # its Boot may already be waiting
        old_fd, self._glove_fd = self._glove_fd, new_fd
        self.glove_port = glove_port
        self._counts["glove_attachments"] += 1
        if old_fd is not None:
            os.close(old_fd)

    def _write_glove(self, data: bytes) -> None:
        fd = self._glove_fd
        if fd is not None and data:
            self._counts["bytes_to_glove"] += write_all(fd, data)

    def _read_glove(self, timeout_s: float) -> bytes | None:
        """What the glove wrote within ``timeout_s`` (b"" if nothing), or None once its UART is gone."""
        fd = self._glove_fd
        if fd is None:
            return None
        try:
            if not select.select([fd], [], [], timeout_s)[0]:
                return b""
            return os.read(fd, 4096)
        except BlockingIOError:
            return b""
        except (OSError, ValueError):
            return b"" if self._glove_fd is not fd else None  # swapped by attach_glove: read the new one
