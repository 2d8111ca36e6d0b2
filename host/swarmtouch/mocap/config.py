"""Build a source's frozen config dataclass from a plain mapping (a TOML table), strictly.

Every problem is reported before anything connects, as a :class:`MocapConfigError` that names
the offending key (``mocap.command_port``) and says how to fix it. Unknown keys are errors, not
silently ignored, because a typo in a safety-relevant setting must not fall back to a default.
"""

from __future__ import annotations

from typing import Any, Mapping, TypeVar

from swarmtouch import paramsets
from swarmtouch.paramsets import ConfigError

T = TypeVar("T")


class MocapError(RuntimeError):
    """Base class of every motion-capture error this package raises."""


class MocapConfigError(MocapError, ConfigError):
    """A mocap configuration value is missing, unknown or invalid; the message says the fix."""


def from_mapping(cls: type[T], mapping: Mapping[str, Any], *, section: str, ignore: tuple[str, ...] = ()) -> T:
    """Build the frozen dataclass ``cls`` from ``mapping`` with SwarmTouch's one config engine
    (:func:`swarmtouch.paramsets.from_mapping`), raising :class:`MocapConfigError`.

    ``section`` names the table in errors (``"mocap"``); ``ignore`` lists keys the caller
    consumes (such as ``type``). ``__post_init__`` range checks raise ``ValueError`` whose message
    starts with the field name (see :func:`require`).
    """
    try:
        return paramsets.from_mapping(cls, mapping, section, ignore=ignore)
    except ConfigError as exc:
        raise MocapConfigError(str(exc)) from None


def require(condition: bool, message: str) -> None:
    """Raise ``ValueError(message)`` unless ``condition``; for ``__post_init__`` range checks.

    ``message`` is the one format, the field name first (``"rate_hz: must be > 0, got 0"``), so that
    :func:`from_mapping` can prefix the section.
    """
    if not condition:
        raise ValueError(message)
