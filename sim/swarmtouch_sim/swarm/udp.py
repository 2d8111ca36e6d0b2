"""UDP sockets of the simulated swarm: one per drone, served by one thread.

Drone ``i`` listens on ``host:base_port + i`` (CrazySim's convention). Each datagram is one CRTP
packet; the reply goes back to the address the last datagram came from, which is how cflib's
UDP driver (a connected datagram socket) expects it.
"""

from __future__ import annotations

import errno
import logging
import random
import selectors
import socket
import threading
from typing import Callable

logger = logging.getLogger(__name__)

Address = tuple[str, int]


def _bind_block(host: str, base_port: int, count: int) -> list[socket.socket]:
    socks: list[socket.socket] = []
    try:
        for k in range(count):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            socks.append(s)
            s.bind((host, base_port + k))
    except OSError:
        for s in socks:
            s.close()
        raise
    return socks


def bind_drone_sockets(host: str, base_port: int, count: int,
                       attempts: int = 50) -> tuple[int, list[socket.socket]]:
    """Bind ``count`` consecutive UDP ports starting at ``base_port``.

    ``base_port=0`` searches for a free block (for tests running in parallel). Returns the base
    port used and the bound sockets.

    Raises
    ------
    OSError
        When a requested port is taken; the message names it and what to do.
    """
    if base_port:
        try:
            return base_port, _bind_block(host, base_port, count)
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise OSError(exc.errno, f"UDP ports {base_port}..{base_port + count - 1} on {host} "
                              "are not all free (is another simulator or CrazySim running?). "
                              "Stop it or choose another --base-port.") from exc
            raise
    rng = random.Random()
    for _ in range(attempts):
        candidate = rng.randrange(20000, 60000 - count)
        try:
            return candidate, _bind_block(host, candidate, count)
        except OSError:
            continue
    raise OSError(errno.EADDRINUSE, f"found no block of {count} free UDP ports on {host}")


class UdpFrontEnd:
    """Receives datagrams for every drone on one thread and sends replies back."""

    def __init__(self, host: str, base_port: int, count: int,
                 on_datagram: Callable[[int, bytes], list[bytes]]) -> None:
        self.base_port, self._socks = bind_drone_sockets(host, base_port, count)
        self.host = host
        self._on_datagram = on_datagram
        self._peers: list[Address | None] = [None] * count
        self._selector = selectors.DefaultSelector()
        for i, s in enumerate(self._socks):
            s.setblocking(False)
            self._selector.register(s, selectors.EVENT_READ, i)
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._selector.register(self._wake_r, selectors.EVENT_READ, None)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="swarm-sim-udp", daemon=True)
        self.datagrams_in = 0
        self.datagrams_out = 0
        self.send_errors = 0

    def start(self) -> None:
        """Start serving."""
        self._thread.start()

    def has_peer(self, i: int) -> bool:
        """True once drone ``i`` has heard from a client."""
        return self._peers[i] is not None

    def send(self, i: int, datagrams: list[bytes]) -> None:
        """Send datagrams to drone ``i``'s client, if it has one."""
        peer = self._peers[i]
        if peer is None:
            return
        sock = self._socks[i]
        for d in datagrams:
            try:
                sock.sendto(d, peer)
                self.datagrams_out += 1
            except OSError:
                # The client went away (ICMP unreachable) or the buffer is full: like radio loss.
                self.send_errors += 1

    def _run(self) -> None:
        while not self._stop.is_set():
            for key, _ in self._selector.select(timeout=0.5):
                i = key.data
                if i is None:
                    return
                self._drain(i, key.fileobj)

    def _drain(self, i: int, sock: socket.socket) -> None:
        while True:
            try:
                raw, peer = sock.recvfrom(256)
            except BlockingIOError:
                return
            except OSError:
                # ICMP errors from an earlier send surface here on Linux; nothing to do.
                return
            self.datagrams_in += 1
            self._peers[i] = peer
            try:
                replies = self._on_datagram(i, raw)
            except Exception:  # noqa: BLE001 - one bad packet must never stop the simulator
                logger.exception("drone %d: error handling datagram %r", i, raw)
                continue
            if replies:
                self.send(i, replies)

    def close(self) -> None:
        """Stop the thread and close every socket."""
        self._stop.set()
        try:
            self._wake_w.send(b"x")
        except OSError:
            pass
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self._selector.close()
        for s in self._socks + [self._wake_r, self._wake_w]:
            s.close()
