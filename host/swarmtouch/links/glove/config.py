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

Built on the one config engine (:func:`swarmtouch.paramsets.from_mapping`): every problem is
reported before anything is opened, as a :class:`~swarmtouch.paramsets.ConfigError` in its one
format (``glove.reply_timeout_ms: must be ..., got ... (the fix)``). Unknown keys are errors
(with the closest valid key): a typo must not silently fall back to a default. The table is flat;
its ``transport`` picks which transport dataclass its transport keys build.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar, Mapping, Union

from swarmtouch.links.glove.patterns import CustomPattern, PatternFileError, load_custom_patterns
from swarmtouch.paramsets import (ConfigError, check_ranges, from_mapping, key_path, ranged, reject_unknown_keys,
                                  require_mapping)
from swarmtouch.protocol import HEARTBEAT_PERIOD_MS, RETRY_WINDOW_MS, UART_BAUD, WATCHDOG_TIMEOUT_MS

MAX_BAUD = 4_000_000
"""Fastest serial line accepted [bit/s] (an FTDI cable does 3 Mbit/s; the glove runs 57600)."""

# The ATmega328P runs from 1.8 V to 5.5 V (datasheet 28.1); a threshold outside cannot mean anything.
SUPPLY_WARNING_RANGE_MV = (1800, 5500)


def _require(condition: bool, message: str) -> None:
    """Field checks raise ValueError (``key: must be ..., got ...``); from_mapping prefixes the table."""
    if not condition:
        raise ValueError(message)


def parse_xbee_address(text: Any, key: str = "remote") -> int:
    """Parse a 64-bit XBee address written as 16 hex digits (``0013A20040A1B2C3``).

    Spaces, colons and a ``0x`` prefix are accepted, as XCTU and labels print them.

    Raises
    ------
    ConfigError
        If it is not 16 hex digits, naming ``key``.
    """
    digits = text.strip().removeprefix("0x").removeprefix("0X").replace(" ", "").replace(":", "") \
        if isinstance(text, str) else ""
    try:
        value = int(digits, 16)
    except ValueError:
        value = -1
    if len(digits) != 16 or value < 0:
        raise ConfigError(f"{key}: must be 16 hex digits as a string, the glove XBee's SH then SL, got {text!r} "
                          "(printed on its label, e.g. remote = \"0013A20040A1B2C3\")")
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
                 f"port: must name the serial port, got {self.port!r} (e.g. port = \"/dev/ttyACM0\")")
        check_ranges(self)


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
    max_payload_bytes: int = ranged(84, ge=1, le=255, note="an XBee payload is at most 255 bytes")
    status_timeout_ms: int = ranged(500, ge=1, le=60000)
    delivery_retries: int = ranged(2, ge=0, le=10)
    max_in_flight: int = ranged(32, ge=1, le=128, note="frame ids are 1..255 and must not repeat in flight")

    def __post_init__(self) -> None:
        _require(isinstance(self.port, str) and self.port.strip() != "",
                 f"port: must name the serial port of the host XBee, got {self.port!r} (e.g. port = \"/dev/ttyUSB0\")")
        _require(isinstance(self.remote, int) and not isinstance(self.remote, bool) and 0 <= self.remote < 1 << 64,
                 f"remote: must be the glove XBee's 64-bit address, got {self.remote!r}")
        _require(self.api_mode in (1, 2) and not isinstance(self.api_mode, bool),
                 f"api_mode: must be 1 or 2, got {self.api_mode!r} (the host XBee's AP setting; "
                 "AP=0 is transparent mode: use transport = \"serial\" for that)")
        check_ranges(self)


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
    heartbeat_period_ms: int = ranged(HEARTBEAT_PERIOD_MS, ge=1, le=WATCHDOG_TIMEOUT_MS // 2,
                                      note=f"the glove stops its motors after {WATCHDOG_TIMEOUT_MS} ms without a "
                                           "frame, so one lost heartbeat must not trip it")
    probe_period_ms: int = ranged(500, ge=1, le=60_000)
    link_timeout_ms: int = ranged(1500, ge=1, le=600_000)
    reply_timeout_ms: int = ranged(300, ge=1, le=60_000)
    command_retries: int = ranged(2, ge=0, le=10)
    reconnect_period_ms: int = ranged(500, ge=1, le=60_000)
    connect_timeout_ms: int = ranged(3000, ge=1, le=600_000)
    delivery_failures_for_loss: int = ranged(3, ge=1, le=100)
    max_queued_commands: int = ranged(64, ge=1, le=10_000)
    custom_patterns: tuple[CustomPattern, ...] = ()
    supply_warning_mv: int = 0
    supply_check_period_ms: int = ranged(5000, ge=100, le=600_000)

    def __post_init__(self) -> None:
        _require(isinstance(self.transport, (SerialTransportConfig, XBeeTransportConfig)),
                 f"transport: must be a SerialTransportConfig or XBeeTransportConfig, got {self.transport!r}")
        check_ranges(self)
        low_mv, high_mv = SUPPLY_WARNING_RANGE_MV
        _require(isinstance(self.supply_warning_mv, int) and not isinstance(self.supply_warning_mv, bool)
                 and (self.supply_warning_mv == 0 or low_mv <= self.supply_warning_mv <= high_mv),
                 f"supply_warning_mv: must be 0 (no warning) or {low_mv}..{high_mv}, got {self.supply_warning_mv!r} "
                 "(millivolts: the glove's UNO runs from 1.8 to 5.5 V; e.g. 4500 for a 5 V supply)")
        _require(isinstance(self.custom_patterns, tuple) and all(isinstance(p, CustomPattern) for p in self.custom_patterns)
                 and len({p.slot for p in self.custom_patterns}) == len(self.custom_patterns),
                 "patterns: must be custom patterns with one slot each")
        _require(self.link_timeout_ms > self.probe_period_ms,
                 f"link_timeout_ms: must exceed probe_period_ms = {self.probe_period_ms}, got {self.link_timeout_ms} "
                 "(or the link is declared lost before it was probed)")
        attempts_ms = self.reply_timeout_ms * (self.command_retries + 1)
        # The glove answers a retry without executing it again only inside its retry window
        # (protocol/swarmtouch.toml): a retry after it would play a command twice.
        _require(attempts_ms < RETRY_WINDOW_MS,
                 f"reply_timeout_ms: reply_timeout_ms * (command_retries + 1) must be below the glove's retry window "
                 f"of {RETRY_WINDOW_MS} ms (retry_window_ms in protocol/swarmtouch.toml), got {self.reply_timeout_ms} * "
                 f"{self.command_retries + 1} = {attempts_ms}; lower reply_timeout_ms or command_retries")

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
    ConfigError
        Naming the key and the fix: unknown key (with the closest valid one), a key of the other
        transport, a missing required key, a wrong type or a value out of range.
    """
    table = require_mapping(table, section)
    kind = table.get("transport", "serial")
    if not isinstance(kind, str) or kind not in TRANSPORTS:
        raise ConfigError(f"{key_path(section, 'transport')}: must be one of {', '.join(map(repr, TRANSPORTS))}, "
                          f"got {kind!r}")
    transport_cls = TRANSPORTS[kind]
    transport_keys = {f.name for f in dataclasses.fields(transport_cls)}
    for key in table:
        owner = next((k for k, c in TRANSPORTS.items() if k != kind and key in {f.name for f in dataclasses.fields(c)}
                      and key not in transport_keys), None)
        if owner is not None:
            raise ConfigError(f"{key_path(section, key)}: a setting of transport = {owner!r}, not of transport = "
                              f"{kind!r}; remove it, or set transport = {owner!r}")
    reject_unknown_keys(table, ["transport", *sorted(transport_keys), *_LINK_KEYS, _PATTERNS_KEY], section)
    transport_table = {k: v for k, v in table.items() if k in transport_keys}
    if "remote" in transport_table:
        transport_table["remote"] = parse_xbee_address(transport_table["remote"], key_path(section, "remote"))
    transport = from_mapping(transport_cls, transport_table, section)
    given: dict[str, Any] = {"transport": transport}
    if _PATTERNS_KEY in table:
        given["custom_patterns"] = _load_patterns(table[_PATTERNS_KEY], key_path(section, _PATTERNS_KEY))
    link_table = {k: v for k, v in table.items() if k in _LINK_KEYS}
    return from_mapping(GloveLinkConfig, link_table, section, given=given)


def _load_patterns(value: Any, key: str) -> tuple[CustomPattern, ...]:
    if not isinstance(value, str) or not value.strip():
        raise ConfigError(f"{key}: must name a custom pattern TOML file, got {value!r} (e.g. patterns = "
                          "\"patterns.toml\"; see `swarmtouch glove define --help` for its format)")
    try:
        return tuple(load_custom_patterns(value))
    except PatternFileError as exc:
        raise ConfigError(f"{key}: {exc}") from None
