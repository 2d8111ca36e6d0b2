"""Faults during a run: each ends with every remaining drone landed and nothing lost from the log."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from runtime_testkit import DRONES, after_guidance_starts, demo
from swarmtouch.runlog import load_run

GUIDANCE_S = 8.0


def _landed(run, drones=DRONES) -> None:
    for drone in drones:
        z = run.truth_z(drone)
        assert z.max() > 0.8, f"{drone} never flew"
        assert z[-1] < 0.05, f"{drone} is still up ({z[-1]:.2f} m)"
        assert not run.truth[f"{drone}_crashed"].any(), f"{drone} crashed"


def _log_complete(run) -> None:
    t = run.run.column("t_s")
    assert np.all(np.diff(t) < 0.1), "a gap in the tick log"
    assert run.run.summary, "the run did not write its summary"
    assert run.run.summary["phases"][-1] == "done"


def _faults(run) -> list[str]:
    return [e["text"] for e in run.run.events_of("fault")]


def test_hand_dropout_holds_the_formation_until_the_hand_is_back(tmp_path):
    run = demo(tmp_path, guidance_s=GUIDANCE_S,
               actions=after_guidance_starts(3.0, lambda runtime, world: world.command("lose-hand 1.5")))
    lost = next(e for e in run.run.events_of("fault") if "hand not tracked" in e["text"])
    found = run.run.events_of("hand_found")[0]
    assert 0.4 < found["t_s"] - lost["t_s"] < 1.5  # lost for 1.5 s, noticed after 0.5 s
    t = run.run.column("t_s")
    held = (t > lost["t_s"] + 0.02) & (t < found["t_s"] - 0.02)
    for drone in DRONES:
        goal = np.stack([run.run.column(f"goal_{drone}_{a}_m") for a in "xyz"], axis=1)[held]
        assert np.ptp(goal, axis=0).max() < 1e-9, f"{drone}'s goal moved while the hand was lost"
    assert run.summary()["phases"] == ["preflight", "takeoff", "guidance", "landing", "done"]
    _landed(run)
    _log_complete(run)


def test_a_drone_whose_link_dies_is_reported_and_the_others_hold_then_land(tmp_path):
    run = demo(tmp_path, guidance_s=GUIDANCE_S,
               actions=after_guidance_starts(3.0, lambda runtime, world: world.command("kill-drone 3")))
    assert any("drone cf4 lost" in f for f in _faults(run)), _faults(run)
    phases = run.summary()["phases"]
    assert phases == ["preflight", "takeoff", "guidance", "hold", "landing", "done"]
    t = run.run.column("t_s")
    hold = run.run.column("phase") == "hold"
    for drone in DRONES[:3]:
        goal = np.stack([run.run.column(f"goal_{drone}_{a}_m") for a in "xyz"], axis=1)[hold]
        assert np.ptp(goal, axis=0).max() < 1e-9, f"{drone} did not hold"
    _landed(run, DRONES[:3])
    # The dead drone's own firmware levels and stops its motors when setpoints stop.
    assert run.truth_z("cf4")[-1] < 0.05
    _log_complete(run)
    assert t[hold].size > 40


def test_a_lost_glove_is_reported_and_the_flight_goes_on(tmp_path):
    run = demo(tmp_path, guidance_s=GUIDANCE_S,
               actions=after_guidance_starts(2.0, lambda runtime, world: world.command("kill-glove")))
    assert any("glove link lost" in f for f in _faults(run)), _faults(run)
    assert run.summary()["phases"] == ["preflight", "takeoff", "guidance", "landing", "done"]
    assert run.summary()["guidance_s"] > GUIDANCE_S - 0.5
    _landed(run)
    _log_complete(run)


def _demo_process(tmp_path: Path, guidance_s: float) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    return subprocess.Popen([sys.executable, "-m", "swarmtouch", "demo", "--guidance", str(guidance_s),
                             "--runs", str(tmp_path)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, env=env)


def _wait_for_line(process: subprocess.Popen, text: str, timeout_s: float = 60.0) -> list[str]:
    lines, deadline = [], time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = process.stdout.readline()
        assert line, "the demo exited early:\n" + "".join(lines)
        lines.append(line)
        if text in line:
            return lines
    raise AssertionError(f"no {text!r} within {timeout_s} s:\n" + "".join(lines))


def _fastest_descent_mps(truth, drone: str) -> float:
    return float(-np.min(np.diff(truth[f"{drone}_z_m"]) / np.diff(truth["t_s"])))


def _run_dir(tmp_path: Path) -> Path:
    (run_dir,) = [p for p in tmp_path.iterdir() if p.is_dir() and not p.name.startswith(".")]
    return run_dir


def test_ctrl_c_lands_every_drone_and_the_run_keeps_its_log(tmp_path):
    process = _demo_process(tmp_path, 60.0)
    try:
        _wait_for_line(process, "] guidance")
        time.sleep(2.0)
        process.send_signal(signal.SIGINT)
        output, _ = process.communicate(timeout=60)
    finally:
        process.kill()
    assert "Ctrl-C: landing every drone" in output
    run = load_run(_run_dir(tmp_path))
    assert run.summary["phases"] == ["preflight", "takeoff", "guidance", "landing", "done"]
    assert run.events_of("stop_requested")[0]["by"] == "interrupt"
    truth = np.genfromtxt(_run_dir(tmp_path) / "world_truth.csv", delimiter=",", names=True)
    for drone in DRONES:
        assert truth[f"{drone}_z_m"].max() > 0.8 and truth[f"{drone}_z_m"][-1] < 0.05
        assert _fastest_descent_mps(truth, drone) < 1.0  # landed, not dropped
    assert np.all(np.diff(run.column("t_s")) < 0.1)
    assert (_run_dir(tmp_path) / "plots" / "fig5_formation_snapshots.png").exists()


def test_a_second_ctrl_c_cuts_the_motors(tmp_path):
    process = _demo_process(tmp_path, 60.0)
    try:
        _wait_for_line(process, "] guidance")
        time.sleep(1.0)
        process.send_signal(signal.SIGINT)
        time.sleep(0.3)
        process.send_signal(signal.SIGINT)
        output, _ = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == 1
    assert "emergency stop, motors cut" in output
    run = load_run(_run_dir(tmp_path))
    assert any("emergency stop" in e["text"] for e in run.events_of("fault"))
    truth = np.genfromtxt(_run_dir(tmp_path) / "world_truth.csv", delimiter=",", names=True)
    for drone in DRONES:
        z = truth[f"{drone}_z_m"]
        assert z[-1] < 0.05
        # Motors cut: it falls (about 4 m/s from 1 m), nothing like a landing's 0.4 m/s.
        assert _fastest_descent_mps(truth, drone) > 2.0
