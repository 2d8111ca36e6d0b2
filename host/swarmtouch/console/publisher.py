"""From the 80 Hz loop to the console server: at most 20 snapshots a second, never waiting.

The runtime calls :meth:`ConsolePublisher.publish` once per tick on its loop thread. Most ticks
it returns at once (rate limit); otherwise it copies the tick's state (:func:`snapshot.capture`)
into a one-slot mailbox that drops the older one: the server thread takes the newest whenever
it can and formats it there, so a slow or absent browser never holds the loop.
"""

from __future__ import annotations

import threading
from typing import Any, Callable

from swarmtouch.console import snapshot

#: Highest snapshot rate [Hz] (issue 13): 1/4 of the loop's ticks.
MAX_RATE_HZ = 20.0

#: The snapshot rate [Hz] the console uses: every 8th tick. The page stays live (drones move on it
#: in steps of at most 15 cm at 1.5 m/s), and a browser on the flying machine draws half as many
#: frames as at 20 Hz: headless Chromium spends ~5 ms of CPU on each snapshot it draws, whatever changed
#: (bench/bench_console_page.py), on the cores the 80 Hz loop needs.
DEFAULT_RATE_HZ = 10.0


class LatestSlot:
    """A one-item queue: :meth:`put` replaces what is there (counting the drop), :meth:`take` empties it.

    Parameters
    ----------
    on_put : callable, optional
        Called (from the putting thread) after each put (tests; the server polls :attr:`put_count`).
    """

    def __init__(self, on_put: Callable[[], None] | None = None) -> None:
        self._lock = threading.Lock()
        self.period_s = 1.0 / DEFAULT_RATE_HZ  # the publisher's: when the server can expect the next
        self._item: Any = None
        self.on_put = on_put
        self.put_count = 0
        self.dropped = 0
        # No wake-up here: setting a threading.Event on each put was a futex wake of the server's
        # thread from the loop's, p50 33 us and p99 330 us of the loop's call in a flight (the woken
        # thread preempts it), most of the capture's cost. The server polls put_count instead
        # (server.FAN_OUT_POLL_S), in the 10 ms the loop sleeps between ticks.

    def put(self, item: Any) -> None:
        with self._lock:
            if self._item is not None:
                self.dropped += 1
            self._item = item
            self.put_count += 1
        if self.on_put is not None:
            self.on_put()

    def take(self) -> Any:
        """The newest item (or None), leaving the slot empty."""
        with self._lock:
            item, self._item = self._item, None
            return item


class Outgoing:
    """A captured tick on its way to the server thread, which calls :meth:`render`."""

    __slots__ = ("capture", "layout", "sent_unix_s")

    def __init__(self, capture: snapshot.Capture, layout: dict[str, Any], sent_unix_s: float) -> None:
        self.capture, self.layout, self.sent_unix_s = capture, layout, sent_unix_s

    def render(self) -> dict[str, Any]:
        """The snapshot with the wall-clock time it left the loop (for the latency bench); the server
        sends :attr:`layout` once to each browser instead of in every snapshot."""
        try:
            snap = self.capture.render()
        except Exception as exc:  # a link torn down mid-render: show it, do not kill the server
            snap = {"type": "error", "t_s": round(self.capture.t_s, 3), "text": f"console snapshot failed: {exc!r}"}
        snap["sent_unix_s"] = self.sent_unix_s
        return snap


class ConsolePublisher:
    """The runtime's per-tick hook that feeds the console.

    Parameters
    ----------
    slot : LatestSlot
        Where snapshots go (the server's).
    rate_hz : float
        Highest snapshot rate [Hz], at most :data:`MAX_RATE_HZ`.
    clock : callable
        Wall-clock source stamped on each snapshot for the latency bench (``time.time``).
    """

    def __init__(self, slot: LatestSlot, rate_hz: float = DEFAULT_RATE_HZ,
                 clock: Callable[[], float] | None = None) -> None:
        import time

        if not 0 < rate_hz <= MAX_RATE_HZ:
            raise ValueError(f"console snapshot rate {rate_hz} Hz: give one in (0, {MAX_RATE_HZ:g}]")
        self.slot = slot
        self.period_s = slot.period_s = 1.0 / rate_hz
        self._clock = clock or time.time
        self._next_s = -1.0
        self.layout: dict[str, Any] | None = None
        self.errors = 0

    def publish(self, runtime: Any, now_s: float, *, force: bool = False) -> None:
        """Offer the runtime's state at run time ``now_s`` [s]; returns at once between snapshots."""
        if not force and now_s < self._next_s:
            return
        # 5 % slack, so every 8th tick of an 80 Hz loop (100 ms, a little early or late) sends: 10 Hz, not 8.9.
        self._next_s = now_s + 0.95 * self.period_s
        try:
            if self.layout is None:
                self.layout = snapshot.static_layout(runtime)
            # force: the runtime's last call, once its loop has ended (the page shows the outcome).
            item = Outgoing(snapshot.capture(runtime, now_s, final=force), self.layout, self._clock())
        except Exception as exc:  # the console must never stop a flight: it shows the error instead
            self.errors += 1
            item = {"type": "error", "t_s": round(now_s, 3), "text": f"console snapshot failed: {exc!r}"}
        self.slot.put(item)
