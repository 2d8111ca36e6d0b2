"""The glove link's protocol engine: a pure core stepped by the clock it is given.

:class:`GloveSession` has no threads, no I/O and no clock of its own (the firmware's
``tick(now_ms)`` shape). Its shell, :class:`~swarmtouch.links.glove.link.GloveLink`, feeds it
what happened (bytes received, a command submitted, a delivery report, a transport failure)
together with ``now_s`` and calls :meth:`GloveSession.tick` when :meth:`next_deadline_s` is
due; every call returns an :class:`Output`: the transport actions to perform in order (frames
to send, sends to cancel, close or reopen the transport), the commands that finished with their
:class:`CommandResult`, and the events for the callbacks (link up, lost, restored, glove
restarted, supply low, glove events).

::

    session = GloveSession(config, where="serial /dev/ttyACM0", hint="is the glove powered?")
    out = session.start(now_s=0.0, timeout_s=3.0)        # sends Identify
    out = session.receive(identity_frame_bytes, 0.01)    # Connected(identity) in out.events
    out = session.submit(Stop(), ticket="mine", now_s=0.02)
    out = session.tick(0.4)                              # a retry, heartbeats, a probe ...

Commands go out one at a time (stop-and-wait: a retransmission never overtakes a newer command),
retried after ``reply_timeout_ms`` with the same seq and only inside the glove's retry window;
which reply answers which request comes from the spec (``protocol.is_reply``). Heartbeats feed
the glove's watchdog, a Ping probes a quiet glove; silence for ``link_timeout_ms`` (or a failed
transport) loses the link, and the session asks the glove who it is every ``reconnect_period_ms``.
"""

from __future__ import annotations

import dataclasses
import logging
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING

from swarmtouch import protocol
from swarmtouch.enum_values import member_or_none, name_or_number
from swarmtouch.links.glove.commands import CommandResult, Outcome
from swarmtouch.links.glove.config import GloveLinkConfig
from swarmtouch.links.glove.counters import Stats
from swarmtouch.links.glove.session_types import (Cancel, CloseTransport, ConnectFailed, Connected, Finished,
    GloveEvent, GloveProtocolMismatch, GloveRestarted, LinkLost, LinkRestored, LinkState, Output, ReopenTransport,
    Send, SupplyLow, Upload, mismatch_message)
from swarmtouch.links.glove.supply import SupplyMonitor
from swarmtouch.links.glove.errors import GloveConnectError
from swarmtouch.protocol import (
    SCHEMA_HASH,
    Boot,
    DefinePattern,
    Dropped,
    Event,
    EventKind,
    Frame,
    FrameDecoder,
    GetStatus,
    Heartbeat,
    Identify,
    Identity,
    Nack,
    NackReason,
    Ping,
    Pong,
    Status,
)

if TYPE_CHECKING:  # the transports module imports pyserial; the core needs only the type
    from swarmtouch.links.glove.transports import DeliveryReport

log = logging.getLogger(__name__)


@dataclass
class _Exchange:
    """A command or query: sent, waiting for its reply, retried."""

    message: object
    ticket: object = None
    seq: int = -1
    attempts: int = 0
    deadline_s: float = 0.0
    token: int | None = None  # of the last attempt
    tokens: list[int] = dataclasses.field(default_factory=list)  # of every attempt
    first_sent_s: float = 0.0

    def expects(self, frame: Frame) -> bool:
        return protocol.is_reply(self.message, self.seq, frame)



# ---------------------------------------------------------------------------------------- session

class GloveSession:
    """The glove protocol's state machine, stepped by its caller's clock.

    Parameters
    ----------
    config : GloveLinkConfig
    where : str
        The transport's description, for messages ("serial /dev/ttyACM0 at 57600 baud").
    hint : str
        What to check when the glove does not answer (the transport's ``no_answer_hint``).
    nonce : int
        First Ping nonce (u32); give each session a random one so nonces differ between runs.

    Notes
    -----
    Times are monotonic seconds (``now_s``), as the shell's clock gives them; the config's
    periods are milliseconds. Not thread-safe: one thread (the shell's worker) drives it; the
    :attr:`stats` can be read from any thread.
    """

    def __init__(self, config: GloveLinkConfig, *, where: str = "the glove's transport", hint: str = "",
                 nonce: int = 0) -> None:
        self.config = config
        self.where = where
        self.hint = hint
        self.stats = Stats()
        self.supply = SupplyMonitor(config.supply_warning_mv)
        self.state = LinkState.IDLE
        self.identity: Identity | None = None
        self.down_reason = ""
        self._out = Output()
        self._decoder = FrameDecoder()
        self._queue: deque[_Exchange] = deque()
        self._current: _Exchange | None = None
        self._seq = 0
        self._nonce = nonce & 0xFFFFFFFF
        self._transport_ok = False
        self._last_tx_s = self._last_rx_s = 0.0
        self._probe_sent_s = 0.0
        self._next_reconnect_s = 0.0
        self._connect_deadline_s = 0.0
        self._next_supply_check_s = 0.0
        self._delivery_failures_in_a_row = 0
        self._last_delivery_failure = ""

    # ------------------------------------------------------------------ inputs

    def start(self, now_s: float, timeout_s: float) -> Output:
        """Begin connecting over a transport that just opened: ask the glove who it is until ``now_s + timeout_s``."""
        if self.state is not LinkState.IDLE:
            raise RuntimeError(f"the session already started (it is {self.state.value})")
        self.state = LinkState.CONNECTING
        self._transport_ok = True
        self._connect_deadline_s = now_s + timeout_s
        self._last_rx_s = self._last_tx_s = now_s
        self._start_exchange(_Exchange(Identify()), now_s)
        return self._take()

    def submit(self, message: object, ticket: object, now_s: float) -> Output:
        """A command or query from a caller; ``ticket`` comes back in its :class:`Finished`."""
        exchange = _Exchange(message, ticket)
        if self.state is not LinkState.UP:
            outcome = Outcome.CLOSED if self.state is LinkState.CLOSED else Outcome.LINK_DOWN
            self.stats.add("drops", "link_down")
            self._finished(exchange, outcome, detail=f"the glove link is {self.state.value}: {self.down_reason}",
                           attempts=0)
        elif self._current is None and not self._queue:
            self._start_exchange(exchange, now_s)  # at once: a command's latency is the caller's
        elif len(self._queue) >= self.config.max_queued_commands:
            self.stats.add("drops", "queue_full")
            self._finished(exchange, Outcome.QUEUE_FULL, detail=f"{len(self._queue)} commands were already waiting",
                           attempts=0)
        else:
            self._queue.append(exchange)
        return self._take()

    def receive(self, data: bytes, now_s: float) -> Output:
        """Bytes from the glove that arrived at ``now_s``."""
        for item in self._decoder.feed(data):
            if isinstance(item, Dropped):
                self.stats.add("drops", item.reason.name.lower())
                if item.reason is protocol.DropReason.BAD_SCHEMA and self.state is LinkState.UP:
                    self._lose_link(f"the glove answers with protocol 0x{item.peer_schema_hash:08X}, this host speaks "
                                    f"0x{SCHEMA_HASH:08X}: run `make flash`", now_s)
                continue
            self._on_frame(item, now_s)
        return self._take()

    def on_frame(self, frame: Frame, now_s: float) -> Output:
        """One decoded frame from the glove (what :meth:`receive` does for each good frame)."""
        self._on_frame(frame, now_s)
        return self._take()

    def sent(self, send: Send, token: int | None) -> None:
        """The shell sent ``send`` and the transport returned ``token`` (for delivery reports)."""
        self.stats.add("frames_sent", type(send.message).__name__)
        exchange = send.exchange
        if exchange is not None and token is not None:
            exchange.token = token
            exchange.tokens.append(token)

    def delivery(self, report: DeliveryReport, now_s: float) -> Output:
        """The transport's final word on one send (XBee Transmit Status)."""
        if report.delivered:
            self._delivery_failures_in_a_row = 0
        elif report.superseded:  # not a radio failure; a command's own retry (reply timeout) covers it
            self.stats.add("deliveries_unconfirmed")
        else:
            self.stats.add("delivery_failures")
            self._delivery_failures_in_a_row += 1
            self._last_delivery_failure = report.detail
            current = self._current
            if current is not None and current.token == report.token and self.state is LinkState.UP:
                self._finish_exchange(Outcome.DELIVERY_FAILED, detail=report.detail)
            if self._delivery_failures_in_a_row >= self.config.delivery_failures_for_loss and self.state is LinkState.UP:
                self._lose_link(f"{self._delivery_failures_in_a_row} transmissions in a row were not delivered "
                                f"({report.detail}): {self.hint}", now_s)
        return self._take()

    def transport_failed(self, reason: str, now_s: float) -> Output:
        """The transport stopped working (port gone, a write failed)."""
        if self._transport_ok:
            self._transport_ok = False
            self._out.actions.append(CloseTransport())
            if self.state is LinkState.CONNECTING:
                self._fail_connect(GloveConnectError(f"the glove's transport failed while connecting: {reason}"))
            elif self.state is LinkState.UP:
                self._lose_link(reason, now_s)
            else:
                self.down_reason = reason
        return self._take()

    def transport_reopened(self, now_s: float) -> Output:
        """The shell reopened the transport after :class:`ReopenTransport`: ask the glove who it is."""
        if self.state is LinkState.DOWN and not self._transport_ok:
            self._transport_ok = True
            self._decoder = FrameDecoder()
            self._send(Identify(), now_s)
        return self._take()

    def close(self, reason: str = "the link was closed") -> Output:
        """End the session: every waiting command finishes CLOSED and the transport is closed."""
        self._finish_closing(reason)
        return self._take()

    def tick(self, now_s: float) -> Output:
        """Do what is due at ``now_s``: retries, timeouts, heartbeats, probes, reconnects, supply checks."""
        cfg = self.config
        if self.state is LinkState.CONNECTING:
            if now_s >= self._connect_deadline_s:
                radio = f" (last report: {self._last_delivery_failure})" if self._last_delivery_failure else ""
                self._fail_connect(GloveConnectError(f"no answer from the glove through {self.where}{radio}: {self.hint}"))
            elif self._current is not None and now_s >= self._current.deadline_s:
                self._send_exchange(self._current, now_s)  # keep asking until the connect deadline
            return self._take()
        if self.state is LinkState.DOWN:
            if now_s >= self._next_reconnect_s:
                self._try_reconnect(now_s)
            return self._take()
        if self.state is not LinkState.UP:
            return self._take()
        current = self._current
        if current is not None and now_s >= current.deadline_s:
            if current.attempts <= cfg.command_retries and self._retry_is_safe(current, now_s):
                self.stats.add("retries")
                self._send_exchange(current, now_s)
            else:
                self.stats.add("reply_timeouts")
                self._finish_exchange(Outcome.TIMED_OUT, detail=f"no reply after {current.attempts} attempts "
                                      f"of {cfg.reply_timeout_ms} ms")
        if cfg.supply_warning_mv and self._current is None and not self._queue and now_s >= self._next_supply_check_s:
            self._next_supply_check_s = now_s + cfg.supply_check_period_ms / 1000.0
            self._queue.append(_Exchange(GetStatus()))
        if self._current is None and self._queue:
            self._start_exchange(self._queue.popleft(), now_s)
        if self.state is LinkState.UP:
            self._keep_alive(now_s)
        return self._take()

    def next_deadline_s(self, now_s: float) -> float:
        """When :meth:`tick` next has something to do (at most a second from ``now_s``)."""
        cfg = self.config
        deadlines = [now_s + 1.0]  # wake at least once a second, whatever happens
        if self._current is not None:
            deadlines.append(self._current.deadline_s)
        if self.state is LinkState.UP:
            # Only deadlines tick() acts on, so a worker never spins: the supply check waits for an
            # idle link, and a probe for one probe period after the last.
            if cfg.supply_warning_mv and self._current is None and not self._queue:
                deadlines.append(self._next_supply_check_s)
            deadlines.append(self._last_tx_s + cfg.heartbeat_period_ms / 1000.0)
            deadlines.append(max(self._last_rx_s, self._probe_sent_s) + cfg.probe_period_ms / 1000.0)
            deadlines.append(self._last_rx_s + cfg.link_timeout_ms / 1000.0)
        elif self.state is LinkState.DOWN:
            deadlines.append(self._next_reconnect_s)
        elif self.state is LinkState.CONNECTING:
            deadlines.append(self._connect_deadline_s)
        return min(deadlines)

    def next_nonce(self) -> int:
        """A fresh Ping nonce."""
        self._nonce = (self._nonce + 1) & 0xFFFFFFFF
        return self._nonce

    @property
    def transport_ok(self) -> bool:
        """Whether the session believes the transport works (it asked to close or reopen it otherwise)."""
        return self._transport_ok

    @property
    def pending(self) -> int:
        """Commands sent and not answered, plus those waiting to be sent."""
        return len(self._queue) + (self._current is not None)

    # ------------------------------------------------------------------ the machine

    def _take(self) -> Output:
        out, self._out = self._out, Output()
        return out

    def _keep_alive(self, now_s: float) -> None:
        cfg = self.config
        silent_s = now_s - self._last_rx_s
        if silent_s >= cfg.link_timeout_ms / 1000.0:
            self._lose_link(f"nothing from the glove for {silent_s * 1000:.0f} ms through {self.where}", now_s)
            return
        if silent_s >= cfg.probe_period_ms / 1000.0 and now_s - self._probe_sent_s >= cfg.probe_period_ms / 1000.0:
            self._probe_sent_s = now_s
            self._send(Ping(self.next_nonce()), now_s)
        if now_s - self._last_tx_s >= cfg.heartbeat_period_ms / 1000.0:
            self._send(Heartbeat(), now_s)

    def _retry_is_safe(self, exchange: _Exchange, now_s: float) -> bool:
        """A command retried after the glove's retry window would run twice: the config keeps every
        retry inside it, and a worker held up past it (a starved machine) gives up instead."""
        if type(exchange.message) not in protocol.COMMANDS:
            return True  # queries and probes may be answered twice
        slack_s = self.config.reply_timeout_ms / 1000.0  # for the retry's own way to the glove
        return now_s - exchange.first_sent_s < protocol.RETRY_WINDOW_MS / 1000.0 - slack_s

    def _start_exchange(self, exchange: _Exchange, now_s: float) -> None:
        self._current = exchange
        exchange.seq = self._take_seq()
        exchange.first_sent_s = now_s
        self._send_exchange(exchange, now_s)

    def _send_exchange(self, exchange: _Exchange, now_s: float) -> None:
        exchange.attempts += 1
        exchange.deadline_s = now_s + self.config.reply_timeout_ms / 1000.0
        # The same seq on every attempt, so a late reply to an earlier attempt still matches.
        self._send(exchange.message, now_s, exchange.seq, exchange)

    def _finished(self, exchange: _Exchange, outcome: Outcome, *, reply: object | None = None,
                  nack_reason: NackReason | None = None, detail: str = "", attempts: int | None = None) -> None:
        result = CommandResult(outcome, exchange.message, reply, nack_reason, detail,
                               exchange.attempts if attempts is None else attempts)
        self._out.finished.append(Finished(exchange.ticket, result))

    def _finish_exchange(self, outcome: Outcome, **details) -> None:
        exchange, self._current = self._current, None
        if exchange is None:
            return
        # Answered or given up: no transport retry may send it again.
        self._out.actions.extend(Cancel(token) for token in exchange.tokens)
        self._finished(exchange, outcome, **details)

    def _take_seq(self) -> int:
        seq = self._seq
        self._seq = (self._seq + 1) & 0xFF
        return seq

    def _send(self, message: object, now_s: float, seq: int | None = None, exchange: _Exchange | None = None) -> None:
        if not self._transport_ok:
            return
        frame = protocol.encode_frame(message, self._take_seq() if seq is None else seq)
        self._out.actions.append(Send(frame, message, now_s, exchange))
        self._last_tx_s = now_s

    def _on_frame(self, frame: Frame, now_s: float) -> None:
        message = frame.message
        self.stats.add("frames_received", type(message).__name__)
        self._last_rx_s = max(self._last_rx_s, now_s)
        if isinstance(message, Identity):
            self._on_identity(message, now_s)
            return
        if isinstance(message, Boot):
            self._on_boot()
            return
        if isinstance(message, Status):
            self._check_supply(message)
        if isinstance(message, Event):
            kind = name_or_number(EventKind, message.kind)
            self.stats.add("events", kind)
            if message.kind == EventKind.WATCHDOG:
                log.warning("the glove's watchdog stopped its motors: no frame reached it for %d ms",
                            protocol.WATCHDOG_TIMEOUT_MS)
            self._out.events.append(GloveEvent(message))
            return
        current = self._current
        if current is None or not current.expects(frame):
            if not isinstance(message, Pong):  # probe pongs are expected and need no match
                self.stats.add("drops", "unmatched_reply")
            return
        if isinstance(message, Nack):
            name = name_or_number(NackReason, message.reason)
            reason = member_or_none(NackReason, message.reason)
            self.stats.add("nacks", name)
            self._finish_exchange(Outcome.NACKED, reply=message, nack_reason=reason,
                                  detail=f"the glove refused it: {name}")
            return
        if isinstance(message, protocol.Ack):
            self.stats.add("acks")
        self._finish_exchange(Outcome.ACKED, reply=message)

    def _on_identity(self, identity: Identity, now_s: float) -> None:
        problem = mismatch_message(identity)
        if self.state is LinkState.CONNECTING:
            if problem is not None:
                self._fail_connect(GloveProtocolMismatch(problem, identity))
                return
            self.identity = identity
            self._finish_exchange(Outcome.ACKED, reply=identity)
            self.state = LinkState.UP
            self._define_custom_patterns("connect")
            self._out.events.append(Connected(identity))
        elif self.state is LinkState.DOWN:
            if problem is not None:
                if problem != self.down_reason:
                    log.error("the glove came back with another protocol: %s", problem)
                self.down_reason = problem
                return
            self.identity = identity
            self.state = LinkState.UP
            self._last_rx_s = now_s
            self._delivery_failures_in_a_row = 0
            self.stats.add("reconnects")
            log.info("glove link restored through %s", self.where)
            self._define_custom_patterns("reconnect")  # it may have restarted while away
            self._out.events.append(LinkRestored(identity))
        elif self.state is LinkState.UP:
            if problem is not None:  # the glove answers our frames as foreign: it was reflashed
                self._lose_link(problem, now_s)
            elif self._current is not None and isinstance(self._current.message, Identify):
                self._finish_exchange(Outcome.ACKED, reply=identity)
            else:
                # Unprompted: the glove's answer to a frame with a foreign schema hash (noise that
                # passed the CRC, or another host on the radio). A restart is announced by Boot.
                self.stats.add("identity_replies")
                log.debug("the glove answered a foreign-schema frame with its Identity (not a restart)")

    def _on_boot(self) -> None:
        if self.state is not LinkState.UP:
            return  # while connecting or reconnecting, the Identify exchange follows anyway
        # The firmware announces every (re)start: its custom patterns and unsaved calibration are gone.
        self.stats.add("glove_restarts")
        if self.config.custom_patterns:
            log.warning("the glove restarted (unsaved calibration is lost); defining its %d custom pattern(s) again",
                        len(self.config.custom_patterns))
        else:
            log.warning("the glove restarted (custom patterns and unsaved calibration are lost)")
        self._define_custom_patterns("restart")
        self._out.events.append(GloveRestarted(self.identity))

    def _define_custom_patterns(self, reason: str) -> None:
        """Queue the config's custom patterns ahead of every waiting command."""
        exchanges = [_Exchange(DefinePattern(p.slot, p.steps), Upload(p, reason)) for p in self.config.custom_patterns]
        self._queue.extendleft(reversed(exchanges))
        self.stats.add("custom_uploads", n=len(exchanges))

    def _check_supply(self, status: Status) -> None:
        if self.supply.update(status.supply_mv):
            self.stats.add("supply_warnings")
            log.warning("the glove's supply is %d mV, below supply_warning_mv = %d: charge or replace its battery "
                        "(a brown-out restarts it)", status.supply_mv, self.supply.threshold_mv)
            self._out.events.append(SupplyLow(status.supply_mv))

    def _lose_link(self, reason: str, now_s: float) -> None:
        self.state = LinkState.DOWN
        self.down_reason = reason
        self.stats.add("link_losses")
        self._fail_pending(Outcome.LINK_DOWN, f"the glove link was lost: {reason}")
        self._next_reconnect_s = now_s + self.config.reconnect_period_ms / 1000.0
        log.warning("glove link lost: %s", reason)
        self._out.events.append(LinkLost(reason))

    def _try_reconnect(self, now_s: float) -> None:
        self._next_reconnect_s = now_s + self.config.reconnect_period_ms / 1000.0
        if self._transport_ok:
            self._send(Identify(), now_s)
        else:
            self._out.actions.append(ReopenTransport())

    def _fail_pending(self, outcome: Outcome, detail: str) -> None:
        self._finish_exchange(outcome, detail=detail)
        while self._queue:
            self.stats.add("drops", "link_down")
            self._finished(self._queue.popleft(), outcome, detail=detail, attempts=0)

    def _fail_connect(self, error: GloveConnectError) -> None:
        self._finish_closing(str(error))
        self._out.events.append(ConnectFailed(error))

    def _finish_closing(self, reason: str) -> None:
        if self.state is LinkState.CLOSED:
            return
        self.down_reason = reason
        self._fail_pending(Outcome.CLOSED, reason)
        self.state = LinkState.CLOSED
        self._out.actions.append(CloseTransport())
        self._transport_ok = False
