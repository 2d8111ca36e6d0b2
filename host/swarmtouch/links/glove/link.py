"""The host's link to the vibrotactile glove: commands that never block the control loop.

::

    config = parse_glove_config({"transport": "serial", "port": "/dev/ttyACM0"})
    with GloveLink(config, on_event=print, on_link_lost=warn, on_link_restored=ok) as link:
        link.connect()                        # checks the glove's protocol; raises with the fix
        handle = link.play("EI", repeat=1)    # returns at once; the worker thread sends it
        result = handle.wait(0.5)             # optional: Ack, Nack(reason), timeout, link down...
        status = link.status()                # queries block, with a timeout

One worker thread owns the protocol: it is the only sender, and everything else reaches it
through one inbox (commands from callers, bytes and failures from the transport). Commands go
out one at a time (stop-and-wait: a retransmission can never overtake a newer command) and are
retried on a missing reply; heartbeats keep the glove's watchdog fed; a Ping probes a quiet
glove; a glove that stays silent for ``link_timeout_ms`` (or a transport that fails) makes the
link lost, after which the worker reopens the transport and asks the glove who it is until it
answers with our protocol. User callbacks run on their own thread, so a slow callback never
delays the radio.
"""

from __future__ import annotations

import collections
import dataclasses
import enum
import logging
import queue
import random
import threading
import time
from dataclasses import dataclass
from typing import Callable, Sequence

from swarmtouch import protocol
from swarmtouch.enum_values import member_or_none, name_or_number
from swarmtouch.links.glove.commands import CommandHandle, CommandResult, Outcome
from swarmtouch.links.glove.config import GloveLinkConfig
from swarmtouch.links.glove.counters import LinkCounters, Stats
from swarmtouch.links.glove.patterns import custom_pattern_id, pattern_id
from swarmtouch.links.glove.supply import SupplyMonitor
from swarmtouch.links.glove.transports import (
    DeliveryReport,
    GloveConnectError,
    GloveLinkError,
    GloveTransport,
    Received,
    TransportError,
    TransportFailed,
    Wake,
    create_transport,
)
from swarmtouch.protocol import (
    SCHEMA_HASH,
    Boot,
    Calibration,
    DefinePattern,
    Dropped,
    Event,
    EventKind,
    Frame,
    FrameDecoder,
    GetCalibration,
    GetStatus,
    Heartbeat,
    Identify,
    Identity,
    Nack,
    NackReason,
    Ping,
    Play,
    Pong,
    SetCalibration,
    Status,
    Step,
    Stop,
    TestMotor,
)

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
]

TransportFactory = Callable[..., GloveTransport]


class GloveProtocolMismatch(GloveConnectError):
    """The glove runs firmware built from another protocol spec; the message says ``make flash``.

    Attributes
    ----------
    identity : Identity
        What the glove said it is.
    """

    def __init__(self, message: str, identity: Identity) -> None:
        super().__init__(message)
        self.identity = identity


class GloveQueryError(GloveLinkError):
    """A query got no answer (timeout, link lost, link closed).

    Attributes
    ----------
    result : CommandResult
    """

    def __init__(self, message: str, result: CommandResult) -> None:
        super().__init__(message)
        self.result = result


class LinkState(enum.Enum):
    """Where the link is."""

    IDLE = "idle"
    """Not connected yet."""
    CONNECTING = "connecting"
    UP = "up"
    DOWN = "down"
    """Lost; the worker is re-establishing it."""
    CLOSED = "closed"


def _version(identity: Identity) -> str:
    return f"{identity.fw_major}.{identity.fw_minor}.{identity.fw_patch}"


def mismatch_message(identity: Identity) -> str | None:
    """Why a glove that sent ``identity`` cannot be used, or None when it can."""
    if identity.schema_hash == SCHEMA_HASH and identity.protocol_version == protocol.PROTOCOL_VERSION:
        return None
    return (f"glove firmware {_version(identity)} speaks protocol 0x{identity.schema_hash:08X} "
            f"(v{identity.protocol_version}), this host 0x{SCHEMA_HASH:08X} (v{protocol.PROTOCOL_VERSION}): "
            "run `make flash` to put this host's firmware on the glove")


@dataclass
class _Exchange:
    """A command or query: sent, waiting for its reply, retried."""

    message: object
    handle: CommandHandle
    seq: int = -1
    attempts: int = 0
    deadline_s: float = 0.0
    token: int | None = None  # of the last attempt
    tokens: list[int] = dataclasses.field(default_factory=list)  # of every attempt

    def expects(self, frame: Frame) -> bool:
        reply = frame.message
        sent = self.message
        if isinstance(sent, Ping):
            return isinstance(reply, Pong) and reply.nonce == sent.nonce
        if isinstance(sent, GetStatus):
            return isinstance(reply, Status)
        if isinstance(sent, GetCalibration):
            return isinstance(reply, Calibration)
        if isinstance(sent, Identify):
            return isinstance(reply, Identity)
        return isinstance(reply, (protocol.Ack, Nack)) and reply.seq == self.seq and reply.msg_id == sent.MSG_ID


@dataclass(frozen=True)
class _Submit:
    exchange: _Exchange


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
        self._supply = SupplyMonitor(config.supply_warning_mv)
        self._uploads: list[CommandHandle] = []
        self._transport_factory = transport_factory
        self._inbox: queue.SimpleQueue = queue.SimpleQueue()
        self._callbacks: queue.SimpleQueue = queue.SimpleQueue()
        self._stats = Stats()
        self._state = LinkState.IDLE
        self._identity: Identity | None = None
        self._down_reason = ""
        self._transport: GloveTransport | None = None
        self._transport_ok = False
        self._worker: threading.Thread | None = None
        self._callback_thread: threading.Thread | None = None
        self._connected = threading.Event()
        self._connect_error: GloveConnectError | None = None
        # Worker-thread state from here on.
        self._decoder = FrameDecoder()
        self._queue: collections.deque[_Exchange] = collections.deque()
        self._current: _Exchange | None = None
        self._seq = 0
        self._nonce = random.Random().getrandbits(31)  # nonces differ between sessions
        self._last_tx_s = 0.0
        self._last_rx_s = 0.0
        self._probe_sent_s = 0.0
        self._next_reconnect_s = 0.0
        self._delivery_failures_in_a_row = 0
        self._last_delivery_failure = ""
        self._connect_deadline_s = 0.0
        self._next_supply_check_s = 0.0

    # ------------------------------------------------------------------ public API

    @property
    def state(self) -> LinkState:
        """Where the link is (read from any thread)."""
        return self._state

    @property
    def is_up(self) -> bool:
        return self._state is LinkState.UP

    @property
    def identity(self) -> Identity | None:
        """What the glove said it is at the last (re)connect."""
        return self._identity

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
        if self._state is not LinkState.IDLE:
            raise GloveLinkError(f"connect() was already called (the link is {self._state.value}); make a new GloveLink")
        timeout_s = self.config.connect_timeout_ms / 1000.0 if timeout_s is None else timeout_s
        self._transport = self._transport_factory(self.config.transport, self._inbox.put)
        self._transport.open()
        self._transport_ok = True
        self._state = LinkState.CONNECTING
        self._connect_deadline_s = time.monotonic() + timeout_s
        self._callback_thread = threading.Thread(target=self._callback_loop, name="glove-link-callbacks", daemon=True)
        self._callback_thread.start()
        self._worker = threading.Thread(target=self._run, name="glove-link", daemon=True)
        self._worker.start()
        self._connected.wait(timeout_s + 1.0)
        error = self._connect_error
        if error is None and self._state is not LinkState.UP:
            error = GloveConnectError(f"no answer from the glove through {self._transport.describe()}")
        if error is not None:
            self._shutdown()
            raise error
        assert self._identity is not None
        try:
            self._await_uploads()
        except GloveLinkError as exc:
            self._shutdown()
            raise GloveConnectError(f"{exc}: fix the pattern file named by `patterns` in the glove config") from None
        if (self._identity.fw_major, self._identity.fw_minor, self._identity.fw_patch) != protocol.FIRMWARE_VERSION:
            log.warning("glove firmware %s, this host ships %s (same protocol, so it works): `make flash` updates it",
                        _version(self._identity), ".".join(map(str, protocol.FIRMWARE_VERSION)))
        log.info("glove connected through %s: firmware %s, protocol 0x%08X", self._transport.describe(),
                 _version(self._identity), self._identity.schema_hash)
        return self._identity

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
        self._query(Ping(self._next_nonce() if nonce is None else nonce), timeout_s)
        return time.monotonic() - start

    @property
    def supply_mv(self) -> int | None:
        """The glove's supply [mV] in the last Status seen (None before any, 0 = not measured yet)."""
        return self._supply.last_mv

    @property
    def supply_low(self) -> bool:
        """Whether the last Status reported a supply below ``config.supply_warning_mv``."""
        return self._supply.low

    def counters(self) -> LinkCounters:
        """A snapshot of the link's counters (any thread)."""
        transport = self._transport
        return self._stats.snapshot(transport.counters() if transport is not None else {})

    def close(self, timeout_s: float = 1.0) -> None:
        """Stop the glove's motors (if the link is up), then stop the threads and close the port."""
        if self._state is LinkState.UP:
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
        if self._state in (LinkState.IDLE, LinkState.CLOSED):
            handle._complete(Outcome.CLOSED, detail=f"the link is {self._state.value}: call connect() first")
            return handle
        self._inbox.put(_Submit(_Exchange(message, handle)))
        return handle

    def _query(self, message: object, timeout_s: float | None):
        handle = self._command(message)
        if timeout_s is None:
            cfg = self.config
            timeout_s = cfg.reply_timeout_ms * (cfg.command_retries + 1) / 1000.0 + 0.5
        result = handle.wait(timeout_s)
        if result is None:
            raise GloveQueryError(f"{type(message).__name__}: no answer within {timeout_s:.2f} s",
                                  CommandResult(Outcome.TIMED_OUT, message))
        if not result.ok:
            raise GloveQueryError(f"{type(message).__name__} failed: {result.detail or result.outcome.value}", result)
        return result.reply

    def _await_uploads(self) -> None:
        """Wait for the custom patterns connect() queued; raises GloveLinkError naming a refused one."""
        cfg = self.config
        timeout_s = cfg.reply_timeout_ms * (cfg.command_retries + 1) / 1000.0 + 0.5
        uploads, self._uploads = self._uploads, []
        for handle, pattern in zip(uploads, cfg.custom_patterns):
            result = handle.wait(timeout_s)
            if result is None or not result.ok:
                why = "no answer" if result is None else (result.detail or result.outcome.value)
                raise GloveLinkError(f"the glove did not take custom pattern {pattern.name!r} for slot {pattern.slot}: {why}")

    def _next_nonce(self) -> int:
        self._nonce = (self._nonce + 1) & 0xFFFFFFFF
        return self._nonce

    def _shutdown(self, timeout_s: float = 1.0) -> None:
        worker = self._worker
        if worker is not None and worker.is_alive():
            self._inbox.put(_CloseRequest())
            if worker is not threading.current_thread():
                worker.join(timeout_s + 1.0)
        elif self._transport is not None:
            self._transport.close()
        self._state = LinkState.CLOSED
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
                self._stats.add("callback_errors")
                log.exception("glove link callback %s raised", getattr(function, "__name__", function))

    def _notify(self, function: Callable | None, *args) -> None:
        if function is not None:
            self._callbacks.put((function, args))

    # ------------------------------------------------------------------ worker thread

    def _run(self) -> None:
        now = time.monotonic()
        self._last_rx_s = self._last_tx_s = now
        self._start_exchange(_Exchange(Identify(), CommandHandle(Identify())), now)
        try:
            while self._state is not LinkState.CLOSED:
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
                if self._state is not LinkState.CLOSED:
                    self._service(time.monotonic())
        except Exception as exc:  # a bug here must not leave the caller waiting forever
            log.exception("glove link worker failed")
            self._connect_error = self._connect_error or GloveConnectError(f"the glove link failed: {exc}")
            self._finish_closing(f"the glove link failed: {exc}")
        finally:
            self._connected.set()

    def _handle(self, item: object) -> None:
        if isinstance(item, Received):
            self._on_bytes(item)
        elif isinstance(item, _Submit):
            self._on_submit(item.exchange)
        elif isinstance(item, TransportFailed):
            self._on_transport_failed(item.reason)
        elif isinstance(item, _CloseRequest):
            self._finish_closing("the link was closed")
        elif not isinstance(item, Wake):
            log.error("glove link: unexpected inbox item %r", item)

    def _next_deadline_s(self, now: float) -> float:
        cfg = self.config
        deadlines = [now + 1.0]  # wake at least once a second, whatever happens
        if self._current is not None:
            deadlines.append(self._current.deadline_s)
        if self._state is LinkState.UP:
            if cfg.supply_warning_mv:
                deadlines.append(self._next_supply_check_s)
            deadlines.append(self._last_tx_s + cfg.heartbeat_period_ms / 1000.0)
            deadlines.append(self._last_rx_s + cfg.probe_period_ms / 1000.0)
            deadlines.append(self._last_rx_s + cfg.link_timeout_ms / 1000.0)
        elif self._state is LinkState.DOWN:
            deadlines.append(self._next_reconnect_s)
        elif self._state is LinkState.CONNECTING:
            deadlines.append(self._connect_deadline_s)
        transport_deadline = self._transport.next_deadline_s() if self._transport is not None else None
        if transport_deadline is not None:
            deadlines.append(transport_deadline)
        return min(deadlines)

    def _on_submit(self, exchange: _Exchange) -> None:
        if self._state is not LinkState.UP:
            outcome = Outcome.CLOSED if self._state is LinkState.CLOSED else Outcome.LINK_DOWN
            self._stats.add("drops", "link_down")
            exchange.handle._complete(outcome, detail=f"the glove link is {self._state.value}: {self._down_reason}")
            return
        if self._current is None and not self._queue:
            self._start_exchange(exchange, time.monotonic())  # at once: a command's latency is the caller's
            return
        if len(self._queue) >= self.config.max_queued_commands:
            self._stats.add("drops", "queue_full")
            exchange.handle._complete(Outcome.QUEUE_FULL, detail=f"{len(self._queue)} commands were already waiting")
            return
        self._queue.append(exchange)

    def _service(self, now: float) -> None:
        cfg = self.config
        if self._transport is not None and self._transport_ok:
            try:
                reports = self._transport.poll(now)
            except TransportError as exc:
                self._on_transport_failed(str(exc))
                reports = []
            for report in reports:
                self._on_delivery(report)
        if self._state is LinkState.CONNECTING:
            if now >= self._connect_deadline_s:
                radio = f" (last report: {self._last_delivery_failure})" if self._last_delivery_failure else ""
                self._fail_connect(GloveConnectError(f"no answer from the glove through {self._transport.describe()}"
                                                     f"{radio}: {self._transport.no_answer_hint()}"))
                return
            if self._current is not None and now >= self._current.deadline_s:
                self._send_exchange(self._current, now)  # keep asking until the connect deadline
            return
        if self._state is LinkState.DOWN:
            if now >= self._next_reconnect_s:
                self._try_reconnect(now)
            return
        if self._state is not LinkState.UP:
            return
        current = self._current
        if current is not None and now >= current.deadline_s:
            if current.attempts <= cfg.command_retries:
                self._stats.add("retries")
                self._send_exchange(current, now)
            else:
                self._stats.add("reply_timeouts")
                self._finish_exchange(Outcome.TIMED_OUT, detail=f"no reply after {current.attempts} attempts "
                                      f"of {cfg.reply_timeout_ms} ms")
        if (cfg.supply_warning_mv and self._current is None and not self._queue
                and now >= self._next_supply_check_s):
            self._next_supply_check_s = now + cfg.supply_check_period_ms / 1000.0
            self._queue.append(_Exchange(GetStatus(), CommandHandle(GetStatus())))
        if self._current is None and self._queue:
            self._start_exchange(self._queue.popleft(), now)
        if self._state is not LinkState.UP:
            return
        silent_s = now - self._last_rx_s
        if silent_s >= cfg.link_timeout_ms / 1000.0:
            self._lose_link(f"nothing from the glove for {silent_s * 1000:.0f} ms through {self._transport.describe()}",
                            now)
            return
        if silent_s >= cfg.probe_period_ms / 1000.0 and now - self._probe_sent_s >= cfg.probe_period_ms / 1000.0:
            self._probe_sent_s = now
            self._send(Ping(self._next_nonce()), now)
        if now - self._last_tx_s >= cfg.heartbeat_period_ms / 1000.0:
            self._send(Heartbeat(), now)

    def _start_exchange(self, exchange: _Exchange, now: float) -> None:
        self._current = exchange
        exchange.seq = self._take_seq()
        self._send_exchange(exchange, now)

    def _send_exchange(self, exchange: _Exchange, now: float) -> None:
        exchange.attempts += 1
        exchange.deadline_s = now + self.config.reply_timeout_ms / 1000.0
        # The same seq on every attempt, so a late reply to an earlier attempt still matches.
        exchange.token = self._send(exchange.message, now, exchange.seq)
        if exchange.token is not None:
            exchange.tokens.append(exchange.token)

    def _finish_exchange(self, outcome: Outcome, **details) -> None:
        exchange, self._current = self._current, None
        if exchange is None:
            return
        transport = self._transport
        if transport is not None:
            for token in exchange.tokens:  # answered or given up: no transport retry may send it again
                transport.cancel(token)
        exchange.handle._complete(outcome, attempts=exchange.attempts, **details)

    def _take_seq(self) -> int:
        seq = self._seq
        self._seq = (self._seq + 1) & 0xFF
        return seq

    def _send(self, message: object, now: float, seq: int | None = None) -> int | None:
        transport = self._transport
        if transport is None or not self._transport_ok:
            return None
        frame = protocol.encode_frame(message, self._take_seq() if seq is None else seq)
        try:
            token = transport.send(frame)
        except TransportError as exc:
            self._on_transport_failed(str(exc))
            return None
        self._stats.add("frames_sent", type(message).__name__)
        self._last_tx_s = now
        return token

    def _on_bytes(self, received: Received) -> None:
        for item in self._decoder.feed(received.data):
            if isinstance(item, Dropped):
                self._stats.add("drops", item.reason.name.lower())
                if item.reason is protocol.DropReason.BAD_SCHEMA and self._state is LinkState.UP:
                    self._lose_link(f"the glove answers with protocol 0x{item.peer_schema_hash:08X}, this host speaks "
                                    f"0x{SCHEMA_HASH:08X}: run `make flash`", received.t_s)
                continue
            self._on_frame(item, received.t_s)

    def _on_frame(self, frame: Frame, now: float) -> None:
        message = frame.message
        self._stats.add("frames_received", type(message).__name__)
        self._last_rx_s = max(self._last_rx_s, now)
        if isinstance(message, Identity):
            self._on_identity(message, now)
            return
        if isinstance(message, Boot):
            self._on_boot(now)
            return
        if isinstance(message, Status):
            self._check_supply(message)
        if isinstance(message, Event):
            kind = name_or_number(EventKind, message.kind)
            self._stats.add("events", kind)
            if message.kind == EventKind.WATCHDOG:
                log.warning("the glove's watchdog stopped its motors: no frame reached it for %d ms",
                            protocol.WATCHDOG_TIMEOUT_MS)
            self._notify(self._on_event, message)
            return
        current = self._current
        if current is None or not current.expects(frame):
            if not isinstance(message, Pong):  # probe pongs are expected and need no match
                self._stats.add("drops", "unmatched_reply")
            return
        if isinstance(message, Nack):
            reason = member_or_none(NackReason, message.reason)
            name = reason.name if reason is not None else str(message.reason)
            self._stats.add("nacks", name)
            self._finish_exchange(Outcome.NACKED, reply=message, nack_reason=reason,
                                  detail=f"the glove refused it: {name}")
            return
        if isinstance(message, protocol.Ack):
            self._stats.add("acks")
        self._finish_exchange(Outcome.ACKED, reply=message)

    def _on_identity(self, identity: Identity, now: float) -> None:
        problem = mismatch_message(identity)
        if self._state is LinkState.CONNECTING:
            if problem is not None:
                self._fail_connect(GloveProtocolMismatch(problem, identity))
                return
            self._identity = identity
            self._finish_exchange(Outcome.ACKED, reply=identity)
            self._state = LinkState.UP
            self._uploads = self._define_custom_patterns()  # connect() waits for them
            self._connected.set()
            return
        if self._state is LinkState.DOWN:
            if problem is not None:
                if problem != self._down_reason:
                    log.error("the glove came back with another protocol: %s", problem)
                self._down_reason = problem
                return
            self._identity = identity
            self._state = LinkState.UP
            self._last_rx_s = now
            self._delivery_failures_in_a_row = 0
            self._stats.add("reconnects")
            log.info("glove link restored through %s", self._transport.describe())
            self._define_custom_patterns()  # it may have restarted while away
            self._notify(self._on_link_restored, identity)
            return
        if self._state is LinkState.UP:
            if problem is not None:  # the glove answers our frames as foreign: it was reflashed
                self._lose_link(problem, now)
            elif self._current is not None and isinstance(self._current.message, Identify):
                self._finish_exchange(Outcome.ACKED, reply=identity)
            else:
                # Unprompted: the glove's answer to a frame with a foreign schema hash (noise that
                # passed the CRC, or another host on the radio). A restart is announced by Boot.
                self._stats.add("identity_replies")
                log.debug("the glove answered a foreign-schema frame with its Identity (not a restart)")

    def _on_boot(self, now: float) -> None:
        if self._state is not LinkState.UP:
            return  # while connecting or reconnecting, the Identify exchange follows anyway
        # The firmware announces every (re)start: its custom patterns and unsaved calibration are gone.
        self._stats.add("glove_restarts")
        if self.config.custom_patterns:
            log.warning("the glove restarted (unsaved calibration is lost); defining its %d custom pattern(s) again",
                        len(self.config.custom_patterns))
        else:
            log.warning("the glove restarted (custom patterns and unsaved calibration are lost)")
        self._define_custom_patterns()
        self._notify(self._on_restarted or self._on_link_restored, self._identity)

    def _define_custom_patterns(self) -> list[CommandHandle]:
        """Queue the config's custom patterns ahead of every waiting command; returns their handles."""
        exchanges = [_Exchange(DefinePattern(p.slot, p.steps), CommandHandle(DefinePattern(p.slot, p.steps)))
                     for p in self.config.custom_patterns]
        self._queue.extendleft(reversed(exchanges))
        self._stats.add("custom_uploads", n=len(exchanges))
        return [e.handle for e in exchanges]

    def _check_supply(self, status: Status) -> None:
        if self._supply.update(status.supply_mv):
            self._stats.add("supply_warnings")
            log.warning("the glove's supply is %d mV, below supply_warning_mv = %d: charge or replace its battery "
                        "(a brown-out restarts it)", status.supply_mv, self._supply.threshold_mv)
            self._notify(self._on_supply_low, status.supply_mv)

    def _on_delivery(self, report: DeliveryReport) -> None:
        if report.delivered:
            self._delivery_failures_in_a_row = 0
            return
        if report.superseded:  # not a radio failure; a command's own retry (reply timeout) covers it
            self._stats.add("deliveries_unconfirmed")
            return
        self._stats.add("delivery_failures")
        self._delivery_failures_in_a_row += 1
        self._last_delivery_failure = report.detail
        current = self._current
        if current is not None and current.token == report.token and self._state is LinkState.UP:
            self._finish_exchange(Outcome.DELIVERY_FAILED, detail=report.detail)
        if self._delivery_failures_in_a_row >= self.config.delivery_failures_for_loss and self._state is LinkState.UP:
            self._lose_link(f"{self._delivery_failures_in_a_row} transmissions in a row were not delivered "
                            f"({report.detail}): {self._transport.no_answer_hint()}", time.monotonic())

    def _on_transport_failed(self, reason: str) -> None:
        if not self._transport_ok:
            return
        self._transport_ok = False
        if self._transport is not None:
            self._transport.close()
        if self._state is LinkState.CONNECTING:
            self._fail_connect(GloveConnectError(f"the glove's transport failed while connecting: {reason}"))
        elif self._state is LinkState.UP:
            self._lose_link(reason, time.monotonic())
        else:
            self._down_reason = reason

    def _lose_link(self, reason: str, now: float) -> None:
        self._state = LinkState.DOWN
        self._down_reason = reason
        self._stats.add("link_losses")
        self._fail_pending(Outcome.LINK_DOWN, f"the glove link was lost: {reason}")
        self._next_reconnect_s = now + self.config.reconnect_period_ms / 1000.0
        log.warning("glove link lost: %s", reason)
        self._notify(self._on_link_lost, reason)

    def _try_reconnect(self, now: float) -> None:
        self._next_reconnect_s = now + self.config.reconnect_period_ms / 1000.0
        transport = self._transport
        if transport is None:
            return
        if not self._transport_ok:
            try:
                transport.open()
            except GloveConnectError as exc:
                log.debug("reopening the glove's transport: %s", exc)
                return
            self._transport_ok = True
            self._decoder = FrameDecoder()
        self._send(Identify(), now)

    def _fail_pending(self, outcome: Outcome, detail: str) -> None:
        self._finish_exchange(outcome, detail=detail)
        while self._queue:
            self._stats.add("drops", "link_down")
            self._queue.popleft().handle._complete(outcome, detail=detail)

    def _fail_connect(self, error: GloveConnectError) -> None:
        self._connect_error = error
        self._finish_closing(str(error))
        self._connected.set()

    def _finish_closing(self, reason: str) -> None:
        self._down_reason = reason
        self._fail_pending(Outcome.CLOSED, reason)
        self._state = LinkState.CLOSED
        if self._transport is not None:
            self._transport.close()
        self._transport_ok = False
