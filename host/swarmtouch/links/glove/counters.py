"""The glove link's counters: what it sent, received, retried and dropped, and why."""

from __future__ import annotations

import collections
import threading
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping


@dataclass(frozen=True)
class LinkCounters:
    """What the link has done since it was created (a snapshot).

    Attributes
    ----------
    frames_sent, frames_received : Mapping[str, int]
        Good frames by message name.
    acks : int
    nacks : Mapping[str, int]
        Refusals by :class:`NackReason` name.
    retries : int
        Commands and queries sent again after a missing reply.
    reply_timeouts : int
        Commands and queries that got no reply after every attempt.
    delivery_failures : int
        Frames the transport reported it could not deliver (XBee, after its own retries).
    deliveries_unconfirmed : int
        Frames whose delivery the XBee never confirmed and did not retry because a newer frame
        had gone out (a retransmission must not overtake it); not failures.
    drops : Mapping[str, int]
        Frames and commands thrown away, by reason: the frame decoder's (``bad_crc``, ...),
        ``unmatched_reply`` (a late reply), ``queue_full``, ``link_down``.
    events : Mapping[str, int]
        Glove events by :class:`EventKind` name.
    link_losses, reconnects : int
    glove_restarts : int
        Times the glove announced a restart (its Boot message) while the link was up.
    identity_replies : int
        Identity frames nobody asked for while the link was up: the glove's answer to a frame
        with a foreign schema hash (garbage that passed the CRC); not restarts.
    custom_uploads : int
        Custom patterns defined by the link itself (at connect, after a restart or a reconnect).
    supply_warnings : int
        Times the glove's supply fell below ``supply_warning_mv``.
    callback_errors : int
        Exceptions raised by user callbacks (logged, never propagated).
    transport : Mapping[str, int]
        The transport's own counters (XBee: retries, delivery failures by status, ...).
    """

    frames_sent: Mapping[str, int] = field(default_factory=dict)
    frames_received: Mapping[str, int] = field(default_factory=dict)
    acks: int = 0
    nacks: Mapping[str, int] = field(default_factory=dict)
    retries: int = 0
    reply_timeouts: int = 0
    delivery_failures: int = 0
    deliveries_unconfirmed: int = 0
    drops: Mapping[str, int] = field(default_factory=dict)
    events: Mapping[str, int] = field(default_factory=dict)
    link_losses: int = 0
    reconnects: int = 0
    glove_restarts: int = 0
    identity_replies: int = 0
    custom_uploads: int = 0
    supply_warnings: int = 0
    callback_errors: int = 0
    transport: Mapping[str, int] = field(default_factory=dict)

    @property
    def frames_sent_total(self) -> int:
        return sum(self.frames_sent.values())

    @property
    def frames_received_total(self) -> int:
        return sum(self.frames_received.values())


class Stats:
    """The worker's counters, readable from any thread."""

    _GROUPS = ("frames_sent", "frames_received", "nacks", "drops", "events")
    _SCALARS = ("acks", "retries", "reply_timeouts", "delivery_failures", "deliveries_unconfirmed", "link_losses",
                "reconnects", "glove_restarts", "identity_replies", "custom_uploads", "supply_warnings",
                "callback_errors")

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._groups = {g: collections.Counter() for g in self._GROUPS}
        self._scalars = dict.fromkeys(self._SCALARS, 0)

    def add(self, name: str, key: str | None = None, n: int = 1) -> None:
        with self._lock:
            if key is None:
                self._scalars[name] += n
            else:
                self._groups[name][key] += n

    def snapshot(self, transport: Mapping[str, int]) -> LinkCounters:
        with self._lock:
            groups = {g: MappingProxyType(dict(c)) for g, c in self._groups.items()}
            return LinkCounters(**groups, **self._scalars, transport=MappingProxyType(dict(transport)))
