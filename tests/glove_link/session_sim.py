"""A GloveSession stepped in simulated time, with a scripted glove on the other end.

The harness plays the link's shell: it performs the session's actions (decoding every frame it
sends, handing out transport tokens), keeps what finished and every event, and advances a
clock that only moves when a test says so. The scripted glove answers as the firmware does
(Identify -> Identity, Ping -> Pong with the nonce, GetStatus -> Status, commands -> Ack naming
seq and id, Heartbeat -> nothing), written out here rather than read from the spec's tables so
the session's reply matching is checked against an independent statement of the rules.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

from swarmtouch import protocol
from swarmtouch.links.glove.commands import Outcome
from swarmtouch.links.glove.config import GloveLinkConfig, SerialTransportConfig
from swarmtouch.links.glove.session import GloveSession
from swarmtouch.links.glove.session_types import Cancel, CloseTransport, Finished, Output, ReopenTransport, Send
from swarmtouch.protocol import (Ack, Calibration, FrameDecoder, GetCalibration, GetStatus, Heartbeat, Identify,
                                 Identity, Ping, Pong, Status)

GLOVE_IDENTITY = Identity(protocol.SCHEMA_HASH, protocol.PROTOCOL_VERSION, *protocol.FIRMWARE_VERSION)
COMMANDS = ("Play", "Stop", "DefinePattern", "TestMotor", "SetCalibration")


def glove_answer(frame: protocol.Frame, supply_mv: int = 5000):
    """What the firmware answers to ``frame`` (None for a heartbeat)."""
    message = frame.message
    if isinstance(message, Identify):
        return GLOVE_IDENTITY
    if isinstance(message, Ping):
        return Pong(message.nonce)
    if isinstance(message, GetStatus):
        return Status(*protocol.FIRMWARE_VERSION, protocol.SCHEMA_HASH, supply_mv=supply_mv)
    if isinstance(message, GetCalibration):
        return Calibration()
    if isinstance(message, Heartbeat):
        return None
    assert type(message).__name__ in COMMANDS, message
    return Ack(frame.seq, message.MSG_ID)


@dataclass
class SimulatedShell:
    """The session and what it did, on a clock that starts at ``now_s``."""

    config: GloveLinkConfig
    now_s: float = 100.0
    session: GloveSession = field(init=False)
    sent: list[tuple[float, protocol.Frame]] = field(default_factory=list)
    finished: list[Finished] = field(default_factory=list)
    events: list[object] = field(default_factory=list)
    cancelled: list[int] = field(default_factory=list)
    transport_open: bool = True
    reopen_works: bool = True
    reopens: int = 0

    def __post_init__(self) -> None:
        self.session = GloveSession(self.config, where="sim port", hint="is the simulated glove there?", nonce=7)
        self._tokens = itertools.count(1)
        self._decoder = FrameDecoder()

    # -- the shell's job

    def apply(self, out: Output) -> Output:
        for action in out.actions:
            if isinstance(action, Send):
                assert self.transport_open, f"sent {action.message} on a closed transport"
                frames = [f for f in self._decoder.feed(action.frame) if isinstance(f, protocol.Frame)]
                assert len(frames) == 1 and frames[0].message == action.message
                self.sent.append((action.t_s, frames[0]))
                self.session.sent(action, next(self._tokens))
            elif isinstance(action, Cancel):
                self.cancelled.append(action.token)
            elif isinstance(action, CloseTransport):
                self.transport_open = False
            elif isinstance(action, ReopenTransport):
                self.reopens += 1
                if self.reopen_works:
                    self.transport_open = True
                    self.apply(self.session.transport_reopened(self.now_s))
        self.finished += out.finished
        self.events += out.events
        return out

    # -- what a test does

    def start(self, timeout_s: float = 3.0) -> Output:
        return self.apply(self.session.start(self.now_s, timeout_s))

    def connect(self) -> None:
        """Start and let the glove answer Identify (and the custom pattern uploads)."""
        self.start()
        answered = 0
        while answered < len(self.sent):
            since, answered = answered, len(self.sent)
            self.answer_all(since)
            self.tick()
        assert self.session.state.value == "up"

    def submit(self, message, ticket=None) -> Output:
        return self.apply(self.session.submit(message, ticket if ticket is not None else message, self.now_s))

    def receive(self, message, seq: int = 0, delay_s: float = 0.0) -> Output:
        self.now_s += delay_s
        return self.apply(self.session.receive(protocol.encode_frame(message, seq), self.now_s))

    def receive_bytes(self, data: bytes) -> Output:
        return self.apply(self.session.receive(data, self.now_s))

    def tick(self) -> Output:
        return self.apply(self.session.tick(self.now_s))

    def run_until(self, end_s: float) -> None:
        """Tick at every deadline the session names, up to ``end_s`` (as the worker would)."""
        while True:
            due = self.session.next_deadline_s(self.now_s)
            if due > end_s:
                self.now_s = end_s
                self.tick()
                return
            if due <= self.now_s:
                # Ticked at this very time already and still due: the worker would spin.
                before = (len(self.sent), len(self.finished), len(self.events), self.session.state)
                self.tick()
                after = (len(self.sent), len(self.finished), len(self.events), self.session.state)
                assert after != before or self.session.next_deadline_s(self.now_s) > self.now_s, (
                    f"busy loop: tick({self.now_s}) did nothing and the session is due again at once")
                continue
            self.now_s = due
            self.tick()

    def run_for(self, duration_s: float) -> None:
        self.run_until(self.now_s + duration_s)

    def answer_all(self, since: int = 0, delay_s: float = 0.001) -> None:
        """The glove answers every frame sent from index ``since`` on (each ``delay_s`` later)."""
        for _, frame in list(self.sent[since:]):
            reply = glove_answer(frame)
            if reply is not None:
                self.receive(reply, frame.seq, delay_s)

    # -- what a test looks at

    def sent_messages(self, kind: type | None = None) -> list:
        return [f.message for _, f in self.sent if kind is None or isinstance(f.message, kind)]

    def last_sent(self) -> protocol.Frame:
        return self.sent[-1][1]

    def results(self, ticket) -> list:
        return [f.result for f in self.finished if f.ticket is ticket or f.ticket == ticket]

    def outcome(self, ticket) -> Outcome:
        (result,) = self.results(ticket)
        return result.outcome

    def events_of(self, kind: type) -> list:
        return [e for e in self.events if isinstance(e, kind)]


def config(**link) -> GloveLinkConfig:
    """A link config over a serial port nobody opens (the session never touches it)."""
    return GloveLinkConfig(transport=SerialTransportConfig(port="sim"), **link)


def connected(**link) -> SimulatedShell:
    shell = SimulatedShell(config(**link))
    shell.connect()
    return shell
