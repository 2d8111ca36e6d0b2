"""Crazyswarm2's crazyflies.yaml as the swarm's description (runtime/fleet.py, issue 12 part 4):
enabled robots in file order named as given, a disabled one left out, two types with their
battery thresholds, arming and firmware parameters, and a rehearsal of the lab with it."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest

from swarmtouch.paramsets import ConfigError
from swarmtouch.runtime.config import load_runtime_config
from swarmtouch.runtime.fleet import read_crazyflies_yaml

CONFIGS = Path(__file__).resolve().parents[2] / "host" / "swarmtouch" / "configs"
LAB, YAML = CONFIGS / "paper_lab.toml", CONFIGS / "crazyflies.yaml"


def test_the_example_file_gives_the_enabled_robots_and_their_types():
    fleet = read_crazyflies_yaml(YAML)
    assert [d["name"] for d in fleet["drones"]] == ["cf1", "cf2", "cf4", "cf5"]   # cf3 is disabled
    config = load_runtime_config(LAB, crazyflies=YAML)
    assert [d.name for d in config.drones] == ["cf1", "cf2", "cf4", "cf5"]
    assert config.formation.drones == ("cf1", "cf2", "cf4", "cf5")           # the rhombus, named as given
    assert [link.child for link in config.formation.links][-1] == "cf5"
    assert [d.body for d in config.drones] == ["cf1", "cf2", "cf4", "cf5"]
    assert config.drones[3].uri == "radio://0/90/2M/E7E7E7E705"
    assert config.drones[0].initial_position_m == (-1.2, -1.0, 0.0)
    brushed, brushless = config.drone_type(0), config.drone_type(3)
    assert not brushed.arming_required and brushless.arming_required
    assert (brushed.battery_warning_v, brushed.battery_critical_v) == (3.8, 3.7)
    params = dict(brushless.params)
    assert params["locSrv.extPosStdDev"] == pytest.approx(1e-3)               # "1e-3" in YAML 1.1 is a string
    assert params["stabilizer.controller"] == 1.0 and params["posCtlPid.thrustBase"] == 36000.0
    assert "posCtlPid.thrustBase" not in dict(brushed.params)


def test_the_config_can_name_the_file_relative_to_itself(tmp_path):
    (tmp_path / "swarm.yaml").write_text(YAML.read_text())
    text = LAB.read_text()
    head, _, rest = text.partition("[[drones]]")
    rest = rest[rest.index("[formation]"):]
    (tmp_path / "lab.toml").write_text(head + '[drones]\ncrazyflies_yaml = "swarm.yaml"\n\n' + rest)
    config = load_runtime_config(tmp_path / "lab.toml")
    assert [d.name for d in config.drones] == ["cf1", "cf2", "cf4", "cf5"]


@pytest.mark.parametrize("change, message", [
    (("type: cf21bl", "type: cf22"), r"robots\.cf5\.type: 'cf22' is not in robot_types \(known: cf21, cf21bl\)"),
    (("big_quad: false\n    battery:\n      voltage_warning: 3.8  ", "big_quad: false\n    battery:\n      voltage_warn: 3.8  "),
     r"robot_types\.cf21\.battery\.voltage_warn: unknown key"),
    (("    initial_position: [-1.2, -1.0, 0.0]", "    initial_position: [-1.2, -1.0]"),
     r"drones\[0\]\.initial_position_m: must have 3 items"),
    (("voltage_critical: 3.7                # V, at rest", "voltage_critical: 3.9  #"),
     r"drone_types\.cf21\.battery_critical_v: 3.9 V is above battery_warning_v 3.8 V"),
    (("robots:", "robots: ["), r"crazyflies.yaml: not valid YAML \(line \d+: .*\); fix the syntax"),
    (("    uri: radio://0/80/2M/E7E7E7E702", "    url: radio://0/80/2M/E7E7E7E702"), r"robots\.cf2\.url: unknown key"),
])
def test_a_bad_file_is_one_message_naming_the_key(tmp_path, change, message):
    bad = tmp_path / "crazyflies.yaml"
    bad.write_text(YAML.read_text().replace(*change, 1))
    with pytest.raises(ConfigError, match=message):
        load_runtime_config(LAB, crazyflies=bad)


def test_run_sim_rehearses_the_lab_with_the_crazyflies_file(tmp_path):
    from tests.runtime.runtime_testkit import quick_lab_config

    lab = tmp_path / "lab.toml"  # the lab's config with the tests' quicker takeoff and landing
    lab.write_text(quick_lab_config(LAB.read_text()))
    done = subprocess.run([sys.executable, "-m", "swarmtouch", "run", "--config", str(lab), "--crazyflies", str(YAML),
                           "--sim", "--guidance", "2", "--no-plots"], capture_output=True, text=True, timeout=240,
                          cwd=tmp_path, env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    run_dir = next((tmp_path / "runs").glob("*-paper-lab"))
    with open(run_dir / "ticks.csv") as f:
        rows = list(csv.DictReader(f))
    last = next(r for r in reversed(rows) if r["phase"] == "guidance")
    assert int(last["supervisor_cf5"]) & 0b110 == 0b010      # armed by request, not auto-armed
    assert int(last["supervisor_cf1"]) & 0b110 == 0b110      # brushed: auto-armed
    with open(run_dir / "world_truth.csv") as f:
        header = next(csv.reader(f))
    assert [h[:-4] for h in header if h.endswith("_x_m")] == ["cf1", "cf2", "cf4", "cf5"]


def test_our_own_drones_tables_have_the_same_fields(tmp_path):
    text = LAB.read_text().replace('body = "cf4"', 'body = "cf4"\ntype = "bl"\ninitial_position_m = [0.5, 0.0, 0.0]')
    text = text.replace("[formation]", '[[drones]]\nname = "cf9"\nuri = "radio://0/80/2M/E7E7E7E709"\nenabled = false\n\n'
                        "[drone_types.bl]\narming_required = true\nbattery_warning_v = 3.9\n\n"
                        "[drone_types.bl.firmware_params.stabilizer]\ncontroller = 2\n\n[formation]")
    (tmp_path / "lab.toml").write_text(text)
    config = load_runtime_config(tmp_path / "lab.toml")
    assert [d.name for d in config.drones] == ["cf1", "cf2", "cf3", "cf4"]   # cf9 is not enabled
    assert config.drones[3].initial_position_m == (0.5, 0.0, 0.0)
    assert config.drone_type(3).arming_required and config.drone_type(3).params == (("stabilizer.controller", 2.0),)
    assert config.drone_type(0).battery_warning_v == 3.8
    (tmp_path / "bad.toml").write_text(text.replace('type = "bl"', 'type = "brushless"'))
    with pytest.raises(ConfigError, match=r"drones\[3\]\.type: 'brushless' is not defined; add a "
                                          r"\[drone_types\.brushless\] table or use one of: default, bl"):
        load_runtime_config(tmp_path / "bad.toml")


def test_a_drone_set_down_away_from_its_initial_position_is_named_at_preflight(tmp_path):
    import dataclasses

    from swarmtouch.runtime.outcome import ExitCode
    from swarmtouch_sim.rehearsal import rehearse

    config = dataclasses.replace(load_runtime_config(LAB, crazyflies=YAML), glove=None)
    result = rehearse(config, starts={"cf4": (0.6, -0.5, 0.0)}, run_root=tmp_path / "runs", console=None)
    assert result.exit_code == ExitCode.REFUSED and "takeoff" not in result.summary["phases"]
    fault = "\n".join(result.summary["faults"])
    assert "cf4 is 0.50 m from its initial_position (0.6, -1, 0) (more than 0.3 m)" in fault
    assert "cf1 is" not in fault and "check that the URIs and rigid bodies are not swapped" in fault
