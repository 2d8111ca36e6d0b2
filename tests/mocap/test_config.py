"""Source configs are validated before anything connects, with errors that name key and fix."""

from __future__ import annotations

import pytest

from swarmtouch.mocap import MocapConfigError, parse_source_config
from swarmtouch.mocap.natnet_source import NatNetConfig


def test_valid_natnet_table_becomes_a_frozen_config():
    config = parse_source_config({"type": "natnet", "server_ip": "10.0.0.5", "multicast": False, "data_port": 1511})
    assert config.kind == "natnet"
    assert config.settings == NatNetConfig(server_ip="10.0.0.5", multicast=False)
    with pytest.raises(AttributeError):
        config.settings.server_ip = "1.1.1.1"


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({}, r"mocap\.type: missing; add `type = \.\.\.`, one of motioncapture, natnet, replay, rosbag, synthetic"),
        ({"type": "optitrack"}, r"mocap\.type: unknown mocap source 'optitrack'; choose one of motioncapture"),
        ({"type": "natnet", "comand_port": 1510}, r"mocap\.comand_port: unknown key; did you mean 'command_port'\?"),
        ({"type": "natnet", "multicast": "yes"}, r"mocap\.multicast: must be true or false, got 'yes'"),
        ({"type": "natnet", "command_port": 1510.5}, r"mocap\.command_port: must be a whole number, got 1510\.5"),
        ({"type": "natnet", "command_port": 70000}, r"mocap\.command_port: must be a UDP port, 1-65535, got 70000$"),
        ({"type": "natnet", "server_ip": "motive.local"}, r"mocap\.server_ip: must be an IPv4 address like 192\.168\.1\.10, got 'motive\.local'$"),
        ({"type": "natnet", "multicast_address": "10.0.0.1"}, r"mocap\.multicast_address: must be a multicast group .*, got '10\.0\.0\.1'$"),
        ({"type": "natnet", "up_axis": "x"}, r"mocap\.up_axis: must be one of 'z', 'y', got 'x'"),
        ({"type": "motioncapture"}, r"mocap\.backend: missing; add `backend = \.\.\.` to \[mocap\]"),
        ({"type": "motioncapture", "backend": "kinect"}, r"mocap\.backend: must be one of 'vicon', .*, got 'kinect'$"),
        ({"type": "motioncapture", "backend": "vicon", "options": {"port": 801}}, r"mocap\.options\.port: must be a string, got 801"),
        ({"type": "synthetic", "hand": "circle"}, r"mocap\.hand: must be one of 'sweep', 'figure8', 'hold', got 'circle'$"),
        ({"type": "synthetic", "center_m": [0, 0]}, r"mocap\.center_m: must have 3 items, got 2: \[0, 0\]"),
        ({"type": "synthetic", "peak_speed_mps": 0}, r"mocap\.peak_speed_mps: must be > 0 and <= 5, got 0\.0"),
        ({"type": "synthetic", "center_m": [0, float("nan"), 1]}, r"mocap\.center_m\[1\]: must be a finite number"),
        ({"type": "natnet", "connect_timeout_s": float("inf")}, r"mocap\.connect_timeout_s: must be a finite number"),
        ({"type": "natnet", "connect_timeout_s": 1e9}, r"mocap\.connect_timeout_s: must be > 0 and <= 600, got 1000000000\.0"),
        ({"type": "replay", "path": __file__, "speed": 1e6}, r"mocap\.speed: must be > 0 and <= 100, got 1000000\.0"),
    ],
)
def test_bad_tables_name_the_key_and_the_fix(table, message):
    with pytest.raises(MocapConfigError, match=message):
        parse_source_config(table)


def test_section_name_appears_in_errors():
    with pytest.raises(MocapConfigError, match=r"^hand_tracking\.colour: unknown key"):
        parse_source_config({"type": "synthetic", "colour": "red"}, section="hand_tracking")
