"""Shared helpers for the runtime's end-to-end tests: run the demo, read what the world saw."""

from __future__ import annotations

import csv
import json
import os
import re
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from swarmtouch import protocol
from swarmtouch.runlog import RunData, load_run, mcap_messages
from swarmtouch.runlog.writer import TICK_TOPIC
from swarmtouch.runtime.runner import Phase
from swarmtouch_sim.demo import run_demo

DRONES = ("cf1", "cf2", "cf3", "cf4")
#: Guidance of the shared nominal demo flight (conftest.nominal_demo) [s].
NOMINAL_GUIDANCE_S = 12.0
#: ``[flight]`` overrides for tests whose assertions are about guidance, not the way up: take off
#: and reach the formation quicker than the demo's 2.0 s + 2.5 s (the fault matrix flies the same).
QUICK_FLIGHT = {"takeoff_s": 1.0, "approach_s": 1.5}
#: A drone landed gently never came down faster than this [m/s] (the fault matrix's bound; a
#: drop from 5 cm hits the floor at 1 m/s).
GENTLE_LANDING_MPS = 1.0
#: ``[swarm_link]`` overrides for tests that do not judge the preflight: the estimator's variance
#: logged every 50 ms instead of 100, the same 10-sample settling rule over 0.5 s instead of 1 s
#: (the demo's preflight 1.15 -> 0.7 s, measured).
QUICK_PREFLIGHT = {"estimator_log_period_ms": 50}
#: ... and neither how gently the drones land, ~1.5 s less a flight: landing at 1.5x the link's
#: 0.4 m/s, the simulated drones come down at 1.1 m/s at most (measured), under half the
#: simulator's 2.5 m/s crash speed (0.8 m/s reached 2.2 m/s and once crashed one). The fault
#: matrix and the nominal flight land at the default: there faster than 1 m/s is a drop.
QUICK_LINK = {**QUICK_PREFLIGHT, "landing_speed_mps": 0.6}


def quick_lab_config(text: str, *, approach: bool = True) -> str:
    """A lab config's TOML (the shipped paper_lab.toml's ``[flight]`` and ``[swarm_link]``) with
    QUICK_FLIGHT's takeoff (and approach, unless ``approach=False``) and QUICK_LINK's settings,
    for rehearsals whose assertions are not about those."""
    quick = {"takeoff_s": QUICK_FLIGHT["takeoff_s"], **({"approach_s": QUICK_FLIGHT["approach_s"]} if approach else {})}
    for key, value in quick.items():
        text, n = re.subn(rf"(?m)^{key} = [0-9.]+", f"{key} = {value}", text)
        assert n == 1, f"no {key} in the lab config"
    assert text.count("\n[swarm_link]\n") == 1, "no [swarm_link] table in the lab config"
    link = "".join(f"{key} = {value}\n" for key, value in QUICK_LINK.items())
    return text.replace("\n[swarm_link]\n", f"\n[swarm_link]\n{link}")


#: QUICK_FLIGHT as ``swarmtouch demo`` options, for the tests that run the command.
QUICK_DEMO_ARGS = ("--takeoff", str(QUICK_FLIGHT["takeoff_s"]), "--approach", str(QUICK_FLIGHT["approach_s"]))


@dataclass
class DemoRun:
    """A finished demo run and the simulated world's own record of it."""

    result: object
    run: RunData
    truth: dict[str, np.ndarray] | None  # None when the world died without writing it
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


def read_truth(path: Path) -> dict[str, np.ndarray] | None:
    """The world's ``truth.csv`` as columns (None if the world never wrote it)."""
    if not path.exists():
        return None
    with open(path) as f:
        rows = list(csv.reader(f))
    header, body = rows[0], np.array(rows[1:], dtype=float)
    return {name: body[:, i] for i, name in enumerate(header)}


def demo(tmp_path: Path, *, actions=None, **options) -> DemoRun:
    """Run the demo into ``tmp_path``; ``actions(runtime, world, phase)`` is called on phase changes."""
    result, stderr = run_demo(run_root=tmp_path, console=None, world_actions=actions, **options)
    run = load_run(result.run_dir)
    truth = read_truth(result.run_dir / "world_truth.csv")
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


def demo_process(tmp_path: Path, guidance_s: float) -> subprocess.Popen:
    """``swarmtouch demo`` as its own process (for signals and exit codes), with QUICK_FLIGHT's
    takeoff; kill it in ``finally``."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    return subprocess.Popen([sys.executable, "-m", "swarmtouch", "demo", "--guidance", str(guidance_s),
                             *QUICK_DEMO_ARGS, "--runs", str(tmp_path)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, env=env)


def wait_for_line(process: subprocess.Popen, text: str, timeout_s: float = 60.0) -> list[str]:
    """Read ``process``'s output until a line contains ``text``; returns the lines read."""
    lines, deadline = [], time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = process.stdout.readline()
        assert line, "the demo exited early:\n" + "".join(lines)
        lines.append(line)
        if text in line:
            return lines
    raise AssertionError(f"no {text!r} within {timeout_s} s:\n" + "".join(lines))


def only_run_dir(root: Path) -> Path:
    """The one run directory under ``root``."""
    (run_dir,) = [p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")]
    return run_dir


def fastest_descent_mps(truth: dict[str, np.ndarray], drone: str, above_m: float = 0.0) -> float:
    """The drone's fastest descent [m/s] while higher than ``above_m``."""
    z = truth[f"{drone}_z_m"]
    v = np.diff(z) / np.diff(truth["t_s"])
    v = v[z[:-1] > above_m]
    return float(-v.min()) if v.size else 0.0


def check_run_files(run_dir: Path, *, killed: bool = False) -> RunData:
    """Every file of a run directory parses: ticks.csv (every tick the loop counted, no gap
    longer than a stall of a loaded machine), events.jsonl (every line JSON;
    after a kill the last may be cut), run.mcap (every tick of ticks.csv, or after a kill all but
    the last flush period's), summary.json (none after a kill)."""
    lines = (run_dir / "events.jsonl").read_text().splitlines()
    for n, line in enumerate(lines):
        if not (killed and n == len(lines) - 1):
            json.loads(line)
    run = load_run(run_dir)
    t = run.column("t_s")
    assert t.size > 0 and np.all(np.diff(t) < 0.5), f"a gap of {np.diff(t).max():.2f} s in the tick log"
    mcap_ticks = [m["t_s"] for topic, m in mcap_messages(run_dir / "run.mcap") if topic == TICK_TOPIC]
    if killed:
        assert not (run_dir / "summary.json").exists()
        assert mcap_ticks == list(t[:len(mcap_ticks)]), "run.mcap lost ticks in the middle"
        assert mcap_ticks and mcap_ticks[-1] >= t[-1] - 1.0, \
            f"run.mcap ends at {mcap_ticks[-1] if mcap_ticks else None} s, ticks.csv at {t[-1]} s"
    else:
        assert mcap_ticks == list(t), "run.mcap and ticks.csv disagree"
        summary = json.loads((run_dir / "summary.json").read_text())
        assert summary["completed"] == (summary["exit_code"] == 0)
        assert summary["timing"]["ticks"] == t.size, "ticks.csv lost ticks"
    check_foxglove_channels(run_dir / "run.mcap", len(mcap_ticks), run.config)
    return run


class JsonDecoders:
    """The mcap reader's decoder factory for JSON channels (protobuf: mcap_protobuf's)."""

    def decoder_for(self, message_encoding, schema):
        return json.loads if message_encoding == "json" else None


def foxglove_messages(path: Path) -> dict[str, list]:
    """Every decoded message of a run.mcap by topic, read front to back (a killed file has no index)."""
    from mcap.exceptions import EndOfFile
    from mcap.reader import NonSeekingReader
    from mcap_protobuf.decoder import DecoderFactory

    out: dict[str, list] = {}
    with open(path, "rb") as f:
        try:
            for _, channel, _, decoded in NonSeekingReader(
                    f, decoder_factories=[DecoderFactory(), JsonDecoders()]).iter_decoded_messages(log_time_order=False):
                out.setdefault(channel.topic, []).append(decoded)
        except EndOfFile:
            pass
    return out


def check_foxglove_channels(path: Path, ticks: int, config: dict) -> dict[str, list]:
    """run.mcap's Foxglove channels (issue 14): one transform set, scene update, goal and
    measured poses and drone state per tick (within 2 %: the loop and the writer are one thread
    apart), every drone in every SceneUpdate, every message decodable."""
    messages = foxglove_messages(path)
    for topic in ("/scene", "/tf", "/goals", "/drones/measured", "/drones/state", "/formation"):
        got = len(messages.get(topic, []))
        assert abs(got - ticks) <= max(2, 0.02 * ticks), f"{topic}: {got} messages for {ticks} ticks"
    drones = [d["name"] if isinstance(d, dict) else d for d in config.get("drones", [])] or list(DRONES)
    for update in messages["/scene"]:
        ids = {e.id for e in update.entities}
        missing = [d for d in drones if f"drone/{d}" not in ids or f"goal/{d}" not in ids]
        assert not missing, f"a SceneUpdate lacks {missing}"
    assert len(messages.get("/log", [])) == len(messages.get("/swarmtouch/event", [])), "an event without its Log line"
    return messages
