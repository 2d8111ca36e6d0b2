#!/usr/bin/env python3
"""Soak: one long simulated flight (the whole demo: world process, cflib, natnet, digi-xbee) with a
random fault every minute, then: loop p99 (first vs last minute, and over the flight), memory
growth of the runtime's process, and any log rows lost (ticks counted by the loop vs rows in
ticks.csv vs ticks in run.mcap; every injected fault named in events.jsonl).

The runtime runs on the real clock (a lockstep clock needs the pure phase core of a later
issue), so ``--minutes 30`` takes 30 minutes and about a core. The faults are the ones a flight
rides through (hand lost 0.8-2 s, motion capture paused 0.15-0.4 s), drawn from ``--seed``.

    python bench/soak.py [--minutes 30] [--fault-every 60] [--seed 1]
"""

from __future__ import annotations

import argparse
import os
import random
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "host"), str(ROOT / "sim")]

from swarmtouch.runlog import load_run, mcap_messages  # noqa: E402
from swarmtouch.runlog.writer import TICK_TOPIC  # noqa: E402
from swarmtouch_sim.demo import run_demo  # noqa: E402
from swarmtouch.runtime.runner import Phase  # noqa: E402


def rss_mib() -> float:
    """Resident set size of this process [MiB]."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


class FaultInjector:
    """Every ``every_s`` of guidance, one seeded random fault the flight rides through."""

    def __init__(self, every_s: float, seed: int) -> None:
        self.every_s = every_s
        self.rng = random.Random(seed)
        self.injected: list[tuple[float, str]] = []  # (monotonic time, command)
        self.rss: list[tuple[float, float]] = []  # (monotonic time, MiB)
        self._stop = threading.Event()

    def on_phase(self, runtime, world, phase) -> None:
        if phase == Phase.GUIDANCE:
            threading.Thread(target=self._run, args=(world,), daemon=True).start()
        elif phase == Phase.LANDING:
            self._stop.set()

    def _run(self, world) -> None:
        next_fault = time.monotonic() + self.every_s
        while not self._stop.wait(1.0):
            self.rss.append((time.monotonic(), rss_mib()))
            if time.monotonic() >= next_fault:
                next_fault += self.every_s
                if self.rng.random() < 0.5:
                    command = f"lose-hand {self.rng.uniform(0.8, 2.0):.2f}"
                else:
                    command = f"pause-mocap {self.rng.uniform(0.15, 0.4):.2f}"
                world.command(command)
                self.injected.append((time.monotonic(), command))


def p99(values: np.ndarray) -> float:
    values = values[np.isfinite(values)]
    return float(np.percentile(values, 99)) if values.size else float("nan")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=30.0, help="minutes of guidance (default 30)")
    parser.add_argument("--fault-every", type=float, default=60.0, help="seconds between faults (default 60)")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    faults = FaultInjector(args.fault_every, args.seed)
    with tempfile.TemporaryDirectory() as tmp:
        started = time.monotonic()
        result, _ = run_demo(guidance_s=args.minutes * 60, run_root=Path(tmp), console=None,
                             world_actions=faults.on_phase)
        wall_s = time.monotonic() - started
        run = load_run(result.run_dir)
        mcap_ticks = sum(1 for topic, _ in mcap_messages(result.run_dir / "run.mcap") if topic == TICK_TOPIC)
    summary, timing = result.summary, result.summary["timing"]
    t, phase = run.column("t_s"), run.column("phase")
    guidance = phase == "guidance"
    latency, work_period = run.column("latency_ms"), run.column("period_ms")
    g_t = t[guidance]
    first = guidance & (t < g_t[0] + 60)
    last = guidance & (t >= g_t[-1] - 60)
    t0 = run.events_of("start")[0]["monotonic_s"]
    named = 0
    for mono, command in faults.injected:
        at = mono - t0
        want = ("fault", "hand not tracked") if command.startswith("lose-hand") else ("mocap_silence", "")
        named += any(e["kind"] == want[0] and want[1] in e.get("text", "") and at - 0.1 <= e["t_s"] <= at + 3.0
                     for e in run.events)
    rss = np.array([m for _, m in faults.rss])
    minutes = np.array([(s - faults.rss[0][0]) / 60 for s, _ in faults.rss]) if faults.rss else np.array([])
    slope = float(np.polyfit(minutes, rss, 1)[0]) if rss.size > 2 else float("nan")
    print(f"soak: {args.minutes:g} min of guidance (seed {args.seed}, a fault every {args.fault_every:g} s), "
          f"{wall_s / 60:.1f} min wall; exit code {int(result.exit_code)} ({summary['ended_by']}), "
          f"completed {summary['completed']}")
    print(f"  loop latency p99: {timing['latency_p99_ms']} ms over the run; first minute {p99(latency[first]):.2f} ms, "
          f"last minute {p99(latency[last]):.2f} ms; max {timing['latency_max_ms']} ms")
    print(f"  tick jitter p99 {timing['jitter_p99_ms']} ms, work p99 {timing['work_p99_ms']} ms, "
          f"period p99 {p99(work_period[guidance]):.2f} ms, overruns {timing['overruns']} of {timing['ticks']} ticks")
    if rss.size:
        print(f"  memory (RSS of the runtime's process): {rss[0]:.1f} MiB at guidance start, {rss[-1]:.1f} MiB at the "
              f"end (+{rss[-1] - rss[0]:.1f} MiB, max {rss.max():.1f}); trend {slope:+.2f} MiB/min")
    print(f"  log rows: loop counted {timing['ticks']} ticks, ticks.csv has {t.size}, run.mcap has {mcap_ticks}: "
          f"lost {timing['ticks'] - t.size} / {timing['ticks'] - mcap_ticks}")
    print(f"  faults: {len(faults.injected)} injected, {named} named in events.jsonl; motion capture silent "
          f"{timing['mocap_silences']} time(s), {timing['mocap_silent_s']} s in all; "
          f"faults in summary: {len(summary['faults'])}")
    lost_rows = timing["ticks"] != t.size or t.size != mcap_ticks or named != len(faults.injected)
    return 1 if lost_rows else 0


if __name__ == "__main__":
    sys.exit(main())
