"""The shipped Foxglove layout names only channels and services SwarmTouch provides; the live
server refuses a taken port with one clear line."""

from __future__ import annotations

import json
import re
from importlib import resources

from swarmtouch.foxglove import live, scene

TOPICS = {scene.SCENE_TOPIC, scene.TF_TOPIC, scene.GOALS_TOPIC, scene.MEASURED_TOPIC, scene.DRONE_STATE_TOPIC,
          scene.FORMATION_TOPIC, scene.GLOVE_TOPIC, scene.LOG_TOPIC}


def _layout() -> dict:
    return json.loads(resources.files("swarmtouch.foxglove").joinpath("layout.json").read_text())


def test_the_layout_has_the_3d_panel_plots_log_and_both_service_buttons():
    layout = _layout()
    kinds = sorted(panel_id.split("!")[0] for panel_id in layout["configById"])
    assert kinds == ["3D", "CallService", "CallService", "Plot", "Plot", "RosOut"]
    services = {c["serviceName"] for i, c in layout["configById"].items() if i.startswith("CallService")}
    assert services == {live.LAND_SERVICE, live.EMERGENCY_SERVICE}
    placed = set(re.findall(r'"([A-Za-z0-9]+![a-z0-9]+)"', json.dumps(layout["layout"])))
    assert placed == set(layout["configById"])  # every panel is on screen, none is missing


def test_every_topic_the_layout_reads_is_written():
    config = _layout()["configById"]
    read = set(config["3D!swarmtouch"]["topics"]) | {config["RosOut!log"]["topicToRender"]}
    read |= {p["value"].split(".")[0] for i, c in config.items() if i.startswith("Plot") for p in c["paths"]}
    assert read <= TOPICS, read - TOPICS


def test_a_taken_port_is_one_clear_config_error():
    import pytest

    from swarmtouch.paramsets import ConfigError

    first = live.LiveServer("127.0.0.1", 0, on_land=lambda: "", on_emergency_stop=lambda: "")
    try:
        with pytest.raises(ConfigError, match=rf"--foxglove: cannot serve on 127.0.0.1:{first.port} .*give another port"):
            live.LiveServer("127.0.0.1", first.port, on_land=lambda: "", on_emergency_stop=lambda: "")
    finally:
        first.close()
