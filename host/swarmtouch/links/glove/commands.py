"""What a glove command returns to its caller: a handle now, a result once the glove answered."""

from __future__ import annotations

import enum
import threading
import time
from dataclasses import dataclass

from swarmtouch.protocol import NackReason


class Outcome(enum.Enum):
    """How a command or query ended."""

    ACKED = "acked"
    """The glove accepted it (or, for a query, answered)."""
    NACKED = "nacked"
    """The glove refused it; see :attr:`CommandResult.nack_reason`."""
    TIMED_OUT = "timed_out"
    """No reply after every attempt."""
    DELIVERY_FAILED = "delivery_failed"
    """The radio could not deliver it (the XBee reported a failure after its retries)."""
    LINK_DOWN = "link_down"
    """The link was lost before or while it was sent."""
    QUEUE_FULL = "queue_full"
    """Too many commands were waiting; it was never sent."""
    CLOSED = "closed"
    """The link was closed."""


@dataclass(frozen=True)
class CommandResult:
    """The end of one command.

    Attributes
    ----------
    outcome : Outcome
    message : object
        The protocol message that was sent.
    reply : object or None
        The glove's reply (Ack, Nack, Status, Pong, ...).
    nack_reason : NackReason or None
        Why the glove refused it.
    detail : str
        What went wrong, for people (empty when acked).
    attempts : int
        Times it was sent.
    latency_s : float
        From the call to the end [s].
    """

    outcome: Outcome
    message: object
    reply: object | None = None
    nack_reason: NackReason | None = None
    detail: str = ""
    attempts: int = 0
    latency_s: float = 0.0

    @property
    def ok(self) -> bool:
        """Whether the glove accepted it."""
        return self.outcome is Outcome.ACKED


class CommandHandle:
    """Returned at once by the link's commands; completed by the link's worker thread.

    The caller may ignore it, poll :meth:`done`, or :meth:`wait` for the result.
    """

    def __init__(self, message: object) -> None:
        self.message = message
        self.submitted_s = time.monotonic()
        self._done = threading.Event()
        self._result: CommandResult | None = None

    def done(self) -> bool:
        """Whether the result is known."""
        return self._done.is_set()

    @property
    def result(self) -> CommandResult | None:
        """The result, or None while the command is under way."""
        return self._result

    def wait(self, timeout_s: float | None = None) -> CommandResult | None:
        """Block until the result is known (at most ``timeout_s``); None if it is not yet."""
        self._done.wait(timeout_s)
        return self._result

    def _complete(self, outcome: Outcome, *, reply: object | None = None, nack_reason: NackReason | None = None,
                  detail: str = "", attempts: int = 0) -> bool:
        """Set the result once; later calls are ignored. Returns whether this call set it."""
        if self._done.is_set():
            return False
        self._result = CommandResult(outcome, self.message, reply, nack_reason, detail, attempts,
                                     time.monotonic() - self.submitted_s)
        self._done.set()
        return True
