"""Shared helpers for the runtime's end-to-end tests: run the demo, read what the world saw."""

from __future__ import annotations

import csv
import json
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from swarmtouch import protocol
from swarmtouch.runlog import RunData, load_run
from swarmtouch.runtime.demo import run_demo
from swarmtouch.runtime.runner import Phase

DRONES = ("cf1", "cf2", "cf3", "cf4")


@dataclass
class DemoRun:
    """A finished demo run and the simulated world's own record of it."""

    result: object
    run: RunData
    truth: dict[str, np.ndarray]
    motors: list[dict]
    world_stderr: str

    def summary(self) -> dict:
        return self.result.summary

    def phase_times(self) -> dict[str, float]:
        return {e["name"]: e["t_s"] for e in self.run.events_of("phase")}

    def truth_z(self, drone: str) -> np.ndarray:
        return self.truth[f"{drone}_z_m"]

    def truth_time_in_run(self) -> np.ndarray:
        """The world's simulated time mapped onto the run's clock (both started near together)."""
        return self.truth["t_s"]


def _read_truth(path: Path) -> dict[str, np.ndarray]:
    with open(path) as f:
        rows = list(csv.reader(f))
    header, body = rows[0], np.array(rows[1:], dtype=float)
    return {name: body[:, i] for i, name in enumerate(header)}


def demo(tmp_path: Path, *, actions=None, **options) -> DemoRun:
    """Run the demo into ``tmp_path``; ``actions(runtime, world, phase)`` is called on phase changes."""
    result, stderr = run_demo(run_root=tmp_path, console=None, world_actions=actions, **options)
    run = load_run(result.run_dir)
    truth = _read_truth(result.run_dir / "world_truth.csv")
    motors_path = result.run_dir / "world_glove_motors.jsonl"
    motors = [json.loads(line) for line in motors_path.read_text().splitlines()] if motors_path.exists() else []
    return DemoRun(result, run, truth, motors, stderr)


def after_guidance_starts(delay_s: float, action):
    """A world_actions callback that runs ``action(runtime, world)`` ``delay_s`` into guidance."""

    def on_phase(runtime, world, phase):
        if phase == Phase.GUIDANCE:
            timer = threading.Timer(delay_s, action, args=(runtime, world))
            timer.daemon = True
            timer.start()

    return on_phase


def first_step_duties(pattern: str) -> dict[int, int]:
    """Motor -> default duty of a built-in pattern's first step."""
    step = protocol.BUILTIN_PATTERNS[pattern].steps[0]
    return {m: protocol.LEVELS[level].default_duty for m, level in enumerate(step.levels) if level}


def duties_just_after(motors: list[dict], mono_s: float, window_s: float = 0.05) -> dict[int, int]:
    """Duties of every motor set within ``window_s`` after ``mono_s`` (the host's monotonic clock)."""
    out = {}
    for e in motors:
        if mono_s - 0.002 <= e["mono_s"] <= mono_s + window_s:
            out[e["motor"]] = e["duty"]
    return {m: d for m, d in out.items() if d}


def wait(condition, timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.05)
    return False
