"""A start that fails leaves nothing half-made: no run directory and no ``.world/`` when the runtime
never ran; a run directory whose summary says "refused" (exit code 1) when the runtime started
and refused (README: "Exit codes")."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from swarmtouch.paramsets import ConfigError
from swarmtouch_sim.demo import demo_config_text, run_demo
from swarmtouch.runtime.outcome import ExitCode
from swarmtouch_sim.world_process import WorldError, WorldProcess


def test_a_refused_demo_config_leaves_no_run_directory_and_no_world_record(tmp_path):
    with pytest.raises(ConfigError, match="guidance_s"):
        run_demo(guidance_s=-1.0, run_root=tmp_path, console=None)
    assert not (tmp_path / ".world").exists()
    assert [p.name for p in tmp_path.iterdir()] in ([], [".toc-cache"])  # the cache is no run


def test_a_world_that_does_not_start_leaves_nothing(tmp_path):
    with pytest.raises(WorldError):
        run_demo(formation="line:0", run_root=tmp_path, console=None)
    assert list(tmp_path.iterdir()) == []


def test_a_refused_preflight_keeps_its_run_directory_marked_refused(tmp_path):
    with WorldProcess(out=tmp_path / "world", glove="none") as world:
        text = demo_config_text(world.info, guidance_s=5.0, name="refused")
        # A rigid body the motion capture does not stream: the preflight must refuse to take off.
        text = text.replace('body = "cf4"', 'body = "cf9"').replace(
            'name = "refused"', f'name = "refused"\nlog_dir = "{tmp_path / "runs"}"').replace(
            "[loop]\n", "[loop]\nmocap_wait_s = 0.5\n")
        config = tmp_path / "lab.toml"
        config.write_text(text)
        result = subprocess.run([sys.executable, "-m", "swarmtouch", "run", "--config", str(config)],
                                capture_output=True, text=True, timeout=120,
                                env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert result.returncode == ExitCode.REFUSED, result.stdout + result.stderr
    assert "does not track cf9" in result.stdout
    (run_dir,) = (tmp_path / "runs").iterdir()
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["completed"] is False and summary["ended_by"] == "refused" and summary["exit_code"] == 1
    assert summary["phases"] == ["preflight"]
