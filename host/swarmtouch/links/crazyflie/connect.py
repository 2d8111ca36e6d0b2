"""Open cflib links to many drones in parallel, with the timeout cflib does not have.

cflib's ``Crazyflie.open_link`` is asynchronous: it reports progress through callbacks
(``link_established`` on the first answer, ``connected`` once the TOCs are in,
``fully_connected`` once every parameter value is read) and ``connection_failed`` on a driver
error. Over UDP a lost reply stalls that sequence for ever (no retries), so this module waits
on the callbacks with a deadline and says, per drone, how far it got.
"""

from __future__ import annotations

import socket
import threading
import time
from dataclasses import dataclass
from typing import Callable, Sequence

from cflib.crazyflie import Crazyflie

PHASE_CONNECTED = "fully_connected"
PHASE_FAILED = "connect_failed"
PHASE_NO_REPLY = "no_reply"
PHASE_TOC_STALLED = "toc_download_stalled"
PHASE_PARAMS_STALLED = "param_download_stalled"


@dataclass(frozen=True)
class DroneConnectResult:
    """How one drone's connection ended."""

    index: int
    uri: str
    phase: str
    message: str
    elapsed_s: float

    @property
    def ok(self) -> bool:
        """True when the drone reached ``fully_connected``."""
        return self.phase == PHASE_CONNECTED


@dataclass(frozen=True)
class ConnectReport:
    """The outcome of connecting a swarm: one result per URI, in URI order."""

    results: tuple[DroneConnectResult, ...]
    elapsed_s: float

    @property
    def connected(self) -> tuple[int, ...]:
        """Indices of drones that connected."""
        return tuple(r.index for r in self.results if r.ok)

    @property
    def missing(self) -> tuple[int, ...]:
        """Indices of drones that did not."""
        return tuple(r.index for r in self.results if not r.ok)

    def summary(self) -> str:
        """Human-readable lines: counts, then one line per drone that did not connect."""
        lines = [f"{len(self.connected)}/{len(self.results)} drones connected in "
                 f"{self.elapsed_s:.2f} s"]
        lines += [f"  drone {r.index} ({r.uri}): {r.message}" for r in self.results if not r.ok]
        return "\n".join(lines)


class _Progress:
    """Connection progress of one drone, fed by cflib callbacks (from cflib's threads)."""

    def __init__(self, cf: Crazyflie) -> None:
        self.done = threading.Event()
        self.link_up = False
        self.tocs_in = False
        self.failure: str | None = None
        self.finished_at = 0.0
        cf.link_established.add_callback(self._on_link)
        cf.connected.add_callback(self._on_tocs)
        cf.fully_connected.add_callback(self._on_full)
        cf.connection_failed.add_callback(self._on_failed)

    def _on_link(self, _uri: str) -> None:
        self.link_up = True

    def _on_tocs(self, _uri: str) -> None:
        self.tocs_in = True

    def _on_full(self, _uri: str) -> None:
        self.finished_at = time.monotonic()
        self.done.set()

    def _on_failed(self, _uri: str, message: str) -> None:
        # cflib's messages are "what; Exception: why" followed by a traceback: keep the first two.
        head = str(message).strip().split("\n\n")[0] if message else "unknown error"
        self.failure = "; ".join(line.strip() for line in head.splitlines() if line.strip())
        self.finished_at = time.monotonic()
        self.done.set()


def _explain(uri: str, progress: _Progress, timeout_s: float) -> tuple[str, str]:
    if progress.failure is not None:
        hint = ""
        if "refused" in progress.failure.lower() or "Errno 111" in progress.failure:
            hint = " (nothing listens on that port: is the simulator or CrazySim running?)"
        return PHASE_FAILED, f"connection failed: {progress.failure}{hint}"
    if not progress.link_up:
        return PHASE_NO_REPLY, (f"no reply within {timeout_s:.1f} s; check that the drone is on "
                                "and the URI (radio channel/address, or UDP host:port) is right")
    if not progress.tocs_in:
        return PHASE_TOC_STALLED, (f"answered, but the log/parameter TOC download stalled for "
                                   f"{timeout_s:.1f} s (a lost reply: cflib does not retry); "
                                   "try again, or move closer / change radio channel")
    return PHASE_PARAMS_STALLED, (f"TOCs downloaded, but reading parameter values stalled for "
                                  f"{timeout_s:.1f} s (a lost reply); try again")


def close_quietly(cfs: Sequence[Crazyflie], timeout_s: float = 3.0) -> None:
    """Close links in parallel; links that hang are abandoned after ``timeout_s``."""
    threads = close_in_background(cfs)
    deadline = time.monotonic() + timeout_s
    for t in threads:
        t.join(max(deadline - time.monotonic(), 0.0))


def close_in_background(cfs: Sequence[Crazyflie]) -> list[threading.Thread]:
    """Start closing links on daemon threads and return at once (the threads, to join later).

    cflib's ``close_link`` on a UDP link takes about 1.9 s (it joins the driver's receive
    thread and its own packet handler, 1 s timeout each; ``_wake_udp_readers`` cuts that to
    milliseconds, but a radio link still takes it): nobody should wait for that before hearing
    that the drone is missing.
    """
    threads = [threading.Thread(target=_close_one, args=(cf,), daemon=True,
                                name=f"cf-close-{k}") for k, cf in enumerate(cfs)]
    for t in threads:
        t.start()
    return threads


def _close_one(cf: Crazyflie) -> None:
    try:
        # Stop cflib's ping thread first: if it sends while the UDP socket closes, cflib's
        # error path tries to join that thread from itself and dies with a traceback.
        cf.link_statistics.stop()
        _wake_udp_readers(cf)
        cf.close_link()
    except Exception:  # noqa: BLE001 - a link that is already broken may fail to close
        pass


def _wake_udp_readers(cf: Crazyflie) -> None:
    """Let ``close_link`` of a UDP link return in milliseconds instead of about 1.9 s.

    ``close_link`` joins two threads that each look at their stop flag only between blocking
    reads with a 1 s timeout: the UDP driver's ``_UdpReceiveThread`` (``socket.recv``) and the
    ``Crazyflie``'s packet handler (``in_queue.get(True, 1)``). Set both flags, then wake both
    reads: the handler with a ``None`` in its queue (it skips it, as a timeout), the receiver by
    shutting the socket's read side. Python waits for a socket with a timeout by polling a
    non-blocking descriptor, and Linux answers a non-blocking ``recv`` after ``SHUT_RD`` with
    EAGAIN, so the poll would spin until the timeout; a blocking descriptor returns b''
    (an empty datagram, which the receiver drops). Sending is unaffected, so ``close_link``'s
    last zero setpoint still goes out. Other drivers (the radio) are left to cflib.
    """
    from cflib.crtp.udpdriver import UdpDriver

    link = cf.link
    receiver = getattr(link, "_thread", None)
    sock = getattr(link, "socket", None)
    if not isinstance(link, UdpDriver) or sock is None or not hasattr(receiver, "_sp"):
        return
    cf.incoming.stop()
    link.in_queue.put(None)
    receiver._sp = True
    sock.settimeout(None)
    try:
        sock.shutdown(socket.SHUT_RD)
    except OSError:  # never connected: the receiver's own timeout ends it
        pass


def connect_all(uris: Sequence[str], timeout_s: float, make_crazyflie: Callable[[], Crazyflie],
                *, abort_on_missing: bool,
                closers: list[threading.Thread] | None = None,
                ) -> tuple[list[Crazyflie | None], ConnectReport]:
    """Connect every URI in parallel and wait at most ``timeout_s`` for all of them.

    With ``abort_on_missing``, one missing drone closes every link. Links are closed in the
    background, so this returns within ``timeout_s`` plus a few milliseconds; the closing
    threads are appended to ``closers`` (when given) for the caller to join later.

    Returns
    -------
    crazyflies, report
        One entry per URI: the fully connected ``Crazyflie``, or None (its link is being
        closed). ``report.elapsed_s`` is the time until this returns.
    """
    start = time.monotonic()
    cfs = [make_crazyflie() for _ in uris]
    progress = [_Progress(cf) for cf in cfs]
    openers = [threading.Thread(target=_open_one, args=(cf, uri, p), daemon=True,
                                name=f"cf-open-{k}")
               for k, (cf, uri, p) in enumerate(zip(cfs, uris, progress))]
    for t in openers:
        t.start()
    deadline = start + timeout_s
    for p in progress:
        p.done.wait(max(deadline - time.monotonic(), 0.0))

    results, kept, to_close = [], [], []
    for k, (uri, cf, p) in enumerate(zip(uris, cfs, progress)):
        if p.done.is_set() and p.failure is None:
            results.append(DroneConnectResult(k, uri, PHASE_CONNECTED, "connected",
                                              p.finished_at - start))
            kept.append(cf)
            continue
        phase, message = _explain(uri, p, timeout_s)
        elapsed = (p.finished_at or time.monotonic()) - start
        results.append(DroneConnectResult(k, uri, phase, message, elapsed))
        kept.append(None)
        to_close.append(cf)
    if abort_on_missing and to_close:
        to_close += [c for c in kept if c is not None]
        kept = [None] * len(kept)
    threads = close_in_background(to_close)
    if closers is not None:
        closers.extend(threads)
    return kept, ConnectReport(tuple(results), time.monotonic() - start)


def _open_one(cf: Crazyflie, uri: str, progress: _Progress) -> None:
    try:
        cf.open_link(uri)
    except Exception as exc:  # noqa: BLE001 - report any driver error as a failed connection
        progress._on_failed(uri, f"{type(exc).__name__}: {exc}")
