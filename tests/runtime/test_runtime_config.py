"""The runtime's config: the shipped example is valid, and every broken config is refused before
anything connects, naming the key and the fix."""

from __future__ import annotations

import copy
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from swarmtouch.paramsets import ConfigError
from swarmtouch.runtime.config import load_runtime_config
from swarmtouch.runtime.outcome import ExitCode

EXAMPLE = Path(__file__).resolve().parents[2] / "host" / "swarmtouch" / "configs" / "paper_lab.toml"
DOCUMENT = tomllib.loads(EXAMPLE.read_text())


def test_the_paper_lab_example_is_a_valid_config():
    config = load_runtime_config(EXAMPLE)
    assert [d.name for d in config.drones] == ["cf1", "cf2", "cf3", "cf4"]
    assert config.formation.name == "rhombus"
    assert config.loop.rate_hz == 80.0
    assert config.glove is not None and config.glove.required
    assert config.swarm_link.on_link_lost == "continue"  # the runtime lands the lost one, the rest hold
    # max_speed_mps becomes the goal step per tick
    assert config.controller.safety.max_goal_step_m == pytest.approx(1.5 / 80.0)
    assert config.text == EXAMPLE.read_text()


def _edited(edit) -> dict:
    document = copy.deepcopy(DOCUMENT)
    edit(document)
    return document


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.pop("mocap"), r"^mocap: missing"),
    (lambda d: d["mocap"].update(sever_ip="1.2.3.4"), r"mocap\.sever_ip: unknown key; did you mean 'server_ip'"),
    (lambda d: d.pop("drones"), r"^drones: missing"),
    (lambda d: d["drones"].pop(), r"formation 'rhombus' needs cf4 too"),
    (lambda d: d["drones"][1].update(uri=d["drones"][0]["uri"]), r"uri radio://0/80/2M/E7E7E7E701 is used twice"),
    (lambda d: d["drones"][0].update(name="cf9"), r"drones\[0\]\.name: 'cf9' is not a drone of formation"),
    (lambda d: d["drones"][0].update(radio=1), r"drones\[0\]\.radio"),
    (lambda d: d["loop"].update(rate_hz=0), r"loop\.rate_hz: must be > 0"),
    (lambda d: d["loop"].update(rate_hz=1000), r"loop\.rate_hz: must be > 0 and <= 500, got 1000\.0 \(cflib streams"),
    (lambda d: d["flight"].update(takeoff_height_m=3.0), r"flight\.takeoff_height_m: 3\.0 m is outside the geofence"),
    (lambda d: d["mocap"].update(hand_body="cf2"), r"mocap\.hand_body: 'cf2' is also a drone's body"),
    (lambda d: d["swarm_link"].update(connect_timeout=3), r"swarm_link\.connect_timeout: unknown key"),
    (lambda d: d["glove"].update(remote="12"), r"^glove"),
    (lambda d: d["glove"].update(required="yes"), r"glove\.required: must be true"),
    (lambda d: d.update(formaton={}), r"^formaton: unknown key"),
    (lambda d: d["formation"].update(builtin="hexagon"), r"^formation"),
    (lambda d: d["run"].update(name="my run!"), r"run\.name"),
])
def test_a_broken_config_is_refused_naming_the_key(edit, message):
    with pytest.raises(ConfigError, match=message):
        load_runtime_config(_edited(edit))


def test_run_refuses_a_broken_config_before_connecting_anything(tmp_path):
    broken = tmp_path / "broken.toml"
    broken.write_text(EXAMPLE.read_text().replace("rate_hz = 80.0", "rate_hz = -80.0"))
    result = subprocess.run([sys.executable, "-m", "swarmtouch", "run", "--config", str(broken)],
                            capture_output=True, text=True, timeout=60, cwd=tmp_path,
                            env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert result.returncode == ExitCode.REFUSED
    assert result.stderr.startswith("config error: loop.rate_hz: must be > 0") and result.stdout == ""
    assert not (tmp_path / "runs").exists()
