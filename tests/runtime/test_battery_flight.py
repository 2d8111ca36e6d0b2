"""Batteries and arming in a simulated flight of the lab's config (issue 12 part 2): a drone whose
battery starts low is refused at preflight; one that drains to critical in flight lands and the run
says why, the others hold; a Crazyflie 2.1 Brushless type is armed; ticks.csv carries every drone's
pm.vbat and supervisor bits, the summary the lowest voltage per drone."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np

from tests.runtime.runtime_testkit import quick_lab_config, read_truth
from swarmtouch.runtime.config import load_runtime_config
from swarmtouch.runtime.outcome import ExitCode
from swarmtouch.runtime.runner import Phase
from swarmtouch_sim.rehearsal import rehearse

EXAMPLE = Path(__file__).resolve().parents[2] / "host" / "swarmtouch" / "configs" / "paper_lab.toml"
ARMED, AUTO_ARMED = 1 << 1, 1 << 2


def lab_config(tmp_path: Path):
    # The lab's config with the tests' quicker takeoff, approach and landing: the assertions are about guidance.
    text = quick_lab_config(EXAMPLE.read_text()).replace('body = "cf1"', 'body = "cf1"\ntype = "cf21bl"')
    text += "\n[drone_types.cf21bl]   # Crazyflie 2.1 Brushless\narming_required = true\n"
    path = tmp_path / "lab.toml"
    path.write_text(text)
    return dataclasses.replace(load_runtime_config(path), glove=None)


def test_a_drone_with_a_low_battery_is_refused_at_preflight(tmp_path):
    lines = []
    result = rehearse(lab_config(tmp_path), charges={"cf2": 0.3}, run_root=tmp_path / "runs", console=lines.append)
    assert result.exit_code == ExitCode.REFUSED
    assert "takeoff" not in result.summary["phases"]
    fault = "\n".join(result.summary["faults"])
    assert "battery low: cf2 3.7" in fault and "(warning 3.80 V); charge or swap the batteries" in fault
    assert "cf1" not in fault.split("battery low:")[1]


def test_a_battery_draining_to_critical_lands_that_drone_and_the_run_says_why(tmp_path):
    def drain(runtime, world, phase):
        if phase == Phase.GUIDANCE:
            world.command("battery 2 0.12")   # cf3 has flown its battery nearly flat

    lines = []
    result = rehearse(lab_config(tmp_path), hand="hold", guidance_s=5.0, run_root=tmp_path / "runs",
                      console=lines.append, world_actions=drain)
    summary = result.summary
    assert not summary["completed"] and "hold" in summary["phases"], "\n".join(lines)
    fault = next(f for f in summary["faults"] if "battery of cf3 critical" in f)
    assert fault.startswith("drone cf3 landed (") and fault.endswith("from battery): the others hold")
    assert "under load, below critical 3.35 V for 1 s" in fault
    assert summary["battery_min_v"]["cf3"] < 3.35 < summary["battery_min_v"]["cf1"]
    truth = read_truth(result.run_dir / "world_truth.csv")
    with open(result.run_dir / "ticks.csv") as f:
        rows = list(csv.DictReader(f))
    guidance_t = [float(r["t_s"]) for r in rows if r["phase"] == "guidance"]
    # cf3 landed during the hold while the others stayed up.
    down_alone = (truth["cf3_z_m"] < 0.05) & (truth["cf1_z_m"] > 0.4) & (truth["cf4_z_m"] > 0.4)
    assert down_alone.any()
    assert guidance_t and not truth["cf3_drone_collision"].any()
    # Every drone's pm.vbat and supervisor bits per tick; cf1 (brushless) was armed by request.
    flying = [r for r in rows if r["phase"] in ("takeoff", "guidance")]
    assert all(np.isfinite(float(r["vbat_cf2_v"])) for r in flying)
    bits_cf1, bits_cf2 = int(flying[-1]["supervisor_cf1"]), int(flying[-1]["supervisor_cf2"])
    assert bits_cf1 & ARMED and not bits_cf1 & AUTO_ARMED
    assert bits_cf2 & ARMED and bits_cf2 & AUTO_ARMED
