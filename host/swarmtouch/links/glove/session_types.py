"""What :class:`~swarmtouch.links.glove.session.GloveSession` shares with its shell: where the
link is (:class:`LinkState`), why a glove cannot be used, and an :class:`Output` per call.

Transport actions (:class:`Send`, :class:`Cancel`, :class:`CloseTransport`,
:class:`ReopenTransport`) are performed in order by the shell; :class:`Finished` completes a
caller's command; the rest are events for the link's callbacks.
"""

from __future__ import annotations

import dataclasses
import enum
from dataclasses import dataclass
from typing import Any

from swarmtouch.links.glove.commands import CommandResult
from swarmtouch.links.glove.patterns import CustomPattern
from swarmtouch.links.glove.errors import GloveConnectError
from swarmtouch import protocol
from swarmtouch.protocol import SCHEMA_HASH, Event, Identity

class LinkState(enum.Enum):
    """Where the link is."""

    IDLE = "idle"
    """Not connected yet."""
    CONNECTING = "connecting"
    UP = "up"
    DOWN = "down"
    """Lost; the session is re-establishing it."""
    CLOSED = "closed"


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


def firmware_version(identity: Identity) -> str:
    """The glove's firmware version as ``"1.0.0"``."""
    return f"{identity.fw_major}.{identity.fw_minor}.{identity.fw_patch}"


def mismatch_message(identity: Identity) -> str | None:
    """Why a glove that sent ``identity`` cannot be used, or None when it can."""
    if identity.schema_hash == SCHEMA_HASH and identity.protocol_version == protocol.PROTOCOL_VERSION:
        return None
    return (f"glove firmware {firmware_version(identity)} speaks protocol 0x{identity.schema_hash:08X} "
            f"(v{identity.protocol_version}), this host 0x{SCHEMA_HASH:08X} (v{protocol.PROTOCOL_VERSION}): "
            "run `make flash` to put this host's firmware on the glove")


@dataclass(frozen=True)
class Send:
    """Send ``frame`` (an encoded ``message``); report the transport's token with :meth:`GloveSession.sent`."""

    frame: bytes
    message: object
    t_s: float
    exchange: Any = dataclasses.field(default=None, repr=False, compare=False)


@dataclass(frozen=True)
class Cancel:
    """The glove answered what ``token`` carried: the transport must never send it again."""

    token: int


@dataclass(frozen=True)
class CloseTransport:
    """Close the transport (it failed, or the session ended)."""


@dataclass(frozen=True)
class ReopenTransport:
    """Try to open the failed transport again; on success call :meth:`GloveSession.transport_reopened`."""


@dataclass(frozen=True)
class Upload:
    """The ticket of a custom pattern the session defines by itself.

    ``reason`` is ``"connect"``, ``"restart"`` (the glove announced Boot) or ``"reconnect"``.
    """

    pattern: CustomPattern
    reason: str


@dataclass(frozen=True)
class Finished:
    """A command or query ended; ``ticket`` is what :meth:`GloveSession.submit` was given (None
    for the session's own Identify and supply checks, an :class:`Upload` for its custom patterns)."""

    ticket: object
    result: CommandResult


@dataclass(frozen=True)
class Connected:
    """The glove answered Identify with our protocol: the link is up."""

    identity: Identity


@dataclass(frozen=True)
class ConnectFailed:
    """Connecting failed; the session is closed."""

    error: GloveConnectError


@dataclass(frozen=True)
class LinkLost:
    reason: str


@dataclass(frozen=True)
class LinkRestored:
    identity: Identity


@dataclass(frozen=True)
class GloveRestarted:
    """The glove announced a restart (Boot): its custom patterns and unsaved calibration are gone."""

    identity: Identity | None


@dataclass(frozen=True)
class SupplyLow:
    supply_mv: int


@dataclass(frozen=True)
class GloveEvent:
    """An Event frame from the glove (STARTED, FINISHED, WATCHDOG, ...)."""

    event: Event


@dataclass
class Output:
    """What one call of the session asks its shell to do, in this order: ``actions`` (Send,
    Cancel, CloseTransport, ReopenTransport), then complete ``finished``, then ``events``."""

    actions: list = dataclasses.field(default_factory=list)
    finished: list[Finished] = dataclasses.field(default_factory=list)
    events: list = dataclasses.field(default_factory=list)

    @property
    def sends(self) -> list[Send]:
        return [a for a in self.actions if isinstance(a, Send)]

    def __bool__(self) -> bool:
        return bool(self.actions or self.finished or self.events)
