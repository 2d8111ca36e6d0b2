#!/usr/bin/env python3
"""The operator console's cost: snapshot-to-browser latency and the 80 Hz loop with and without it.

Three demo flights of 4 drones (rhombus, glove on): no console; the console serving with no
browser; the console with Debian's Chromium (headless, via Selenium) showing the page. Prints
the loop's tick latency and work p99 for each (target: within +0.3 ms of no console), the
publisher's own cost per tick, and the latency from the snapshot leaving the loop to the page
receiving it (target p95 <= 100 ms). Not a test: the machine is shared, compare within one run.

    python bench/bench_console.py [--guidance 15] [--rounds 1]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "host"), str(ROOT / "sim"), str(ROOT / "tests" / "console")]

from swarmtouch.console import publisher as publisher_module  # noqa: E402
from swarmtouch.console.session import open_console  # noqa: E402
from swarmtouch.runlog import load_run  # noqa: E402
from swarmtouch_sim.demo import run_demo  # noqa: E402


class TimedPublisher(publisher_module.ConsolePublisher):
    """The console's publisher, timing each call on the loop thread."""

    calls_ms: list[float] = []

    def publish(self, runtime, now_s, *, force=False):
        start = time.perf_counter()
        super().publish(runtime, now_s, force=force)
        TimedPublisher.calls_ms.append((time.perf_counter() - start) * 1e3)


def fly(guidance_s: float, console: str) -> dict:
    """One flight; ``console`` is none, server or browser."""
    TimedPublisher.calls_ms = []
    publisher_module.ConsolePublisher, original = TimedPublisher, publisher_module.ConsolePublisher
    import swarmtouch.console.session as session

    session.ConsolePublisher = TimedPublisher
    driver = None
    out: dict = {"console": console}
    try:
        with tempfile.TemporaryDirectory() as tmp, \
                open_console(None if console == "none" else 0, say=None) as server:
            if console == "browser":
                from console_browser_kit import chromium

                driver = chromium(Path(tmp) / "profile")
                driver.get(server.url)
            result, _ = run_demo(guidance_s=guidance_s, run_root=Path(tmp), console=None, console_server=server)
            run = load_run(result.run_dir)
            guidance = run.column("phase") == "guidance"
            latency = run.column("latency_ms")[guidance]
            out["lat_p99_ms"] = float(np.percentile(latency[np.isfinite(latency)], 99))
            out["work_p99_ms"] = result.summary["timing"]["work_p99_ms"]
            out["overruns"] = result.summary["timing"]["overruns"]
            out["completed"] = result.summary["completed"]
            if driver is not None:
                stats = driver.execute_script("return window.swarmtouchConsole.stats")
                out["page_latency_ms"] = np.asarray(stats["latency_ms"], float)
                out["received"] = stats["received"]
                out["dropped"] = server.slot.dropped
    finally:
        if driver is not None:
            driver.quit()
        publisher_module.ConsolePublisher = original
        session.ConsolePublisher = original
    calls = np.asarray(TimedPublisher.calls_ms)
    out["publish_ms"] = calls
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--guidance", type=float, default=15.0, help="seconds of guidance per flight")
    parser.add_argument("--rounds", type=int, default=1, help="rounds of the three flights, in rotated order "
                                                               "(the machine's load drifts: compare within a round)")
    args = parser.parse_args()
    modes = ["none", "server", "browser"]
    rows = []
    for r in range(args.rounds):
        order = modes[r % 3:] + modes[:r % 3]
        rows += sorted((fly(args.guidance, mode) for mode in order), key=lambda row: modes.index(row["console"]))
    print(f"{'console':>8} {'lat p99':>8} {'work p99':>9} {'overruns':>9} {'publish mean':>13} {'publish p99':>12} "
          f"{'snapshot p99':>13} {'completed':>10}")
    for r in rows:
        calls = r["publish_ms"]
        built = calls[calls > np.median(calls) * 5] if calls.size else calls  # the ticks that built one
        print(f"{r['console']:>8} {r['lat_p99_ms']:8.2f} {r['work_p99_ms']:9.2f} {r['overruns']:9d} "
              f"{(calls.mean() if calls.size else 0):13.4f} {(np.percentile(calls, 99) if calls.size else 0):12.3f} "
              f"{(np.percentile(built, 99) if built.size else 0):13.3f} {str(r['completed']):>10}")
    page = np.concatenate([r["page_latency_ms"] for r in rows if "page_latency_ms" in r])
    if page.size:
        print(f"snapshot -> browser (loop thread to page's onmessage, same clock): {page.size} snapshots, "
              f"p50 {np.percentile(page, 50):.1f} ms, p95 {np.percentile(page, 95):.1f} ms, max {page.max():.1f} ms; "
              f"dropped before sending: {sum(r.get('dropped', 0) for r in rows)}")
    print("lat: mocap frame -> last setpoint of the tick [ms]; work: a tick's own work [ms]; publish: the "
          "console's call on the loop thread per tick [ms] (snapshot: the calls that built one)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
