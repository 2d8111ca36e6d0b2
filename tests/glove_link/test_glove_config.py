"""The [glove] config table: defaults, strict keys and every error naming its key and fix."""

from __future__ import annotations

import dataclasses

import pytest

from swarmtouch import protocol
from swarmtouch.links.glove.config import (
    GloveLinkConfig,
    SerialTransportConfig,
    XBeeTransportConfig,
    parse_glove_config,
    parse_xbee_address,
)
from swarmtouch.paramsets import ConfigError


def test_serial_is_the_default_transport_at_the_spec_baud():
    config = parse_glove_config({"port": "/dev/ttyACM0"})
    assert config.transport == SerialTransportConfig("/dev/ttyACM0", protocol.UART_BAUD)
    assert config.heartbeat_period_ms == protocol.HEARTBEAT_PERIOD_MS


def test_xbee_table_builds_the_xbee_transport_with_the_parsed_address():
    config = parse_glove_config({"transport": "xbee", "port": "/dev/ttyUSB0", "remote": "0013A200 40A1B2C3",
                                 "api_mode": 1, "reply_timeout_ms": 400})
    assert config.transport == XBeeTransportConfig("/dev/ttyUSB0", 0x0013A20040A1B2C3, api_mode=1)
    assert config.reply_timeout_ms == 400


def test_config_is_frozen():
    config = parse_glove_config({"port": "/dev/ttyACM0"})
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.heartbeat_period_ms = 1


@pytest.mark.parametrize("table, message", [
    ({"port": "/dev/ttyACM0", "baudrate": 57600}, "glove.baudrate: unknown key; did you mean 'baud'? known keys: "),
    ({"port": "/dev/ttyACM0", "remote": "0013A20040A1B2C3"},
     "glove.remote: a setting of transport = 'xbee', not of transport = 'serial'; remove it, or set transport = 'xbee'"),
    ({"transport": "radio", "port": "x"}, "glove.transport: must be one of 'serial', 'xbee', got 'radio'"),
    ({"transport": "xbee", "port": "/dev/ttyUSB0"}, "glove.remote: missing; add `remote = ...` to [glove]"),
    ({}, "glove.port: missing; add `port = ...` to [glove]"),
    ({"transport": "xbee", "port": "p", "remote": "13A200"},
     "glove.remote: must be 16 hex digits as a string, the glove XBee's SH then SL, got '13A200'"),
    ({"transport": "xbee", "port": "p", "remote": 0x13A200},
     "glove.remote: must be 16 hex digits as a string, the glove XBee's SH then SL, got 1286656"),
    ({"transport": "xbee", "port": "p", "remote": "0013A20040A1B2C3", "api_mode": 0},
     "glove.api_mode: must be 1 or 2, got 0 (the host XBee's AP setting; AP=0 is transparent mode: "
     "use transport = \"serial\" for that)"),
    ({"transport": "xbee", "port": "p", "remote": "0013A20040A1B2C3", "max_payload_bytes": 300},
     "glove.max_payload_bytes: must be >= 1 and <= 255, got 300 (an XBee payload is at most 255 bytes)"),
    ({"port": "/dev/ttyACM0", "heartbeat_period_ms": 900}, "glove.heartbeat_period_ms: must be >= 1 and <= 500, got "
                                                           "900 (the glove stops its motors after 1000 ms without a frame"),
    ({"port": "/dev/ttyACM0", "baud": "fast"}, "glove.baud: must be a whole number, got 'fast'"),
    ({"port": "/dev/ttyACM0", "reply_timeout_ms": True}, "glove.reply_timeout_ms: must be a whole number, got True"),
    ({"port": "/dev/ttyACM0", "command_retries": 11}, "glove.command_retries: must be >= 0 and <= 10, got 11"),
    ({"port": "/dev/ttyACM0", "link_timeout_ms": 400}, "glove.link_timeout_ms: must exceed probe_period_ms = 500, "
                                                       "got 400"),
    ({"port": ""}, "glove.port: must name the serial port, got ''"),
    ({"port": "/dev/ttyACM0", "patterns": 3}, "glove.patterns: must name a custom pattern TOML file, got 3"),
    ("port = 1", "glove: must be a table of keys, got str"),
])
def test_bad_settings_are_rejected_naming_the_key_and_the_fix(table, message):
    with pytest.raises(ConfigError) as caught:
        parse_glove_config(table)
    assert message in str(caught.value)
    assert str(caught.value).startswith("glove")


def test_section_name_appears_in_messages():
    with pytest.raises(ConfigError, match=r"^haptics\.baudrate"):
        parse_glove_config({"port": "p", "baudrate": 1}, section="haptics")


def test_addresses_are_accepted_as_printed_on_labels_and_by_xctu():
    assert parse_xbee_address("0x0013A20040A1B2C3") == parse_xbee_address("00:13:A2:00:40:A1:B2:C3") == 0x0013A20040A1B2C3


def test_config_built_in_code_is_checked_too():
    with pytest.raises(ValueError, match=r"^max_in_flight: must be >= 1 and <= 128, got 500"):
        GloveLinkConfig(XBeeTransportConfig("p", 1, max_in_flight=500))


@pytest.mark.parametrize("reply_timeout_ms, command_retries", [(700, 2), (1000, 1), (2000, 0), (200, 9)])
def test_a_link_config_whose_retries_outlast_the_gloves_retry_window_is_refused(reply_timeout_ms, command_retries):
    """A retry after the firmware's retry window would play the command twice (spec: retry_window_ms)."""
    total_ms = reply_timeout_ms * (command_retries + 1)
    assert total_ms >= protocol.RETRY_WINDOW_MS
    with pytest.raises(ConfigError) as caught:
        parse_glove_config({"port": "p", "reply_timeout_ms": reply_timeout_ms, "command_retries": command_retries})
    assert str(caught.value) == (
        f"glove.reply_timeout_ms: reply_timeout_ms * (command_retries + 1) must be below the glove's retry window of "
        f"{protocol.RETRY_WINDOW_MS} ms (retry_window_ms in protocol/swarmtouch.toml), got {reply_timeout_ms} * "
        f"{command_retries + 1} = {total_ms}; lower reply_timeout_ms or command_retries")


def test_the_longest_retries_inside_the_window_are_accepted():
    config = parse_glove_config({"port": "p", "reply_timeout_ms": 666, "command_retries": 2})
    assert config.reply_timeout_ms * (config.command_retries + 1) < protocol.RETRY_WINDOW_MS
