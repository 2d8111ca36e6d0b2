"""The host's link to the vibrotactile glove: commands that never block the control loop.

::

    config = parse_glove_config({"transport": "serial", "port": "/dev/ttyACM0"})
    with GloveLink(config, on_event=print, on_link_lost=warn, on_link_restored=ok) as link:
        link.connect()                        # checks the glove's protocol; raises with the fix
        handle = link.play("EI", repeat=1)    # returns at once; the worker thread sends it
        result = handle.wait(0.5)             # optional: Ack, Nack(reason), timeout, link down...
        status = link.status()                # queries block, with a timeout

The protocol itself (stop-and-wait commands with retries, heartbeats, probes, losing and
restoring the link, glove restarts) is :class:`~swarmtouch.links.glove.session.GloveSession`, a
pure core stepped by the clock. This module is its shell: one worker thread owns the session
and the transport (it is the only sender), and everything else reaches it through one inbox
(commands from callers, bytes and failures from the transport's reader). User callbacks run on
their own thread, so a slow callback never delays the radio.
"""

from __future__ import annotations

import logging
import queue
import random
import threading
import time
from dataclasses import dataclass
from typing import Callable, Sequence

from swarmtouch import protocol
from swarmtouch.links.glove.commands import CommandHandle, CommandResult, Outcome
from swarmtouch.links.glove.config import GloveLinkConfig
from swarmtouch.links.glove.counters import LinkCounters
from swarmtouch.links.glove.patterns import custom_pattern_id, pattern_id
from swarmtouch.links.glove.session import GloveSession
from swarmtouch.links.glove.session_types import (Cancel, CloseTransport, ConnectFailed, Connected, Finished,
                                                  GloveEvent, GloveProtocolMismatch, GloveRestarted, LinkLost,
                                                  LinkRestored, LinkState, Output, ReopenTransport, Send, SupplyLow,
                                                  Upload, firmware_version, mismatch_message)
from swarmtouch.links.glove.transports import (GloveConnectError, GloveLinkError, GloveTransport, Received,
                                               TransportError, TransportFailed, Wake, create_transport)
from swarmtouch.protocol import Calibration, DefinePattern, Event, GetCalibration, GetStatus, Identity, Ping
from swarmtouch.protocol import Play, SetCalibration, Status, Step, Stop, TestMotor

log = logging.getLogger(__name__)

__all__ = [
    "GloveLink",
    "GloveLinkError",
    "GloveConnectError",
    "GloveProtocolMismatch",
    "GloveQueryError",
    "LinkCounters",
    "LinkState",
    "CommandHandle",
    "CommandResult",
    "Outcome",
    "mismatch_message",
]

TransportFactory = Callable[..., GloveTransport]


class GloveQueryError(GloveLinkError):
    """A query got no answer (timeout, link lost, link closed).

    Attributes
    ----------
    result : CommandResult
    """

    def __init__(self, message: str, result: CommandResult) -> None:
        super().__init__(message)
        self.result = result


@dataclass(frozen=True)
class _Submit:
    message: object
    handle: CommandHandle


@dataclass(frozen=True)
class _CloseRequest:
    pass


class GloveLink:
    """The glove, reached over the configured transport.

    Parameters
    ----------
    config : GloveLinkConfig
    on_event : callable, optional
        ``on_event(event: protocol.Event)`` for every Event frame (STARTED, FINISHED, ...).
    on_link_lost : callable, optional
        ``on_link_lost(reason: str)`` when the link is lost (the glove's watchdog will stop its
        motors within ``WATCHDOG_TIMEOUT_MS`` if it has not already).
    on_link_restored : callable, optional
        ``on_link_restored(identity: protocol.Identity)`` when it is back, and when the glove
        announces that it restarted with Boot (custom patterns and unsaved calibration are then
        gone; an Identity nobody asked for is only the glove's answer to a foreign-schema frame).
        Patterns are not replayed: the caller decides what the glove should play now. The
        config's ``custom_patterns`` are defined again before any command queued after it.
    on_restarted : callable, optional
        ``on_restarted(identity: protocol.Identity)`` when the glove announces a restart with
        Boot (a brown-out, its reset button), called instead of ``on_link_restored`` for it, so
        a caller can tell a restart from a link coming back.
    on_supply_low : callable, optional
        ``on_supply_low(supply_mv: int)`` when the glove's measured supply falls below
        ``config.supply_warning_mv`` (once per dip, see :mod:`swarmtouch.links.glove.supply`).
    transport_factory : callable, optional
        ``factory(transport_config, post) -> GloveTransport``; :func:`create_transport` by default.

    Notes
    -----
    Callbacks run on the link's callback thread, one at a time; exceptions are logged and counted.
    """

    def __init__(self, config: GloveLinkConfig, *, on_event: Callable[[Event], None] | None = None,
                 on_link_lost: Callable[[str], None] | None = None,
                 on_link_restored: Callable[[Identity], None] | None = None,
                 on_restarted: Callable[[Identity], None] | None = None,
                 on_supply_low: Callable[[int], None] | None = None,
                 transport_factory: TransportFactory = create_transport) -> None:
        self.config = config
        self._on_event = on_event
        self._on_link_lost = on_link_lost
        self._on_link_restored = on_link_restored
        self._on_restarted = on_restarted
        self._on_supply_low = on_supply_low
        self._transport_factory = transport_factory
        self._inbox: queue.SimpleQueue = queue.SimpleQueue()
        self._callbacks: queue.SimpleQueue = queue.SimpleQueue()
        self._uploads: queue.SimpleQueue = queue.SimpleQueue()  # results of the custom patterns defined at connect
        # Nonces differ between sessions, so a Pong from an earlier one never matches.
        self._session = GloveSession(config, nonce=random.Random().getrandbits(31))
        self._closed = False
        self._transport: GloveTransport | None = None
        self._worker: threading.Thread | None = None
        self._callback_thread: threading.Thread | None = None
        self._started: Output | None = None
        self._connected = threading.Event()
        self._connect_error: GloveConnectError | None = None

    # ------------------------------------------------------------------ public API

    @property
    def state(self) -> LinkState:
        """Where the link is (read from any thread)."""
        return LinkState.CLOSED if self._closed else self._session.state

    @property
    def is_up(self) -> bool:
        return self.state is LinkState.UP

    @property
    def identity(self) -> Identity | None:
        """What the glove said it is at the last (re)connect."""
        return self._session.identity

    @property
    def transport(self) -> GloveTransport | None:
        return self._transport

    def connect(self, timeout_s: float | None = None) -> Identity:
        """Open the transport, check the glove's protocol and start the link.

        Parameters
        ----------
        timeout_s : float, optional
            How long to wait for the glove; ``config.connect_timeout_ms`` by default.

        Returns
        -------
        Identity
            The glove's schema hash and firmware version.

        Raises
        ------
        GloveProtocolMismatch
            The glove speaks another protocol ("... run `make flash`").
        GloveConnectError
            The port cannot be opened, or the glove does not answer; says what to check.
        """
        if self.state is not LinkState.IDLE:
            raise GloveLinkError(f"connect() was already called (the link is {self.state.value}); make a new GloveLink")
        timeout_s = self.config.connect_timeout_ms / 1000.0 if timeout_s is None else timeout_s
        self._transport = transport = self._transport_factory(self.config.transport, self._inbox.put)
        transport.open()
        self._session.where, self._session.hint = transport.describe(), transport.no_answer_hint()
        self._started = self._session.start(time.monotonic(), timeout_s)  # the worker sends it
        self._callback_thread = threading.Thread(target=self._callback_loop, name="glove-link-callbacks", daemon=True)
        self._callback_thread.start()
        self._worker = threading.Thread(target=self._run, name="glove-link", daemon=True)
        self._worker.start()
        self._connected.wait(timeout_s + 1.0)
        error = self._connect_error
        if error is None and self.state is not LinkState.UP:
            error = GloveConnectError(f"no answer from the glove through {transport.describe()}")
        if error is not None:
            self._shutdown()
            raise error
        identity = self._session.identity
        assert identity is not None
        try:
            self._await_uploads()
        except GloveLinkError as exc:
            self._shutdown()
            raise GloveConnectError(f"{exc}: fix the pattern file named by `patterns` in the glove config") from None
        if (identity.fw_major, identity.fw_minor, identity.fw_patch) != protocol.FIRMWARE_VERSION:
            log.warning("glove firmware %s, this host ships %s (same protocol, so it works): `make flash` updates it",
                        firmware_version(identity), ".".join(map(str, protocol.FIRMWARE_VERSION)))
        log.info("glove connected through %s: firmware %s, protocol 0x%08X", transport.describe(),
                 firmware_version(identity), identity.schema_hash)
        return identity

    def play(self, pattern: str | int, repeat: int = 1, priority: int = 0) -> CommandHandle:
        """Play a built-in (``"EI"``) or custom (``"custom0"``, id 32+) pattern. Never blocks.

        Parameters
        ----------
        pattern : str or int
            Name or id (see :func:`pattern_id`).
        repeat : int
            Times to play; 0 loops until stopped or preempted.
        priority : int
            0..255; a pattern of lower priority than the playing one is refused (Nack LOWER_PRIORITY).

        Raises
        ------
        ValueError, TypeError
            On arguments out of range (before anything is queued).
        """
        return self._command(Play(pattern_id(pattern), repeat, priority))

    def stop(self) -> CommandHandle:
        """Stop whatever plays, whatever its priority, and turn every motor off. Never blocks."""
        return self._command(Stop())

    def define_pattern(self, slot: int, steps: Sequence[Step]) -> CommandHandle:
        """Store a custom pattern in RAM slot ``slot`` (lost at power-off); play it as ``custom_pattern_id(slot)``."""
        custom_pattern_id(slot)
        return self._command(DefinePattern(slot, tuple(steps)))

    def test_motor(self, motor: int, duty: int, duration_ms: int, priority: int = 255) -> CommandHandle:
        """Drive motor ``motor`` (finger - 1) at raw PWM ``duty`` for ``duration_ms`` (calibration)."""
        return self._command(TestMotor(motor, duty, duration_ms, priority))

    def set_calibration(self, duty: Sequence[int], kick_ms: int = 0, save: bool = False) -> CommandHandle:
        """Set every motor's duty per level (motor-major, ``duty[motor * 3 + level - 1]``), optionally saved to EEPROM."""
        return self._command(SetCalibration(tuple(duty), kick_ms, 1 if save else 0))

    def status(self, timeout_s: float | None = None) -> Status:
        """The glove's Status (firmware, what plays, its frame counters). Blocks up to ``timeout_s``."""
        return self._query(GetStatus(), timeout_s)

    def get_calibration(self, timeout_s: float | None = None) -> Calibration:
        """The glove's current duties and kick. Blocks up to ``timeout_s``."""
        return self._query(GetCalibration(), timeout_s)

    def ping(self, timeout_s: float | None = None, nonce: int | None = None) -> float:
        """Round trip to the glove [s]. Blocks up to ``timeout_s``.

        ``nonce`` (u32) is echoed by the glove; a fresh one by default.
        """
        start = time.monotonic()
        self._query(Ping(self._session.next_nonce() if nonce is None else nonce), timeout_s)
        return time.monotonic() - start

    @property
    def supply_mv(self) -> int | None:
        """The glove's supply [mV] in the last Status seen (None before any, 0 = not measured yet)."""
        return self._session.supply.last_mv

    @property
    def supply_low(self) -> bool:
        """Whether the last Status reported a supply below ``config.supply_warning_mv``."""
        return self._session.supply.low

    def counters(self) -> LinkCounters:
        """A snapshot of the link's counters (any thread)."""
        transport = self._transport
        return self._session.stats.snapshot(transport.counters() if transport is not None else {})

    def close(self, timeout_s: float = 1.0) -> None:
        """Stop the glove's motors (if the link is up), then stop the threads and close the port."""
        if self.state is LinkState.UP:
            result = self.stop().wait(timeout_s)
            if result is None or not result.ok:
                log.warning("could not stop the glove's motors before closing (%s); its watchdog stops them within "
                            "%d ms", result.detail if result else "no answer", protocol.WATCHDOG_TIMEOUT_MS)
        self._shutdown(timeout_s)

    def __enter__(self) -> "GloveLink":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    # ------------------------------------------------------------------ caller side

    def _command(self, message: object) -> CommandHandle:
        protocol.encode_payload(message)  # bad arguments raise here, in the caller, before anything is queued
        handle = CommandHandle(message)
        state = self.state
        if state in (LinkState.IDLE, LinkState.CLOSED):
            handle._complete(Outcome.CLOSED, detail=f"the link is {state.value}: call connect() first")
            return handle
        self._inbox.put(_Submit(message, handle))
        return handle

    def _query(self, message: object, timeout_s: float | None):
        handle = self._command(message)
        if timeout_s is None:
            timeout_s = self._patience_s()
        result = handle.wait(timeout_s)
        if result is None:
            raise GloveQueryError(f"{type(message).__name__}: no answer within {timeout_s:.2f} s",
                                  CommandResult(Outcome.TIMED_OUT, message))
        if not result.ok:
            raise GloveQueryError(f"{type(message).__name__} failed: {result.detail or result.outcome.value}", result)
        return result.reply

    def _patience_s(self) -> float:
        """How long a caller waits for one command: every attempt, and half a second of slack."""
        cfg = self.config
        return cfg.reply_timeout_ms * (cfg.command_retries + 1) / 1000.0 + 0.5

    def _await_uploads(self) -> None:
        """Wait for the custom patterns defined at connect; raises GloveLinkError naming a refused one."""
        for _ in self.config.custom_patterns:
            try:
                pattern, result = self._uploads.get(timeout=self._patience_s())
            except queue.Empty:
                raise GloveLinkError("the glove did not answer the definition of its custom patterns") from None
            if not result.ok:
                raise GloveLinkError(f"the glove did not take custom pattern {pattern.name!r} for slot {pattern.slot}: "
                                     f"{result.detail or result.outcome.value}")

    def _shutdown(self, timeout_s: float = 1.0) -> None:
        worker = self._worker
        if worker is not None and worker.is_alive():
            self._inbox.put(_CloseRequest())
            if worker is not threading.current_thread():
                worker.join(timeout_s + 1.0)
        elif self._transport is not None:
            self._transport.close()
        self._closed = True
        callbacks = self._callback_thread
        if callbacks is not None and callbacks.is_alive():
            self._callbacks.put(None)
            if callbacks is not threading.current_thread():
                callbacks.join(timeout_s)

    # ------------------------------------------------------------------ callbacks thread

    def _callback_loop(self) -> None:
        while True:
            item = self._callbacks.get()
            if item is None:
                return
            function, args = item
            try:
                function(*args)
            except Exception:  # a user callback must never kill the link
                self._session.stats.add("callback_errors")
                log.exception("glove link callback %s raised", getattr(function, "__name__", function))

    def _notify(self, function: Callable | None, *args) -> None:
        if function is not None:
            self._callbacks.put((function, args))

    # ------------------------------------------------------------------ worker thread

    def _run(self) -> None:
        session = self._session
        try:
            started, self._started = self._started, None
            if started is not None:
                self._perform(started)
            while session.state is not LinkState.CLOSED:
                now = time.monotonic()
                try:
                    item = self._inbox.get(timeout=max(0.0, self._next_deadline_s(now) - now))
                except queue.Empty:
                    item = None
                while item is not None:
                    self._handle(item)
                    try:
                        item = self._inbox.get_nowait()
                    except queue.Empty:
                        item = None
                if session.state is not LinkState.CLOSED:
                    self._service(time.monotonic())
        except Exception as exc:  # a bug here must not leave the caller waiting forever
            log.exception("glove link worker failed")
            self._connect_error = self._connect_error or GloveConnectError(f"the glove link failed: {exc}")
            self._perform(session.close(f"the glove link failed: {exc}"))
        finally:
            self._connected.set()

    def _handle(self, item: object) -> None:
        session = self._session
        if isinstance(item, Received):
            self._perform(session.receive(item.data, item.t_s))
        elif isinstance(item, _Submit):
            self._perform(session.submit(item.message, item.handle, time.monotonic()))
        elif isinstance(item, TransportFailed):
            self._perform(session.transport_failed(item.reason, time.monotonic()))
        elif isinstance(item, _CloseRequest):
            self._perform(session.close("the link was closed"))
        elif not isinstance(item, Wake):
            log.error("glove link: unexpected inbox item %r", item)

    def _service(self, now: float) -> None:
        """Poll the transport's delivery bookkeeping, then let the session do what is due at ``now``."""
        transport = self._transport
        if transport is not None and self._session.transport_ok:
            try:
                reports = transport.poll(now)
            except TransportError as exc:
                self._perform(self._session.transport_failed(str(exc), now))
                reports = []
            for report in reports:
                self._perform(self._session.delivery(report, now))
        self._perform(self._session.tick(now))

    def _next_deadline_s(self, now: float) -> float:
        deadline = self._session.next_deadline_s(now)
        transport_deadline = self._transport.next_deadline_s() if self._transport is not None else None
        return deadline if transport_deadline is None else min(deadline, transport_deadline)

    def _perform(self, output: Output) -> None:
        """Do what the session asked, in order; a failed send is reported back to it (and what that
        changes is done after the rest of this output, so callbacks keep their order)."""
        later: list[Output] = []
        transport = self._transport
        failed = False
        for action in output.actions:
            if isinstance(action, Send):
                if failed or transport is None:
                    continue
                try:
                    token = transport.send(action.frame)
                except TransportError as exc:
                    failed = True
                    later.append(self._session.transport_failed(str(exc), action.t_s))
                    continue
                self._session.sent(action, token)
            elif isinstance(action, Cancel):
                if transport is not None:
                    transport.cancel(action.token)
            elif isinstance(action, CloseTransport):
                if transport is not None:
                    transport.close()
            elif isinstance(action, ReopenTransport) and transport is not None:
                try:
                    transport.open()
                except GloveConnectError as exc:
                    log.debug("reopening the glove's transport: %s", exc)
                    continue
                later.append(self._session.transport_reopened(time.monotonic()))
        for finished in output.finished:
            self._complete(finished)
        for event in output.events:
            self._dispatch(event)
        for more in later:
            self._perform(more)

    def _complete(self, finished: Finished) -> None:
        ticket, result = finished.ticket, finished.result
        if isinstance(ticket, CommandHandle):
            ticket._complete(result.outcome, reply=result.reply, nack_reason=result.nack_reason,
                             detail=result.detail, attempts=result.attempts)
        elif isinstance(ticket, Upload) and ticket.reason == "connect":
            self._uploads.put((ticket.pattern, result))

    def _dispatch(self, event: object) -> None:
        if isinstance(event, GloveEvent):
            self._notify(self._on_event, event.event)
        elif isinstance(event, LinkLost):
            self._notify(self._on_link_lost, event.reason)
        elif isinstance(event, LinkRestored):
            self._notify(self._on_link_restored, event.identity)
        elif isinstance(event, GloveRestarted):
            self._notify(self._on_restarted or self._on_link_restored, event.identity)
        elif isinstance(event, SupplyLow):
            self._notify(self._on_supply_low, event.supply_mv)
        elif isinstance(event, Connected):
            self._connected.set()
        elif isinstance(event, ConnectFailed):
            self._connect_error = event.error
            self._connected.set()
