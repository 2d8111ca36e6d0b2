"""swarmtouch run --config FILE --dry-run: everything but takeoff, against the simulated world."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np

from swarmtouch.runlog import load_run
from swarmtouch_sim.demo import demo_config_text
from swarmtouch_sim.world_process import WorldProcess


def test_dry_run_connects_checks_everything_and_does_not_take_off(tmp_path):
    with WorldProcess(out=tmp_path / "world") as world:
        config = tmp_path / "lab.toml"
        config.write_text(demo_config_text(world.info, guidance_s=5.0, name="dry").replace(
            'name = "dry"', f'name = "dry"\nlog_dir = "{tmp_path / "runs"}"'))
        result = subprocess.run([sys.executable, "-m", "swarmtouch", "run", "--config", str(config), "--dry-run"],
                                capture_output=True, text=True, timeout=120,
                                env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert result.returncode == 0, result.stdout + result.stderr
    assert "dry run: preflight passed; not taking off" in result.stdout
    assert "glove: schema 0x" in result.stdout
    (run_dir,) = (tmp_path / "runs").iterdir()
    run = load_run(run_dir)
    assert run.summary["phases"] == ["preflight", "done"]
    assert [e["step"] for e in run.events_of("preflight")] == ["all bodies tracked", "estimators settled", "batteries"]
    truth = np.genfromtxt(tmp_path / "world" / "truth.csv", delimiter=",", names=True)
    assert max(truth[f"cf{i}_z_m"].max() for i in range(1, 5)) < 0.01  # nothing left the ground
