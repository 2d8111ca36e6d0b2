"""The glove link's errors, in a module of their own so the pure session core needs no transport
(and no pyserial) to raise them."""

from __future__ import annotations


class GloveLinkError(RuntimeError):
    """Base class of the glove link's errors."""


class GloveConnectError(GloveLinkError):
    """The glove could not be reached; the message says what to check."""


class TransportError(GloveLinkError):
    """A transport failed while in use (port gone, write failed)."""
