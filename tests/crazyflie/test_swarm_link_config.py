"""``[swarm_link]`` settings: read with paramsets.from_mapping, so every bad value is one
ConfigError naming the dotted key and the fix, in the format of every other table."""

from __future__ import annotations

import pytest

from swarmtouch.links.crazyflie import SwarmLinkConfig
from swarmtouch.paramsets import ConfigError


@pytest.mark.parametrize("table, message", [
    ({"on_missing": "stop"}, "swarm_link.on_missing: must be one of 'abort', 'continue', got 'stop'"),
    ({"on_link_lost": "land"}, "swarm_link.on_link_lost: must be one of 'land_all', 'continue', got 'land'"),
    ({"telemetry_period_ms": 15}, "swarm_link.telemetry_period_ms: must be 0 or a multiple of 10"),
    ({"estimator_log_period_ms": 105}, "swarm_link.estimator_log_period_ms: must be a multiple of 10"),
    ({"connect_timeout_s": 0}, "swarm_link.connect_timeout_s: must be > 0 and <= 300, got 0"),
    ({"conect_timeout_s": 5}, "swarm_link.conect_timeout_s: unknown key; did you mean 'connect_timeout_s'?"),
])
def test_a_bad_table_is_one_config_error_naming_the_key(table, message):
    with pytest.raises(ConfigError) as caught:
        SwarmLinkConfig.from_mapping(table)
    assert str(caught.value).startswith(message)


def test_settings_built_in_code_get_the_same_checks():
    with pytest.raises(ValueError, match=r"^on_missing: must be one of 'abort', 'continue', got 'stop'$"):
        SwarmLinkConfig(on_missing="stop")


def test_a_good_table_keeps_the_defaults_it_does_not_name():
    config = SwarmLinkConfig.from_mapping({"on_missing": "continue", "telemetry_period_ms": 0})
    assert (config.on_missing, config.telemetry_period_ms) == ("continue", 0)
    assert config.on_link_lost == SwarmLinkConfig().on_link_lost == "land_all"
