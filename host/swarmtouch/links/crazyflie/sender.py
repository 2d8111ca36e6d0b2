"""One sending thread per drone, so that one slow link never delays the others.

cflib's radio driver blocks a sender for up to 2 s when its one-packet queue is full, so the
control loop must never call cflib directly. It posts instead:

* stream packets (setpoints, external positions) are coalesced per kind: if the previous one of
  the same kind has not gone out yet, it is replaced (and counted as superseded) - a stale
  setpoint is worth nothing;
* commands (takeoff, land, notify-stop, ...) are queued in order and never dropped; a stream
  packet posted after a command goes out after it;
* urgent packets (emergency stop) jump the queue and discard everything pending.
"""

from __future__ import annotations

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


class DroneSender:
    """A worker thread that runs the send functions posted for one drone, in order."""

    def __init__(self, name: str) -> None:
        self._queue: deque[_Item] = deque()
        self._pending_stream: dict[str, _Item] = {}
        self._cond = threading.Condition()
        self._closed = False
        self._busy = False
        self.sent: Counter[str] = Counter()
        self.superseded: Counter[str] = Counter()
        self.errors = 0
        self.last_error: str | None = None
        self._thread = threading.Thread(target=self._run, name=f"send-{name}", daemon=True)
        self._thread.start()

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
            self._cond.notify_all()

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
            return self._cond.wait_for(lambda: not self._queue and not self._busy, timeout_s)

    @property
    def backlog(self) -> int:
        """Packets waiting to be sent."""
        with self._cond:
            return len(self._queue)

    def _run(self) -> None:
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._queue or self._closed)
                if not self._queue:
                    return
                item = self._queue.popleft()
                if item.stream and self._pending_stream.get(item.kind) is item:
                    del self._pending_stream[item.kind]
                self._busy = True
            try:
                item.send()
                self.sent[item.kind] += 1
            except Exception as exc:  # noqa: BLE001 - a dead link must not kill the worker
                self.errors += 1
                self.last_error = f"{type(exc).__name__}: {exc}"
                logger.debug("send %s failed: %s", item.kind, exc)
            with self._cond:
                self._busy = False
                self._cond.notify_all()

    def close(self, timeout_s: float = 1.0) -> None:
        """Send what is queued (within ``timeout_s``), then stop the thread."""
        self.flush(timeout_s)
        with self._cond:
            self._closed = True
            self._queue.clear()
            self._cond.notify_all()
        self._thread.join(timeout_s)
