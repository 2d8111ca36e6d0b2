"""``swarmtouch run --config FILE --sim``: the shipped lab config rehearsed with every part
simulated, through the real command line; and the same config off the lab network."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

from tests.runtime.runtime_testkit import QUICK_DEMO_ARGS

EXAMPLE = Path(__file__).resolve().parents[2] / "host" / "swarmtouch" / "configs" / "paper_lab.toml"


def run_cli(cwd: Path, *args: str, timeout_s: float = 180.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "swarmtouch", *args], capture_output=True, text=True,
                          timeout=timeout_s, cwd=cwd, env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})


def test_paper_lab_config_rehearses_in_simulation_and_lands(tmp_path):
    done = run_cli(tmp_path, "run", "--config", str(EXAMPLE), "--sim", "--guidance", "3", "--no-plots")
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert "completed (preflight -> takeoff -> guidance -> landing -> done)" in done.stdout
    run_dir = next((tmp_path / "runs").glob("*-paper-lab"))
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["completed"] and summary["exit_code"] == 0
    # Exactly the config's drones, streamed under the config's body names, with the glove.
    with open(run_dir / "world_truth.csv") as f:
        header = next(csv.reader(f))
    assert [h[:-4] for h in header if h.endswith("_x_m")] == ["cf1", "cf2", "cf3", "cf4"]
    assert (run_dir / "world_glove_motors.jsonl").stat().st_size > 0
    # The run keeps the lab's config and says what the rehearsal replaced.
    text = (run_dir / "config.toml").read_text()
    assert 'server_ip = "192.168.1.10"' in text and "replaced by the simulators" in text


def test_paper_lab_config_off_the_lab_network_says_what_to_do(tmp_path):
    done = run_cli(tmp_path, "run", "--config", str(EXAMPLE), "--no-plots", timeout_s=120.0)
    assert done.returncode != 0
    out = done.stdout + done.stderr
    assert "Errno 19" not in out and "No such device" not in out
    assert "set mocap.local_ip to this machine's address" in out
    assert "swarmtouch run --config FILE --sim" in out


def test_sim_options_without_sim_are_a_usage_error(tmp_path):
    done = run_cli(tmp_path, "run", "--config", str(EXAMPLE), "--hand", "figure8", timeout_s=60.0)
    assert done.returncode == 2
    assert done.stderr.strip().count("\n") == 0 and "go with --sim" in done.stderr


def test_demo_flies_another_formation_by_name(tmp_path):
    done = run_cli(tmp_path, "demo", "--formation", "triangle", "--guidance", "2", "--no-glove", "--runs", str(tmp_path),
                   "--no-plots", *QUICK_DEMO_ARGS)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert "3 drones in formation 'triangle'" in done.stdout


def test_demo_refuses_an_unknown_formation_in_one_line(tmp_path):
    done = run_cli(tmp_path, "demo", "--formation", "star:5", timeout_s=60.0)
    # The message is the one formation-name parser's (swarmtouch.controller.formation).
    assert done.returncode == 2 and "--formation: star:5: unknown formation 'star'; use rhombus, triangle, line:N or " \
        "grid:ROWSxCOLS" in done.stderr and done.stderr.strip().count("\n") == 0
