#!/usr/bin/env python3
"""The console page's own cost in Chromium: CPU and wake-ups per second, page against page.

No flight: a feeder thread puts moving snapshots (four drones circling, the hand sweeping, the
formation's stretch and the glove's fingertips changing, the battery sagging: every field the page
draws changes as in a flight) into a real console server at ``RATE`` Hz, and Debian's Chromium
(headless, Selenium, as the tests run it) shows the page. Variants are shown in turn, in rounds
(the shared machine's load drifts, so compare within a round): each is a page (``work``: this
tree's ``static/``; ``floor``: a page that sets one text per snapshot; any git ref: that commit's
page; or a directory) at a snapshot rate.

For each window it reads Chromium's processes from /proc: CPU [ms/s] (all, and per process type:
browser, renderer, gpu, utility) and context switches per second (every thread's voluntary plus
involuntary: how often the browser wakes up). Also ``--hidden``: the same, with the tab hidden.

    python bench/bench_console_page.py --variants main@20,main@10,work@20,work@10,work@5,floor@10 --seconds 5 --rounds 3
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "host"), str(ROOT / "sim"), str(ROOT)]

from tests.console.console_browser_kit import moving_snapshot  # noqa: E402
from swarmtouch.console.server import ConsoleServer  # noqa: E402

STATIC = ROOT / "host" / "swarmtouch" / "console" / "static"

class Feeder(threading.Thread):
    """Puts :func:`~console_browser_kit.moving_snapshot` into the current server's slot at the current rate."""

    def __init__(self) -> None:
        super().__init__(daemon=True)
        self.server: ConsoleServer | None = None
        self.rate_hz = 20.0
        self.stop = threading.Event()
        self.t0 = time.monotonic()

    def run(self) -> None:
        while not self.stop.is_set():
            server = self.server
            if server is not None and self.rate_hz > 0:
                server.slot.put(moving_snapshot(time.monotonic() - self.t0))
            self.stop.wait(1.0 / self.rate_hz if self.rate_hz > 0 else 0.1)


def chromium_processes(root: int) -> list[int]:
    """Process ``root`` (chromedriver) and its descendants."""
    parents = {}
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            parents[int(pid)] = int(open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[1])
        except OSError:
            continue
    tree, grew = {root}, True
    while grew:
        grew = False
        for pid, ppid in parents.items():
            if ppid in tree and pid not in tree:
                tree.add(pid)
                grew = True
    return sorted(tree)


def kind(pid: int) -> str:
    try:
        args = open(f"/proc/{pid}/cmdline", "rb").read().replace(b"\0", b" ").split()
    except OSError:
        return "gone"
    if not args or b"chrom" not in args[0]:
        return "other"
    if b"chromedriver" in args[0]:
        return "driver"
    for a in args:  # Chromium's children rewrite their command line: one string, spaces between
        if a.startswith(b"--type="):
            return a[7:].decode().replace("-process", "")
    return "browser"


def sample(root: int) -> dict[str, float]:
    """CPU seconds by process kind, and context switches, of Chromium's tree now."""
    tick = os.sysconf("SC_CLK_TCK")
    out: dict[str, float] = {"switches": 0.0}
    for pid in chromium_processes(root):
        try:
            fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
            k = kind(pid)
            out[k] = out.get(k, 0.0) + (int(fields[11]) + int(fields[12])) / tick
            for tid in os.listdir(f"/proc/{pid}/task"):
                for line in open(f"/proc/{pid}/task/{tid}/status"):
                    if line.startswith(("voluntary_ctxt", "nonvoluntary_ctxt")):
                        out["switches"] += int(line.split()[1])
        except OSError:
            continue
    return out


#: The renderer's main thread, from the DevTools protocol's Performance.getMetrics [s, cumulative].
MAIN_METRICS = {"TaskDuration": "all", "ScriptDuration": "script", "RecalcStyleDuration": "style",
                "LayoutDuration": "layout"}


def main_thread(driver) -> dict[str, float]:
    """The shown page's main-thread time so far, by what it did (``paint etc.``: the rest) [s]."""
    driver.execute_cdp_cmd("Performance.enable", {})
    got = {m["name"]: m["value"] for m in driver.execute_cdp_cmd("Performance.getMetrics", {})["metrics"]}
    out = {short: got.get(name, 0.0) for name, short in MAIN_METRICS.items()}
    out["paint etc."] = out["all"] - out["script"] - out["style"] - out["layout"]
    return out


#: ``floor``: a page that sets one text per snapshot, what any page costs Chromium per frame.
FLOOR_PAGE = """<!doctype html><html><head><meta charset="utf-8"><title>floor</title></head><body>
<div id="t"></div><script>
window.swarmtouchConsole = {stats: {received: 0}};
new WebSocket(`ws://${location.host}/ws`).onmessage = (ev) => {
  const s = JSON.parse(ev.data); window.swarmtouchConsole.stats.received++;
  if (s.t_s !== undefined) document.getElementById("t").textContent = s.t_s.toFixed(1); };
</script></body></html>"""


def page_of(ref: str, tmp: Path) -> Path:
    """The page's static files: this tree's (``work``), the floor page, or those of git ``ref``."""
    if ref == "work":
        return STATIC
    if ref == "floor":
        (tmp / "floor").mkdir()
        (tmp / "floor" / "index.html").write_text(FLOOR_PAGE)
        return tmp / "floor"
    if Path(ref).is_dir():
        return Path(ref)
    out = tmp / ref.replace("/", "_")
    out.mkdir()
    for name in ("index.html", "console.js", "console.css"):
        text = subprocess.run(["git", "-C", str(ROOT), "show", f"{ref}:host/swarmtouch/console/static/{name}"],
                              check=True, capture_output=True).stdout
        (out / name).write_bytes(text)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--variants", default="main@20,work@20", help="comma-separated PAGE@RATE (PAGE: work, floor, a git ref or a directory; RATE 0: no snapshots)")
    parser.add_argument("--seconds", type=float, default=8.0, help="measured seconds per variant and round")
    parser.add_argument("--settle", type=float, default=2.0, help="seconds after loading before measuring")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--hidden", action="store_true", help="also measure each variant with its tab hidden")
    args = parser.parse_args()
    from tests.console.console_browser_kit import chromium

    variants = [(v.split("@")[0], float(v.split("@")[1]) if "@" in v else 20.0) for v in args.variants.split(",")]
    feeder = Feeder()
    feeder.start()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        pages = {ref: page_of(ref, Path(tmp)) for ref in {r for r, _ in variants}}
        servers = {ref: ConsoleServer("127.0.0.1", 0, static_dir=pages[ref]).start() for ref in pages}
        driver = chromium(Path(tmp) / "profile")
        try:
            root = driver.service.process.pid
            shows = [(v, False) for v in variants] + ([(v, True) for v in variants] if args.hidden else [])
            for r in range(args.rounds):
                for (ref, rate), hidden in shows[r % len(shows):] + shows[:r % len(shows)]:
                    feeder.server, feeder.rate_hz = servers[ref], rate
                    if rate > 0:  # the server's fan-out thread idles for most of a period (the publisher sets it in a run)
                        servers[ref].slot.period_s = 1.0 / rate
                    driver.switch_to.window(driver.window_handles[0])
                    driver.get(servers[ref].url)
                    if hidden:  # another tab in front: the console's tab is hidden
                        driver.switch_to.new_window("tab")
                    time.sleep(args.settle)
                    before, t0 = sample(root), time.monotonic()
                    main0 = None if hidden else main_thread(driver)
                    received0 = None if hidden else driver.execute_script("return window.swarmtouchConsole.stats.received")
                    time.sleep(args.seconds)
                    after, wall = sample(root), time.monotonic() - t0
                    row = {k: (after.get(k, 0.0) - before.get(k, 0.0)) / wall for k in after}
                    row["cpu_ms"] = sum(v for k, v in row.items() if k != "switches") * 1e3
                    if not hidden:
                        main1 = main_thread(driver)
                        row.update({f"main {k}": (main1[k] - main0[k]) / wall for k in main1})
                        row["snapshots"] = (driver.execute_script("return window.swarmtouchConsole.stats.received")
                                            - received0) / wall
                    if hidden:
                        driver.close()
                    row.update(variant=f"{ref}@{rate:g}" + (" hidden" if hidden else ""), round=r,
                               load=os.getloadavg()[0])
                    rows.append(row)
                    print(f"  round {r} {row['variant']:>18}: Chromium {row['cpu_ms']:5.1f} ms/s, "
                          f"{row['switches']:6.0f} switches/s, load {row['load']:.1f}", flush=True)
        finally:
            driver.quit()
            feeder.stop.set()
            for server in servers.values():
                server.stop()
    kinds = sorted({k for row in rows for k in row} - {"variant", "round", "load", "cpu_ms", "switches", "snapshots",
                                                        "other", "gone", "driver", "zygote"})
    print(f"\nChromium's CPU per second of a shown page, median (min..max) over {args.rounds} rounds of "
          f"{args.seconds:g} s; load average {np.median([r['load'] for r in rows]):.1f} "
          f"({min(r['load'] for r in rows):.1f}..{max(r['load'] for r in rows):.1f})")
    print(f"{'variant':>18} {'snapshots/s':>11} {'CPU [ms/s]':>20} {'switches [1/s]':>20} " + " ".join(f"{k:>11}" for k in kinds) + "  [ms/s]")

    def spread(values) -> str:
        v = np.asarray(values, float)
        return f"{np.median(v):.1f} ({v.min():.1f}..{v.max():.1f})"

    for name in dict.fromkeys(r["variant"] for r in rows):
        mine = [r for r in rows if r["variant"] == name]
        print(f"{name:>18} {np.median([r.get('snapshots', 0.0) for r in mine]):11.1f} {spread([r['cpu_ms'] for r in mine]):>20} {spread([r['switches'] for r in mine]):>20} "
              + " ".join(f"{np.median([r.get(k, 0.0) * 1e3 for r in mine]):11.1f}" for k in kinds))
    return 0


if __name__ == "__main__":
    sys.exit(main())
