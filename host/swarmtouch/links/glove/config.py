"""Settings of the glove link, as frozen dataclasses built strictly from a config table.

The runtime config embeds one ``[glove]`` table::

    [glove]
    transport = "xbee"              # or "serial" (USB cable, or an XBee in transparent mode)
    port = "/dev/ttyUSB0"           # a device path or any pyserial URL (socket://, rfc2217://)
    baud = 57600
    remote = "0013A20040A1B2C3"     # xbee only: the glove XBee's 64-bit address (SH + SL)
    api_mode = 2                    # xbee only: the host XBee's AP setting, 1 or 2
    patterns = "my_patterns.toml"   # custom patterns defined at connect and after a glove restart
    supply_warning_mv = 4500        # warn when the glove's supply falls below this (0 = never)

    config = parse_glove_config(table)

Every problem is reported before anything is opened, as a :class:`GloveConfigError` naming
the key and the fix. Unknown keys are errors: a typo must not silently fall back to a default.
"""

from __future__ import annotations

import dataclasses
import difflib
from dataclasses import dataclass
from typing import Any, ClassVar, Mapping, Union

from swarmtouch.links.glove.patterns import CustomPattern, PatternFileError, load_custom_patterns
from swarmtouch.paramsets import check_ranges, ranged
from swarmtouch.protocol import HEARTBEAT_PERIOD_MS, UART_BAUD, WATCHDOG_TIMEOUT_MS

MAX_BAUD = 4_000_000
"""Fastest serial line accepted [bit/s] (an FTDI cable does 3 Mbit/s; the glove runs 57600)."""

# The ATmega328P runs from 1.8 V to 5.5 V (datasheet 28.1); a threshold outside cannot mean anything.
SUPPLY_WARNING_RANGE_MV = (1800, 5500)


class GloveConfigError(ValueError):
    """A glove link setting is missing, unknown or invalid; the message names the key and the fix."""


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise GloveConfigError(message)


def _positive_int(value: Any, key: str) -> None:
    _require(isinstance(value, int) and not isinstance(value, bool) and value > 0,
             f"{key} = {value!r}: expected a positive integer")


def _count(value: Any, key: str, most: int) -> None:
    _require(isinstance(value, int) and not isinstance(value, bool) and 0 <= value <= most,
             f"{key} = {value!r}: expected 0..{most}")


def parse_xbee_address(text: str, key: str = "remote") -> int:
    """Parse a 64-bit XBee address written as 16 hex digits (``0013A20040A1B2C3``).

    Spaces, colons and a ``0x`` prefix are accepted, as XCTU and labels print them.

    Raises
    ------
    GloveConfigError
        If it is not 16 hex digits, naming ``key``.
    """
    if not isinstance(text, str):
        raise GloveConfigError(f"{key} = {text!r}: expected the 64-bit address as a string of 16 hex digits")
    digits = text.strip().removeprefix("0x").removeprefix("0X").replace(" ", "").replace(":", "")
    try:
        value = int(digits, 16)
    except ValueError:
        value = -1
    _require(len(digits) == 16 and value >= 0,
             f"{key} = {text!r}: expected 16 hex digits, the glove XBee's SH then SL "
             "(printed on its label, e.g. \"0013A20040A1B2C3\")")
    return value


@dataclass(frozen=True)
class SerialTransportConfig:
    """The glove on a serial line: the UNO's USB port, or an XBee in transparent mode (AP=0).

    Attributes
    ----------
    port : str
        Device path (``/dev/ttyACM0``) or pyserial URL (``socket://localhost:7000``).
    baud : int
        Line speed [bit/s]; the firmware's UART runs at ``UART_BAUD``.
    """

    kind: ClassVar[str] = "serial"

    port: str
    baud: int = ranged(UART_BAUD, ge=1, le=MAX_BAUD)

    def __post_init__(self) -> None:
        _require(isinstance(self.port, str) and self.port.strip() != "",
                 f"port = {self.port!r}: name the serial port, e.g. port = \"/dev/ttyACM0\"")
        _positive_int(self.baud, "baud")
        check_ranges(self, GloveConfigError)


@dataclass(frozen=True)
class XBeeTransportConfig:
    """The glove through a local XBee in API mode, addressed by the glove XBee's 64-bit address.

    Attributes
    ----------
    port : str
        Where the host XBee is plugged in (device path or pyserial URL).
    remote : int
        64-bit address of the glove's XBee (its SH and SL).
    baud : int
        The host XBee's UART speed [bit/s] (its BD setting).
    api_mode : int
        1 (API) or 2 (API with escaping), the host XBee's AP setting.
    max_payload_bytes : int
        Largest RF payload of one transmission (the module's NP; 84 for an S2B in Zigbee).
        Longer glove frames are split; the glove's XBee joins them back into a byte stream.
    status_timeout_ms : int
        How long to wait for a transmission's Transmit Status before retrying it.
    delivery_retries : int
        Retransmissions of one RF packet after a failed or missing Transmit Status.
    max_in_flight : int
        Transmissions awaiting their status at once; more wait in a bounded backlog.
    """

    kind: ClassVar[str] = "xbee"

    port: str
    remote: int
    baud: int = ranged(UART_BAUD, ge=1, le=MAX_BAUD)
    api_mode: int = 2
    max_payload_bytes: int = 84
    status_timeout_ms: int = ranged(500, ge=1, le=60000)
    delivery_retries: int = 2
    max_in_flight: int = 32

    def __post_init__(self) -> None:
        _require(isinstance(self.port, str) and self.port.strip() != "",
                 f"port = {self.port!r}: name the serial port of the host XBee, e.g. port = \"/dev/ttyUSB0\"")
        _require(isinstance(self.remote, int) and 0 <= self.remote < 1 << 64,
                 f"remote = {self.remote!r}: expected the glove XBee's 64-bit address")
        _positive_int(self.baud, "baud")
        _require(self.api_mode in (1, 2) and not isinstance(self.api_mode, bool),
                 f"api_mode = {self.api_mode!r}: expected 1 or 2 (the host XBee's AP setting; "
                 "AP=0 is transparent mode: use transport = \"serial\" for that)")
        _positive_int(self.max_payload_bytes, "max_payload_bytes")
        _require(self.max_payload_bytes <= 255, f"max_payload_bytes = {self.max_payload_bytes}: an XBee payload is at most 255 bytes")
        _positive_int(self.status_timeout_ms, "status_timeout_ms")
        _count(self.delivery_retries, "delivery_retries", 10)
        _positive_int(self.max_in_flight, "max_in_flight")
        _require(self.max_in_flight <= 128,
                 f"max_in_flight = {self.max_in_flight}: at most 128 (frame ids are 1..255 and must not repeat in flight)")
        check_ranges(self, GloveConfigError)


TransportConfig = Union[SerialTransportConfig, XBeeTransportConfig]

TRANSPORTS: dict[str, type] = {c.kind: c for c in (SerialTransportConfig, XBeeTransportConfig)}


@dataclass(frozen=True)
class GloveLinkConfig:
    """How the host keeps the glove link alive; the transport says how it reaches the glove.

    Attributes
    ----------
    transport : SerialTransportConfig or XBeeTransportConfig
        How bytes reach the glove.
    heartbeat_period_ms : int
        Longest silence towards the glove; the glove's watchdog stops the motors after
        ``WATCHDOG_TIMEOUT_MS`` without a valid frame.
    probe_period_ms : int
        A Ping is sent when nothing has come from the glove for this long (heartbeats get no reply).
    link_timeout_ms : int
        Nothing from the glove for this long: the link is lost.
    reply_timeout_ms : int
        How long one attempt of a command or query waits for its reply.
    command_retries : int
        Attempts after the first before a command or query fails.
    reconnect_period_ms : int
        While the link is lost, how often to reopen the transport (if it failed) and ask the
        glove who it is.
    connect_timeout_ms : int
        How long :meth:`GloveLink.connect` waits for the glove to answer.
    delivery_failures_for_loss : int
        Consecutive XBee delivery failures that count as a lost link without waiting for
        ``link_timeout_ms``.
    max_queued_commands : int
        Commands waiting to be sent; beyond this a new command fails at once (never blocks).
    custom_patterns : tuple of CustomPattern
        Defined on the glove at connect and again whenever it restarted or the link came back
        (they live in its RAM). The config key is ``patterns``: a custom pattern TOML file.
    supply_warning_mv : int
        Warn (log and ``on_supply_low``) when the glove's measured supply falls below this; 0 = never.
    supply_check_period_ms : int
        How often the link asks the glove's Status for its supply while a warning threshold is set.
    """

    transport: TransportConfig
    heartbeat_period_ms: int = HEARTBEAT_PERIOD_MS
    probe_period_ms: int = ranged(500, ge=1, le=60_000)
    link_timeout_ms: int = ranged(1500, ge=1, le=600_000)
    reply_timeout_ms: int = ranged(300, ge=1, le=60_000)
    command_retries: int = 2
    reconnect_period_ms: int = ranged(500, ge=1, le=60_000)
    connect_timeout_ms: int = ranged(3000, ge=1, le=600_000)
    delivery_failures_for_loss: int = ranged(3, ge=1, le=100)
    max_queued_commands: int = ranged(64, ge=1, le=10_000)
    custom_patterns: tuple[CustomPattern, ...] = ()
    supply_warning_mv: int = 0
    supply_check_period_ms: int = ranged(5000, ge=100, le=600_000)

    def __post_init__(self) -> None:
        _require(isinstance(self.transport, (SerialTransportConfig, XBeeTransportConfig)),
                 f"transport = {self.transport!r}: expected a SerialTransportConfig or XBeeTransportConfig")
        for name in ("heartbeat_period_ms", "probe_period_ms", "link_timeout_ms", "reply_timeout_ms",
                     "reconnect_period_ms", "connect_timeout_ms", "delivery_failures_for_loss", "max_queued_commands",
                     "supply_check_period_ms"):
            _positive_int(getattr(self, name), name)
        low_mv, high_mv = SUPPLY_WARNING_RANGE_MV
        _require(isinstance(self.supply_warning_mv, int) and not isinstance(self.supply_warning_mv, bool)
                 and (self.supply_warning_mv == 0 or low_mv <= self.supply_warning_mv <= high_mv),
                 f"supply_warning_mv = {self.supply_warning_mv!r}: expected 0 (no warning) or {low_mv}..{high_mv} "
                 "millivolts (the glove's UNO runs from 1.8 to 5.5 V; e.g. 4500 for a 5 V supply)")
        _require(isinstance(self.custom_patterns, tuple) and all(isinstance(p, CustomPattern) for p in self.custom_patterns)
                 and len({p.slot for p in self.custom_patterns}) == len(self.custom_patterns),
                 "patterns: expected custom patterns with one slot each")
        _count(self.command_retries, "command_retries", 10)
        check_ranges(self, GloveConfigError)
        limit_ms = WATCHDOG_TIMEOUT_MS // 2
        _require(self.heartbeat_period_ms <= limit_ms,
                 f"heartbeat_period_ms = {self.heartbeat_period_ms}: the glove stops its motors after "
                 f"{WATCHDOG_TIMEOUT_MS} ms without a frame, so one lost heartbeat must not trip it: use at most {limit_ms}")
        _require(self.link_timeout_ms > self.probe_period_ms,
                 f"link_timeout_ms = {self.link_timeout_ms} must exceed probe_period_ms = {self.probe_period_ms}, "
                 "or the link is declared lost before it was probed")

    @property
    def port(self) -> str:
        """The transport's port, for messages."""
        return self.transport.port


_LINK_KEYS = tuple(f.name for f in dataclasses.fields(GloveLinkConfig) if f.name not in ("transport", "custom_patterns"))
_PATTERNS_KEY = "patterns"  # a custom pattern file, loaded into custom_patterns


def parse_glove_config(table: Mapping[str, Any], *, section: str = "glove") -> GloveLinkConfig:
    """Build a :class:`GloveLinkConfig` from a flat config table, rejecting anything doubtful.

    Parameters
    ----------
    table : Mapping
        ``transport`` (``"serial"`` or ``"xbee"``), that transport's keys and the link's keys.
    section : str
        Name of the table in the config file, used in messages.

    Returns
    -------
    GloveLinkConfig

    Raises
    ------
    GloveConfigError
        Naming the key and the fix: unknown key (with the closest valid one), a key of the other
        transport, a missing required key, a wrong type or a value out of range.
    """
    if not isinstance(table, Mapping):
        raise GloveConfigError(f"[{section}] must be a table of settings, got {table!r}")
    kind = table.get("transport", "serial")
    if kind not in TRANSPORTS:
        raise GloveConfigError(f"{section}.transport = {kind!r}: expected one of {', '.join(map(repr, TRANSPORTS))}")
    transport_cls = TRANSPORTS[kind]
    transport_keys = [f.name for f in dataclasses.fields(transport_cls)]
    other_keys = {f.name for c in TRANSPORTS.values() if c is not transport_cls for f in dataclasses.fields(c)}
    valid = sorted({"transport", _PATTERNS_KEY, *transport_keys, *_LINK_KEYS})
    transport_args: dict[str, Any] = {}
    link_args: dict[str, Any] = {}
    for key, value in table.items():
        if key == "transport":
            continue
        if key == _PATTERNS_KEY:
            link_args["custom_patterns"] = _load_patterns(value, f"{section}.{key}")
        elif key in transport_keys:
            transport_args[key] = value
        elif key in _LINK_KEYS:
            link_args[key] = value
        elif key in other_keys:
            raise GloveConfigError(f"{section}.{key} is a setting of another transport, not of transport = {kind!r}: "
                                   f"remove it, or set transport to the one you mean")
        else:
            close = difflib.get_close_matches(str(key), valid, n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise GloveConfigError(f"{section}.{key}: unknown setting; {hint}valid settings here are: {', '.join(valid)}")
    for f in dataclasses.fields(transport_cls):
        if f.default is dataclasses.MISSING and f.name not in transport_args:
            raise GloveConfigError(f"{section}.{f.name} is required for transport = {kind!r}: add `{f.name} = ...`")
    if "remote" in transport_args:
        transport_args["remote"] = parse_xbee_address(transport_args["remote"], f"{section}.remote")
    try:
        return GloveLinkConfig(transport=transport_cls(**transport_args), **link_args)
    except GloveConfigError as exc:
        raise GloveConfigError(f"{section}.{exc}") from None


def _load_patterns(value: Any, key: str) -> tuple[CustomPattern, ...]:
    if not isinstance(value, str) or not value.strip():
        raise GloveConfigError(f"{key} = {value!r}: name a custom pattern TOML file, e.g. {key.split('.')[-1]} = "
                               "\"patterns.toml\" (see `swarmtouch glove define --help` for its format)")
    try:
        return tuple(load_custom_patterns(value))
    except PatternFileError as exc:
        raise GloveConfigError(f"{key}: {exc}") from None
