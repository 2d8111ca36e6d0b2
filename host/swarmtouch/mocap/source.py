"""The motion-capture source contract, its shared machinery, and the registry of sources by name.

A source is picked by name from a config table, crazyswarm2-style::

    [mocap]
    type = "natnet"          # or "motioncapture", "replay", "rosbag", "synthetic"
    server_ip = "192.168.1.10"

    config = parse_source_config(table)      # validates only: no sockets, no imports of extras
    with create_source(config) as source:    # start(): connect, launch the receive thread
        received = source.latest()           # newest frame + local arrival time, never blocks

The contract is small: ``start()``, ``latest()``, ``wait_for_frame()``, ``add_listener()``,
``stats()``, ``close()``. Every source runs its own receive thread and funnels frames through
:meth:`MocapSource._publish`, which keeps the newest frame, counts drops, reordering and
per-body tracking losses, and calls listeners without ever letting one kill the thread.
"""

from __future__ import annotations

import importlib
import logging
import threading
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, Callable, ClassVar, Mapping

from swarmtouch.mocap.config import MocapConfigError, MocapError, from_mapping
from swarmtouch.mocap.frame import MocapFrame, Received

log = logging.getLogger(__name__)

Listener = Callable[[MocapFrame, float], None]
Clock = Callable[[], float]

# A frame number at or below the newest one is normally a reordered or duplicated datagram and
# is dropped. This many in a row means the stream itself restarted (Motive restarted, a replay
# looped), and the newer-looking old numbers are the new truth.
RESTART_AFTER_OLD_FRAMES = 3


class MocapConnectError(MocapError):
    """A source could not connect; the message says what to check."""


class MocapUnavailableError(MocapError):
    """A source's optional dependency is not installed; the message names the extra to install."""


@dataclass(frozen=True)
class SourceStats:
    """Counters of one source since it started (a snapshot; the source keeps counting).

    Attributes
    ----------
    frames_received : int
        Frames accepted and published.
    frames_dropped : int
        Frames missing from the sequence (gaps in frame numbers): lost upstream or on the network.
    frames_out_of_order : int
        Frames that arrived with a number not newer than the newest one and were discarded.
    stream_restarts : int
        Times the frame numbering started over (server restart, replay loop).
    decode_errors : int
        Packets or frames that could not be decoded.
    listener_errors : int
        Exceptions raised by listeners (caught, logged once per listener, counted).
    foreign_packets : int
        Packets dropped because they did not come from the configured server (natnet).
    tracking_lost_frames : Mapping[str, int]
        Per body seen at least once: frames in which it was missing or not tracked.
    tracking_lost_events : Mapping[str, int]
        Per body: times it went from tracked to not tracked.
    last_arrival_s : float or None
        Local arrival time of the newest frame.
    """

    frames_received: int = 0
    frames_dropped: int = 0
    frames_out_of_order: int = 0
    stream_restarts: int = 0
    decode_errors: int = 0
    listener_errors: int = 0
    foreign_packets: int = 0
    tracking_lost_frames: Mapping[str, int] = field(default_factory=dict)
    tracking_lost_events: Mapping[str, int] = field(default_factory=dict)
    last_arrival_s: float | None = None


class MocapSource(ABC):
    """Base of every motion-capture source.

    Subclasses implement :meth:`_connect` (blocking, raises :class:`MocapConnectError`),
    :meth:`_receive` (the receive loop, returns when ``stop`` is set) and :meth:`_disconnect`,
    and call :meth:`_publish` for every frame. Sources that are driven by the caller instead of
    a thread (a stepped replay) override :meth:`_uses_thread`.

    Parameters
    ----------
    clock : callable, optional
        Returns the local time [s] used to stamp arrivals; ``time.monotonic`` by default. A
        lockstep test may pass its simulated clock.
    """

    kind: ClassVar[str] = ""
    config_class: ClassVar[type]

    def __init__(self, *, clock: Clock = time.monotonic) -> None:
        self._clock = clock
        self._cond = threading.Condition()
        self._latest: Received | None = None
        self._listeners: list[Listener] = []
        self._failed_listeners: set[int] = set()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._started = False
        self._closed = False
        self._error: str | None = None
        self._frames_received = 0
        self._frames_dropped = 0
        self._out_of_order = 0
        self._old_in_a_row = 0
        self._restarts = 0
        self._decode_errors = 0
        self._listener_errors = 0
        self._foreign_packets = 0
        self._tracked: dict[str, bool] = {}
        self._lost_frames: dict[str, int] = {}
        self._lost_events: dict[str, int] = {}

    # ------------------------------------------------------------------ public contract
    def start(self) -> "MocapSource":
        """Connect and start receiving. Blocks until connected or the connect timeout passes.

        Returns
        -------
        MocapSource
            ``self``, so ``source = create_source(cfg).start()`` reads naturally.

        Raises
        ------
        MocapConnectError
            The mocap system did not answer; the message says what to check.
        MocapUnavailableError
            An optional dependency is missing; the message names the extra to install.
        """
        if self._closed:
            raise MocapError(f"{self.describe()}: already closed; create a new source")
        if self._started:
            return self
        self._connect()
        self._started = True
        if self._uses_thread():
            self._thread = threading.Thread(target=self._run, name=f"mocap-{self.kind}", daemon=True)
            self._thread.start()
        return self

    def latest(self) -> Received | None:
        """The newest frame and its local arrival time, or None before the first. Never blocks."""
        return self._latest

    def wait_for_frame(self, timeout_s: float, *, after: Received | None = None) -> Received | None:
        """Wait for a frame newer than ``after`` (default: the newest one now).

        Parameters
        ----------
        timeout_s : float
            Longest wait [s].
        after : Received, optional
            Wait for a frame that arrived after this one.

        Returns
        -------
        Received or None
            None if none came in time (or the source stopped).
        """
        deadline = time.monotonic() + timeout_s
        with self._cond:
            reference = self._latest if after is None else after
            while self._latest is reference or self._latest is None:
                remaining = deadline - time.monotonic()
                if remaining <= 0 or self._stop.is_set():
                    return None
                self._cond.wait(remaining)
            return self._latest

    def add_listener(self, listener: Listener) -> None:
        """Call ``listener(frame, arrival_s)`` for every accepted frame, on the receive thread.

        Listeners must be quick (they delay the next frame); exceptions are caught and counted.
        """
        with self._cond:
            self._listeners = [*self._listeners, listener]

    def remove_listener(self, listener: Listener) -> None:
        """Stop calling ``listener``; unknown listeners are ignored."""
        with self._cond:
            self._listeners = [cb for cb in self._listeners if cb is not listener]

    def stats(self) -> SourceStats:
        """A snapshot of this source's counters."""
        with self._cond:
            latest = self._latest
            return SourceStats(
                frames_received=self._frames_received,
                frames_dropped=self._frames_dropped,
                frames_out_of_order=self._out_of_order,
                stream_restarts=self._restarts,
                decode_errors=self._decode_errors,
                listener_errors=self._listener_errors,
                foreign_packets=self._foreign_packets,
                tracking_lost_frames=dict(self._lost_frames),
                tracking_lost_events=dict(self._lost_events),
                last_arrival_s=None if latest is None else latest.arrival_s,
            )

    @property
    def error(self) -> str | None:
        """Why the receive thread stopped, if it died; None while healthy."""
        return self._error

    @property
    def running(self) -> bool:
        """True between a successful :meth:`start` and :meth:`close`, while no fatal error occurred."""
        return self._started and not self._closed and self._error is None

    def describe(self) -> str:
        """One line for logs and run metadata: the kind of source and where it reads from."""
        return self.kind

    def close(self, timeout_s: float = 2.0) -> None:
        """Stop receiving and release sockets and threads. Idempotent.

        Parameters
        ----------
        timeout_s : float
            How long to wait for the receive thread to end.
        """
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        with self._cond:
            self._cond.notify_all()
        if self._started:
            self._interrupt()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                log.warning("%s: receive thread did not stop within %.1f s", self.describe(), timeout_s)
        if self._started:
            self._disconnect()

    def __enter__(self) -> "MocapSource":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ for subclasses
    @abstractmethod
    def _connect(self) -> None:
        """Open the connection; raise MocapConnectError with what to check."""

    @abstractmethod
    def _receive(self, stop: threading.Event) -> None:
        """Receive frames and :meth:`_publish` them until ``stop`` is set."""

    @abstractmethod
    def _disconnect(self) -> None:
        """Release everything :meth:`_connect` opened."""

    def _uses_thread(self) -> bool:
        return True

    def _interrupt(self) -> None:
        """Unblock a receive loop that might not look at ``stop`` soon (close its sockets)."""

    def _count_decode_error(self) -> None:
        with self._cond:
            self._decode_errors += 1

    def _count_foreign_packet(self) -> None:
        with self._cond:
            self._foreign_packets += 1

    def _run(self) -> None:
        try:
            self._receive(self._stop)
        except Exception as exc:  # the thread must report, not vanish
            self._error = f"{type(exc).__name__}: {exc}"
            log.exception("%s: receive thread stopped", self.describe())
        finally:
            with self._cond:
                self._cond.notify_all()

    def _publish(self, frame: MocapFrame, arrival_s: float | None = None) -> bool:
        """Accept ``frame`` if it is newer than the newest one; update counters; call listeners.

        Parameters
        ----------
        frame : MocapFrame
        arrival_s : float, optional
            Local arrival time; read from the source clock when omitted.

        Returns
        -------
        bool
            False when the frame was discarded as old or duplicated.
        """
        if arrival_s is None:
            arrival_s = self._clock()
        with self._cond:
            latest = self._latest
            if latest is not None:
                newest = latest.frame.frame_number
                if frame.frame_number <= newest:
                    self._old_in_a_row += 1
                    if self._old_in_a_row < RESTART_AFTER_OLD_FRAMES:
                        self._out_of_order += 1
                        return False
                    self._restarts += 1
                else:
                    self._frames_dropped += frame.frame_number - newest - 1
            self._old_in_a_row = 0
            self._frames_received += 1
            self._account_tracking(frame)
            received = Received(frame, arrival_s)
            self._latest = received
            self._cond.notify_all()
            listeners = self._listeners
        for listener in listeners:
            try:
                listener(frame, arrival_s)
            except Exception:
                with self._cond:
                    self._listener_errors += 1
                if id(listener) not in self._failed_listeners:
                    self._failed_listeners.add(id(listener))
                    log.exception("%s: mocap listener %r raised; it stays registered", self.describe(), listener)
        return True

    def _account_tracking(self, frame: MocapFrame) -> None:
        for name, pose in frame.bodies.items():
            if name not in self._tracked:
                self._tracked[name] = False
                self._lost_frames[name] = 0
                self._lost_events[name] = 0
        for name, was_tracked in self._tracked.items():
            pose = frame.bodies.get(name)
            tracked = pose is not None and pose.tracking_valid
            if not tracked:
                self._lost_frames[name] += 1
                if was_tracked:
                    self._lost_events[name] += 1
            self._tracked[name] = tracked


# ---------------------------------------------------------------------- registry
# Modules are imported only when a source of that kind is configured, so an optional
# dependency (libmotioncapture) is needed only by those who use it.
SOURCE_TYPES: Mapping[str, str] = {
    "natnet": "swarmtouch.mocap.natnet_source:NatNetSource",
    "motioncapture": "swarmtouch.mocap.motioncapture_source:MotionCaptureSource",
    "replay": "swarmtouch.mocap.replay_source:ReplaySource",
    "rosbag": "swarmtouch.mocap.rosbag_source:RosbagSource",
    "synthetic": "swarmtouch.mocap.replay_source:SyntheticSource",
}


def source_class(kind: str, *, section: str = "mocap") -> type[MocapSource]:
    """The source class registered as ``kind``.

    Raises
    ------
    MocapConfigError
        If no source has that name.
    """
    target = SOURCE_TYPES.get(kind)
    if target is None:
        raise MocapConfigError(
            f"{section}.type: unknown mocap source {kind!r}; choose one of {', '.join(sorted(SOURCE_TYPES))}"
        )
    module_name, class_name = target.split(":")
    return getattr(importlib.import_module(module_name), class_name)


@dataclass(frozen=True)
class SourceConfig:
    """A validated source choice: its registered name and its own config dataclass."""

    kind: str
    settings: Any


def parse_source_config(table: Mapping[str, Any], *, section: str = "mocap") -> SourceConfig:
    """Validate a ``[mocap]`` table without connecting to anything.

    Parameters
    ----------
    table : Mapping
        Must contain ``type`` (a name in :data:`SOURCE_TYPES`); every other key belongs to that
        source's config dataclass.
    section : str
        The table's name in the config file, for error messages.

    Raises
    ------
    MocapConfigError
        Naming the key and the fix.
    """
    if not isinstance(table, Mapping) or "type" not in table:
        raise MocapConfigError(
            f"{section}.type: missing; add `type = ...`, one of {', '.join(sorted(SOURCE_TYPES))}"
        )
    kind = table["type"]
    cls = source_class(kind, section=section)
    return SourceConfig(kind, from_mapping(cls.config_class, table, section=section, ignore=("type",)))


def create_source(config: SourceConfig, *, clock: Clock = time.monotonic) -> MocapSource:
    """Instantiate (not start) the source ``config`` chose.

    Parameters
    ----------
    config : SourceConfig
        From :func:`parse_source_config`.
    clock : callable, optional
        Local clock for arrival stamps.
    """
    return source_class(config.kind)(config.settings, clock=clock)


def open_source(table: Mapping[str, Any], *, section: str = "mocap", clock: Clock = time.monotonic) -> MocapSource:
    """Validate ``table``, create its source and start it (a shortcut for scripts)."""
    return create_source(parse_source_config(table, section=section), clock=clock).start()
