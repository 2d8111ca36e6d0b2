"""The study's patterns on the glove: play one, know when it started and when it ended.

Wraps a :class:`~swarmtouch.links.glove.GloveLink`: hands it the custom patterns (the link
defines them at connect and again after the glove restarted or was away, since they live in its
RAM: the same mechanism as in flights), plays a pattern and returns its onset, and
collects the glove's Event frames so the trial loop can ask whether a presentation has ended.

The onset is the host's monotonic time at which the link's worker received the glove's Ack of
the Play command. The firmware switches the first motors on and only then encodes the Ack
(then its STARTED event), so the onset lags the physical one by the Ack's way back: a few ms
over USB, the radio's latency and packetisation over XBee (``bench/bench_study_onset.py``
measures both against the emulator's motor clock).
"""

from __future__ import annotations

import dataclasses
import threading
import time
from dataclasses import dataclass
from typing import Callable, Sequence

from swarmtouch import protocol
from swarmtouch.links.glove.link import GloveConnectError, GloveLink
from swarmtouch.links.glove.commands import CommandResult, Outcome
from swarmtouch.links.glove.config import GloveLinkConfig
from swarmtouch.links.glove.patterns import CustomPattern
from swarmtouch.protocol import EventKind, Identity
from swarmtouch.study.patterns import StudyPattern

_ENDS = (EventKind.FINISHED, EventKind.PREEMPTED, EventKind.STOPPED, EventKind.WATCHDOG)
_REPLY_TIMEOUT_S = 5.0


class StimulusError(Exception):
    """The glove did not confirm a pattern (refused, no answer); the message says why.

    Attributes
    ----------
    sent : bool
        The Play left the host and the glove did not refuse it: it may have played it.
    started : bool
        ... and the glove's STARTED event of it came (only its Ack was lost): it played it.
    """

    def __init__(self, message: str, *, sent: bool = False, started: bool = False) -> None:
        super().__init__(message)
        self.sent = sent
        self.started = started


class LinkDown(StimulusError):
    """The glove link is lost; wait until :attr:`GloveStimulus.link_down` is None again."""


@dataclass(frozen=True)
class Onset:
    """One presentation's start.

    Attributes
    ----------
    t_s : float
        ``time.monotonic()`` when the glove's Ack arrived [s].
    mark : int
        Index of the first glove event that can belong to this presentation.
    """

    t_s: float
    mark: int


class GloveStimulus:
    """Plays study patterns on the glove.

    Parameters
    ----------
    config : GloveLinkConfig
    patterns : sequence of StudyPattern
        The custom ones among them join the config's ``custom_patterns`` (replacing any in the
        same slot): the link defines them on :meth:`connect` and after a restart or reconnect.
    link_factory : callable
        ``GloveLink``-like class (its keyword callbacks are ``on_event``, ``on_link_lost``,
        ``on_link_restored``).
    """

    def __init__(self, config: GloveLinkConfig, patterns: Sequence[StudyPattern],
                 link_factory: Callable[..., GloveLink] = GloveLink) -> None:
        self._patterns = tuple(patterns)
        self._cond = threading.Condition()
        self._events: list[protocol.Event] = []
        self._down_reason: str | None = None
        slots = {p.slot: p for p in config.custom_patterns}
        slots.update((p.slot, CustomPattern(p.slot, p.name, p.steps)) for p in self._patterns if p.slot is not None)
        config = dataclasses.replace(config, custom_patterns=tuple(slots[s] for s in sorted(slots)))
        self._link = link_factory(config, on_event=self._on_event, on_link_lost=self._on_lost,
                                  on_link_restored=self._on_restored)

    @property
    def link(self) -> GloveLink:
        return self._link

    @property
    def link_down(self) -> str | None:
        """Why the link is lost, or None while it is up."""
        return self._down_reason

    def describe(self) -> str:
        """Where the glove is, for people."""
        transport = self._link.transport
        return transport.describe() if transport is not None else str(self._link.config.port)

    def connect(self) -> Identity:
        """Connect; the link defines the custom patterns before it returns.

        Raises
        ------
        GloveConnectError
            With the link's message (also when the glove refuses a custom pattern).
        """
        return self._link.connect()

    def upload(self) -> None:
        """Define every custom pattern on the glove again (the link does so itself after a restart)."""
        for pattern in self._link.config.custom_patterns:
            result = self._link.define_pattern(pattern.slot, pattern.steps).wait(_REPLY_TIMEOUT_S)
            self._require(result, f"define {pattern.name} in slot {pattern.slot}")

    def ensure_ready(self) -> None:
        """Raises LinkDown while the link is lost (once back, the link has defined the patterns again)."""
        if self._down_reason is not None:
            raise LinkDown(self._down_reason)

    def present(self, pattern: StudyPattern, _retry: bool = True) -> Onset:
        """Play ``pattern`` once and return when the glove has acknowledged it.

        Raises
        ------
        LinkDown
            While the link is lost.
        StimulusError
            If the glove refused it or did not answer.
        """
        self.ensure_ready()
        with self._cond:
            mark = len(self._events)
        handle = self._link.play(pattern.pattern_id, repeat=1)
        result = handle.wait(_REPLY_TIMEOUT_S)
        if result is not None and result.nack_reason is protocol.NackReason.EMPTY_SLOT and _retry:
            self.upload()  # the glove restarted without the link noticing: its RAM slots are empty
            return self.present(pattern, _retry=False)
        try:
            self._require(result, f"play {pattern.name}")
        except StimulusError as exc:
            # Sent, not refused, no Ack (every reply lost, or the link went down on the way):
            # the glove may have played it; its STARTED event, if it came, says it did.
            exc.sent = result is None or (result.attempts > 0 and result.outcome is not Outcome.NACKED)
            exc.started = exc.sent and self._started(Onset(0.0, mark), pattern) is not None
            raise
        return Onset(handle.submitted_s + result.latency_s, mark)

    def started_ms(self, onset: Onset, pattern: StudyPattern, timeout_s: float = 0.0) -> int | None:
        """The glove's clock in the STARTED event of this presentation.

        The event follows the Ack on the same line, so it is normally there by the time anyone
        answers; waits up to ``timeout_s`` for it, then None (an event lost on the radio).
        """
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while (started := self._started(onset, pattern)) is None:
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cond.wait(left)
        return started[1].uptime_ms

    def ended(self, onset: Onset, pattern: StudyPattern) -> bool:
        """Whether this presentation has ended (finished, stopped, preempted or cut by the watchdog).

        Only events after its STARTED count: the end of an earlier play of the same pattern
        (preempted by this one) comes before it.
        """
        started = self._started(onset, pattern)
        if started is None:
            return False
        with self._cond:
            return any(e.pattern == pattern.pattern_id and e.kind in _ENDS for e in self._events[started[0] + 1:])

    def stop(self) -> None:
        """Stop whatever plays; waits briefly for the Ack (the watchdog covers a lost link)."""
        if self._down_reason is None:
            self._link.stop().wait(1.0)

    def close(self) -> None:
        self._link.close()

    def wait_for_event(self, timeout_s: float) -> None:
        """Sleep until the next glove event or link change, at most ``timeout_s``."""
        with self._cond:
            self._cond.wait(timeout_s)

    # ------------------------------------------------------------------ link callbacks

    def _started(self, onset: Onset, pattern: StudyPattern) -> tuple[int, protocol.Event] | None:
        with self._cond:
            for index in range(onset.mark, len(self._events)):
                event = self._events[index]
                if event.pattern == pattern.pattern_id and event.kind == EventKind.STARTED:
                    return index, event
        return None

    def _on_event(self, event: protocol.Event) -> None:
        with self._cond:
            self._events.append(event)
            self._cond.notify_all()

    def _on_lost(self, reason: str) -> None:
        with self._cond:
            self._down_reason = reason
            self._cond.notify_all()

    def _on_restored(self, identity: Identity) -> None:
        with self._cond:
            self._down_reason = None
            self._cond.notify_all()

    def _require(self, result: CommandResult | None, what: str) -> None:
        if result is not None and result.outcome is Outcome.LINK_DOWN:
            raise LinkDown(result.detail)
        if result is None:
            raise StimulusError(f"{what}: no answer from the glove within {_REPLY_TIMEOUT_S:.0f} s")
        if not result.ok:
            raise StimulusError(f"{what}: {result.detail or result.outcome.value}")


__all__ = ["GloveStimulus", "GloveConnectError", "LinkDown", "Onset", "StimulusError"]
