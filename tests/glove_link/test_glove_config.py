"""The [glove] config table: defaults, strict keys and every error naming its key and fix."""

from __future__ import annotations

import dataclasses

import pytest

from swarmtouch import protocol
from swarmtouch.links.glove.config import (
    GloveConfigError,
    GloveLinkConfig,
    SerialTransportConfig,
    XBeeTransportConfig,
    parse_glove_config,
    parse_xbee_address,
)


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
    ({"port": "/dev/ttyACM0", "baudrate": 57600}, "glove.baudrate: unknown setting; did you mean 'baud'?"),
    ({"port": "/dev/ttyACM0", "remote": "0013A20040A1B2C3"},
     "glove.remote is a setting of another transport, not of transport = 'serial'"),
    ({"transport": "radio", "port": "x"}, "glove.transport = 'radio': expected one of 'serial', 'xbee'"),
    ({"transport": "xbee", "port": "/dev/ttyUSB0"}, "glove.remote is required for transport = 'xbee'"),
    ({}, "glove.port is required"),
    ({"transport": "xbee", "port": "p", "remote": "13A200"}, "glove.remote = '13A200': expected 16 hex digits"),
    ({"transport": "xbee", "port": "p", "remote": "0013A20040A1B2C3", "api_mode": 0},
     "glove.api_mode = 0: expected 1 or 2 (the host XBee's AP setting; AP=0 is transparent mode: "
     "use transport = \"serial\" for that)"),
    ({"port": "/dev/ttyACM0", "heartbeat_period_ms": 900}, "glove.heartbeat_period_ms = 900: the glove stops its "
                                                           "motors after 1000 ms without a frame"),
    ({"port": "/dev/ttyACM0", "baud": "fast"}, "glove.baud = 'fast': expected a positive integer"),
    ({"port": "/dev/ttyACM0", "reply_timeout_ms": True}, "glove.reply_timeout_ms = True: expected a positive integer"),
    ({"port": "/dev/ttyACM0", "link_timeout_ms": 400}, "glove.link_timeout_ms = 400 must exceed probe_period_ms"),
    ({"port": ""}, "glove.port = '': name the serial port"),
])
def test_bad_settings_are_rejected_naming_the_key_and_the_fix(table, message):
    with pytest.raises(GloveConfigError) as caught:
        parse_glove_config(table)
    assert message in str(caught.value)


def test_section_name_appears_in_messages():
    with pytest.raises(GloveConfigError, match=r"^haptics\.baudrate"):
        parse_glove_config({"port": "p", "baudrate": 1}, section="haptics")


def test_addresses_are_accepted_as_printed_on_labels_and_by_xctu():
    assert parse_xbee_address("0x0013A20040A1B2C3") == parse_xbee_address("00:13:A2:00:40:A1:B2:C3") == 0x0013A20040A1B2C3


def test_config_built_in_code_is_checked_too():
    with pytest.raises(GloveConfigError, match="max_in_flight = 500"):
        GloveLinkConfig(XBeeTransportConfig("p", 1, max_in_flight=500))
