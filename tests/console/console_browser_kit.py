"""Helpers for the console's browser tests: the demo with a console, and Debian's Chromium via Selenium."""

from __future__ import annotations

import json
import math
import os
import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

from selenium import webdriver
from selenium.webdriver.chrome.service import Service

from tests.runtime.runtime_testkit import QUICK_DEMO_ARGS

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"


class DemoWithConsole:
    """``swarmtouch demo --console 0`` in a child process (with the tests' quicker takeoff);
    :attr:`url` once the console is up."""

    def __init__(self, runs: Path, *extra: str, guidance_s: float = 40.0) -> None:
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "host"), str(ROOT / "sim")]),
               "PYTHONUNBUFFERED": "1"}
        self.runs = runs
        self.process = subprocess.Popen(
            [sys.executable, "-m", "swarmtouch", "demo", "--console", "0", "--guidance", str(guidance_s),
             "--runs", str(runs), *QUICK_DEMO_ARGS, *extra],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
        self.lines: list[str] = []
        self._queue: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()
        self.url = self._wait_for_console(60.0)

    def _read(self) -> None:
        for line in self.process.stdout:
            self.lines.append(line)
            self._queue.put(line)

    def _wait_for_console(self, timeout_s: float) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                line = self._queue.get(timeout=0.5)
            except queue.Empty:
                if self.process.poll() is not None:
                    break
                continue
            if line.startswith("console: "):
                return line.split()[1]
        raise AssertionError("the demo printed no console URL:\n" + "".join(self.lines))

    def wait(self, timeout_s: float) -> int:
        return self.process.wait(timeout_s)

    def run_dir(self) -> Path:
        dirs = [p for p in self.runs.iterdir() if p.is_dir() and not p.name.startswith(".")]
        assert len(dirs) == 1, dirs
        return dirs[0]

    def events(self) -> list[dict]:
        return [json.loads(line) for line in (self.run_dir() / "events.jsonl").read_text().splitlines()]

    def close(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()  # lands (as Ctrl-C) and closes the world
            try:
                self.process.wait(30)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(10)


# paper_lab.toml's four drones, as a real run's layout message gives them.
SNAPSHOT_LAYOUT = {"name": "paper-lab", "drones": ["cf1", "cf2", "cf3", "cf4"],
                   "links": [[-1, 0], [0, 1], [0, 2], [1, 3], [2, 3]], "geofence_min_m": [-2.0, -2.0, 0.2],
                   "geofence_max_m": [2.0, 2.0, 2.0], "contracted_below_pct": 10.0, "extended_above_pct": 10.0,
                   "obstacles": []}
GLOVE_PATTERNS = ("EI", "CD", "EE", "CI")


def moving_snapshot(t_s: float) -> dict:
    """A guidance snapshot at ``t_s`` [s] in which everything the page draws moves (as in a flight:
    four drones circling the sweeping hand, stretch, fingertips, battery), with its layout."""
    hand = [0.8 * math.sin(0.6 * t_s), 0.3 * math.cos(0.3 * t_s), 1.2]
    vel = [0.48 * math.cos(0.6 * t_s), -0.09 * math.sin(0.3 * t_s), 0.0]
    drones = []
    for i in range(4):
        a = 0.8 * t_s + i * math.pi / 2
        pos = [round(hand[0] + 0.5 * math.cos(a), 4), round(hand[1] + 0.5 * math.sin(a), 4),
               round(1.0 + 0.1 * math.sin(a), 4)]
        drones.append({"pos_m": pos, "goal_m": [round(p + 0.03, 4) for p in pos], "tracked": True,
                       "link": "up", "link_phase": "flying", "vbat_v": round(4.0 - 0.002 * t_s + 0.01 * i, 2),
                       "active": True})
    levels = [int(2.5 * (1 + math.sin(3 * t_s + k))) % 4 for k in range(5)]
    stretch = 15 * math.sin(0.4 * t_s)
    return {"type": "snapshot", "t_s": round(t_s, 3), "phase": "guidance", "phase_s": round(t_s, 2),
            "guidance_s": round(t_s, 2), "drones": drones,
            "hand": {"pos_m": [round(v, 4) for v in hand], "vel_mps": [round(v, 4) for v in vel], "tracked": True},
            "hand_speed_mps": round(math.hypot(*vel), 4),
            "formation": {"stretch_pct": round(stretch, 4), "shape": "nominal", "trend": "steady"},
            "obstacles_m": {},
            "glove": {"link": "up", "pattern": GLOVE_PATTERNS[int(t_s / 3) % 4], "stopped": False, "levels": levels},
            "faults": [], "outcome": None, "layout": SNAPSHOT_LAYOUT, "sent_unix_s": time.time()}


def chromium(profile: Path) -> webdriver.Chrome:
    """Headless Debian Chromium through its chromedriver (no browser download)."""
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--disable-dev-shm-usage", "--window-size=1400,900", f"--user-data-dir={profile}"):
        options.add_argument(flag)
    return webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)


def drone_marks(driver) -> list[dict]:
    """The top view's drones as last drawn: name, page position (data-x/y) and metres (data-pos-m)."""
    return driver.execute_script("""
        return Array.from(document.querySelectorAll('#top g.drone')).map(g => ({
            name: g.dataset.name, x: parseFloat(g.dataset.x), y: parseFloat(g.dataset.y),
            pos_m: g.dataset.posM ? g.dataset.posM.split(',').map(Number) : null}));""")


def wait_for(condition, timeout_s: float, what: str, poll_s: float = 0.2):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(poll_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
