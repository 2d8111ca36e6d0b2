"""The TOML the demo writes for the runtime (``demo_config_text``) and the ``[mocap]`` table
``swarmtouch sim mocap`` prints: written by tomli-w, so any string survives TOML's escaping."""

from __future__ import annotations

import tomllib

from swarmtouch.commands.sim_mocap import _settings_toml
from swarmtouch.runtime.config import load_runtime_config
from swarmtouch_sim.demo import demo_config_text

AWKWARD = 'C:\\runs\\"quoted" dir\u00e9\n'

INFO = {
    "mocap": {"type": "natnet", "server_ip": "127.0.0.1", "local_ip": "127.0.0.1", "multicast": False,
              "multicast_address": "239.255.42.99", "command_port": 1510, "data_port": 1511},
    "drones": ["cf1", "cf2", "cf3"], "uris": ["udp://127.0.0.1:19850", "udp://127.0.0.1:19851", "udp://127.0.0.1:19852"],
    "formation": "line:3", "toc_cache_dir": AWKWARD,
    "glove": {"transport": "serial", "port": "/dev/pts/7", "baud": 57600},
    "obstacles": [{"name": "post", "radius_m": 0.15, "height_m": None}, {"name": "wall", "radius_m": 0.2, "height_m": 2.0}],
}


def test_the_demo_config_round_trips_through_toml_and_the_runtime_loader():
    text = demo_config_text(INFO, guidance_s=5.0, name='a "quoted" run')
    document = tomllib.loads(text)
    assert document["run"]["name"] == 'a "quoted" run'
    assert document["swarm_link"]["toc_cache_dir"] == AWKWARD
    assert [d["uri"] for d in document["drones"]] == INFO["uris"]
    assert document["formation"] == {"builtin": "line", "n": 3, "spacing_m": 0.3}
    assert document["obstacles"][0] == {"name": "post", "body": "post", "radius_m": 0.15}  # None: key left out
    assert document["obstacles"][1]["height_m"] == 2.0
    text = demo_config_text(INFO, guidance_s=5.0, name="round_trip")
    config = load_runtime_config(tomllib.loads(text), text=text)
    assert config.swarm_link.toc_cache_dir == AWKWARD
    assert config.loop.guidance_s == 5.0


def test_the_demo_config_leaves_out_an_absent_cache_and_glove():
    document = tomllib.loads(demo_config_text({**INFO, "toc_cache_dir": None, "glove": None, "obstacles": []},
                                              guidance_s=1.0))
    assert "toc_cache_dir" not in document["swarm_link"]
    assert "glove" not in document and "obstacles" not in document


def test_sim_mocap_prints_a_mocap_table_that_parses_back():
    settings = {**INFO["mocap"], "server_ip": 'host "with" quotes\\'}
    assert tomllib.loads(_settings_toml(settings, y_up=True)) == {"mocap": {**settings, "up_axis": "y"}}
