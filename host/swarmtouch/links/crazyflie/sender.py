"""Sending threads between the control loop and cflib, so a slow link never delays the others.

cflib's radio driver blocks a sender for up to 2 s when a link's one-packet queue is full, so
the control loop never calls cflib itself; it posts to a per-drone :class:`DroneSender`:

* stream packets (setpoints, external positions) are coalesced per kind: if the previous one of
  the same kind has not gone out yet it is replaced (and counted as superseded) - a stale
  setpoint is worth nothing;
* commands (takeoff, land, notify-stop, ...) are queued in order and never dropped; a stream
  packet posted after a command goes out after it;
* urgent packets (emergency stop) jump the queue and discard everything pending.

A :class:`SendWorker` thread drains one or more senders, one packet from each in turn. Radio
links get a worker each (isolation from a stuck link); UDP sends never block, so all UDP drones
share one worker, which costs one thread wake-up per tick instead of one per drone.
"""

from __future__ import annotations

import contextlib
import logging
import threading
from collections import Counter, deque
from dataclasses import dataclass
from typing import Callable

logger = logging.getLogger(__name__)

Send = Callable[[], None]


@dataclass
class _Item:
    kind: str
    send: Send
    stream: bool


class SendWorker:
    """A thread that sends the packets posted to its senders, round-robin."""

    def __init__(self, name: str) -> None:
        self.cond = threading.Condition()
        self._senders: list[DroneSender] = []
        self._closed = False
        self._held = 0  # batch() depth: posts inside wake the thread once, at the end
        self._thread = threading.Thread(target=self._run, name=f"send-{name}", daemon=True)
        self._thread.start()

    def attach(self, sender: "DroneSender") -> None:
        """Serve ``sender`` from now on."""
        with self.cond:
            self._senders.append(sender)

    @contextlib.contextmanager
    def batch(self):
        """Posts inside the block wake the thread once, when it ends (one wake-up per tick, not
        one per drone and kind: with 12 drones that is 24 fewer GIL hand-overs a tick)."""
        with self.cond:
            self._held += 1
        try:
            yield
        finally:
            with self.cond:
                self._held -= 1
                if not self._held:
                    self.cond.notify_all()

    def wake(self) -> None:
        """Tell the thread there is work (deferred inside :meth:`batch`); call with ``cond`` held."""
        if not self._held:
            self.cond.notify_all()

    def _pending(self) -> bool:
        return any(s._queue for s in self._senders)

    def _run(self) -> None:
        while True:
            with self.cond:
                self.cond.wait_for(lambda: self._closed or self._pending())
                if self._closed:
                    return
                batch = [(s, s._take()) for s in self._senders if s._queue]
            for sender, item in batch:
                sender._send(item)
            with self.cond:
                for sender, _ in batch:
                    sender._in_flight = False
                self.cond.notify_all()

    def close(self, timeout_s: float = 1.0) -> None:
        """Stop the thread (after what is queued, within ``timeout_s``)."""
        with self.cond:
            self.cond.wait_for(lambda: not self._pending(), timeout_s)
            self._closed = True
            self.cond.notify_all()
        self._thread.join(timeout_s)


class DroneSender:
    """The send queue of one drone, served by a :class:`SendWorker`."""

    def __init__(self, worker: SendWorker) -> None:
        self._worker = worker
        self._cond = worker.cond
        self._queue: deque[_Item] = deque()
        self._pending_stream: dict[str, _Item] = {}
        self._in_flight = False
        self._closed = False
        self.sent: Counter[str] = Counter()
        self.superseded: Counter[str] = Counter()
        self.errors = 0
        self.last_error: str | None = None
        worker.attach(self)

    def post_stream(self, kind: str, send: Send) -> None:
        """Queue a stream packet, replacing an unsent one of the same kind."""
        with self._cond:
            if self._closed:
                return
            item = self._pending_stream.get(kind)
            if item is not None:
                item.send = send
                self.superseded[kind] += 1
                return
            item = _Item(kind, send, True)
            self._pending_stream[kind] = item
            self._queue.append(item)
            self._worker.wake()

    def post_command(self, kind: str, send: Send) -> None:
        """Queue a command; it is sent after everything posted before it."""
        with self._cond:
            if self._closed:
                return
            self._queue.append(_Item(kind, send, False))
            self._pending_stream.clear()
            self._cond.notify_all()

    def post_urgent(self, kind: str, send: Send) -> None:
        """Discard everything pending and send this next."""
        with self._cond:
            if self._closed:
                return
            self.superseded["discarded"] += len(self._queue)
            self._queue.clear()
            self._pending_stream.clear()
            self._queue.append(_Item(kind, send, False))
            self._cond.notify_all()

    def flush(self, timeout_s: float) -> bool:
        """Wait until everything posted so far has been sent; False on timeout."""
        with self._cond:
            return self._cond.wait_for(lambda: not self._queue and not self._in_flight, timeout_s)

    @property
    def backlog(self) -> int:
        """Packets waiting to be sent."""
        with self._cond:
            return len(self._queue)

    def _take(self) -> _Item:
        item = self._queue.popleft()
        if item.stream and self._pending_stream.get(item.kind) is item:
            del self._pending_stream[item.kind]
        self._in_flight = True
        return item

    def _send(self, item: _Item) -> None:
        try:
            item.send()
            self.sent[item.kind] += 1
        except Exception as exc:  # noqa: BLE001 - a dead link must not kill the worker
            self.errors += 1
            self.last_error = f"{type(exc).__name__}: {exc}"
            logger.debug("send %s failed: %s", item.kind, exc)

    def close(self, timeout_s: float = 1.0) -> None:
        """Send what is queued (within ``timeout_s``), then accept nothing more."""
        self.flush(timeout_s)
        with self._cond:
            self._closed = True
            self._queue.clear()
            self._pending_stream.clear()


def worker_key(uri: str, index: int) -> str:
    """Which worker serves a drone: all UDP drones share one, any other link gets its own."""
    return "udp" if uri.startswith("udp://") else f"link{index}"
