#!/usr/bin/env python3
"""The operator console's cost on the 80 Hz loop, its snapshot latency, and Land all's stages.

Demo flights of 4 drones (rhombus, glove on), in rounds; each round flies every mode once, in
rotated order (the shared machine's load drifts, so modes are compared within a round):

- ``none``: no console;  ``server``: the console serving, nobody connected;
- ``client``: a headless WebSocket client in its own process that reads and parses every
  snapshot as the page does (the server's whole cost, without a browser's CPU);
- ``browser``: Debian's Chromium (headless, Selenium) showing the page;
- ``browser-free``: the same, not pinned (the browser on the flying machine as it comes).

On a 2-core machine the browser's own CPU is what a loop shares a core with, so by default the
runtime's loop thread is pinned to core 0 and the client or browser to core 1; the simulated world
is free (``--pin-world`` puts it on core 1 too, which starves it on a loaded machine: a drone
was lost at load 14); ``browser-free`` pins nothing. Printed: per mode the median over rounds of the loop's tick-work p99 and
latency p99 (guidance), with min..max, and the median paired difference to ``none`` in the same
round (target: within +0.3 ms); the publisher's own cost per tick; snapshot -> page latency
(target p95 <= 100 ms).

``--ab N`` instead flies N flights with the last of ``--modes`` connected throughout, the console
publishing only in alternate 1 s blocks: the loop's p99 in publishing blocks against silent ones
of the same flight, so the machine's drifting load cancels (the most sensitive measure here).

``--micro N`` instead times the console's call on the loop thread N times on a runtime in
guidance, with no flight and no server: the call's own cost, without the GIL's waits.

``--land N`` instead flies N flights with the browser and clicks Land all in guidance, timing
each stage on the machine's clock: click (page) -> server -> the loop takes the stop -> the
last land command leaves for a drone (cflib) -> every drone below 5 cm (the world's record).

    python bench/bench_console.py [--guidance 12] [--rounds 5] [--modes none,server,client,browser]
    python bench/bench_console.py --ab 4 --guidance 30 --modes browser
    python bench/bench_console.py --land 5
    python bench/bench_console.py --micro 10000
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

from swarmtouch.console import publisher as publisher_module  # noqa: E402
from swarmtouch.console import session  # noqa: E402
from swarmtouch.console.session import open_console  # noqa: E402
from swarmtouch.runlog import load_run  # noqa: E402
from swarmtouch_sim.demo import run_demo  # noqa: E402

MODES = ("none", "server", "client", "browser", "browser-free")
LOOP_CORE, VIEWER_CORE = {0}, {1}
PIN_WORLD = False  # --pin-world

#: The headless client: reads every snapshot and parses it, as the page's onmessage does.
CLIENT = """
import asyncio, json, sys
import aiohttp
async def main(url):
    async with aiohttp.ClientSession() as s:
        async with s.ws_connect(url) as ws:
            print("connected", flush=True)
            async for msg in ws:
                json.loads(msg.data)
asyncio.run(main(sys.argv[1]))
"""


class TimedPublisher(publisher_module.ConsolePublisher):
    """The console's publisher, timing each call on the loop thread (at ``--rate``, default the console's)."""

    calls_ms: list[float] = []
    rate_hz = publisher_module.DEFAULT_RATE_HZ

    def __init__(self, slot, rate_hz=None, clock=None):
        super().__init__(slot, rate_hz or TimedPublisher.rate_hz, clock)

    def publish(self, runtime, now_s, *, force=False):
        start = time.perf_counter()
        super().publish(runtime, now_s, force=force)
        TimedPublisher.calls_ms.append((time.perf_counter() - start) * 1e3)


class BlockPublisher(TimedPublisher):
    """Publishes only in every other block of ``BLOCK_S`` of run time (A/B within one flight)."""

    BLOCK_S = 1.0
    enabled = False

    def publish(self, runtime, now_s, *, force=False):
        if force or not BlockPublisher.enabled or on_block(now_s):
            super().publish(runtime, now_s, force=force)


def on_block(t_s) -> np.ndarray:
    """Whether run time ``t_s`` falls in a block with the console publishing."""
    return (np.floor_divide(t_s, BlockPublisher.BLOCK_S) % 2) == 0


def time_ticks() -> list[tuple[float, float, float]]:
    """Wrap the runtime's tick timer so every tick's (start [s], work [ms], latency [ms]) is kept."""
    from swarmtouch.runtime import timing

    ticks: list[tuple[float, float, float]] = []
    original = timing.TickTimer.record

    def record(self, start_s, sent_s, end_s, mocap_arrival_s):
        out = original(self, start_s, sent_s, end_s, mocap_arrival_s)
        ticks.append((start_s, (end_s - start_s) * 1e3, out[0]))
        return out

    timing.TickTimer.record = record
    return ticks


def server_cpu_s(server) -> float:
    """CPU time the console's server thread has used [s] (0 without a server)."""
    if server is None:
        return 0.0
    return time.clock_gettime(time.pthread_getcpuclockid(server._thread.ident))


def pin_this_thread(cores: set[int]) -> None:
    """The calling thread (the loop's) onto ``cores``; the process's other threads (the console
    server's, cflib's) stay free, as they are in a flight (threads it starts later inherit it)."""
    os.sched_setaffinity(0, cores)


def tree_cpu_s(root: int) -> float:
    """CPU time [s] used so far by process ``root`` and its live descendants (from /proc)."""
    stats = {}
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        stats[int(pid)] = (int(fields[1]), (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK"))
    tree, total, grew = {root}, 0.0, True
    while grew:
        grew = False
        for pid, (ppid, _) in stats.items():
            if ppid in tree and pid not in tree:
                tree.add(pid)
                grew = True
    return sum(stats[pid][1] for pid in tree if pid in stats)


def pin_children(cores: set[int]) -> None:
    """Every thread of this process's child processes (the simulated world) onto ``cores``."""
    for child in open(f"/proc/self/task/{os.getpid()}/children").read().split():
        for tid in os.listdir(f"/proc/{child}/task"):
            try:
                os.sched_setaffinity(int(tid), cores)
            except OSError:
                pass


def start_browser(profile: Path, cores: set[int] | None):
    """Chromium via chromedriver, started from this thread with ``cores`` (its children inherit)."""
    from tests.console.console_browser_kit import chromium

    before = os.sched_getaffinity(0)
    if cores:
        os.sched_setaffinity(0, cores)
    try:
        return chromium(profile)
    finally:
        os.sched_setaffinity(0, before)


def start_client(url: str, cores: set[int] | None) -> subprocess.Popen:
    """The headless WebSocket client (:data:`CLIENT`) on ``cores``, once it is connected."""
    client = subprocess.Popen([sys.executable, "-c", CLIENT, url.replace("http", "ws", 1) + "ws"],
                              stdout=subprocess.PIPE, text=True,
                              preexec_fn=(lambda: os.sched_setaffinity(0, cores)) if cores else None)
    client.stdout.readline()
    return client


def close_viewers(driver, client) -> None:
    """Quit the browser and kill the client, whichever there is."""
    if driver is not None:
        driver.quit()
    if client is not None:
        client.kill()
        client.wait()


def land_sends() -> list[float]:
    """Wrap cflib's high-level land so each call (on the link's sender thread) is timed."""
    from cflib.crazyflie.high_level_commander import HighLevelCommander

    times: list[float] = []
    original = HighLevelCommander.land

    def land(self, *args, **kwargs):
        times.append(time.monotonic())
        return original(self, *args, **kwargs)

    HighLevelCommander.land = land
    land.original = original
    return times


def fly(guidance_s: float, mode: str, pin: bool, click_after_s: float | None = None) -> dict:
    """One flight in ``mode``; with ``click_after_s``, click Land all that long into guidance."""
    TimedPublisher.calls_ms = []
    session.ConsolePublisher = BlockPublisher
    driver = client = None
    out: dict = {"console": mode, "load": os.getloadavg()[0]}
    pin = pin and mode != "browser-free"
    viewer_cores = VIEWER_CORE if pin else None
    try:
        with tempfile.TemporaryDirectory() as tmp:
            if mode.startswith("browser"):
                driver = start_browser(Path(tmp) / "profile", viewer_cores)
            with open_console(None if mode == "none" else 0, say=None) as server:
                if driver is not None:
                    driver.get(server.url)
                if mode == "client":
                    client = start_client(server.url, VIEWER_CORE if pin else None)

                def actions(runtime, world, phase):
                    if pin and phase.value == "preflight":
                        pin_this_thread(LOOP_CORE)
                        if PIN_WORLD:  # the simulated world too, with the viewer (starves it under load)
                            pin_children(VIEWER_CORE)
                    if click_after_s is not None and phase.value == "guidance":
                        threading.Timer(click_after_s, lambda: driver.find_element("id", "land").click()).start()

                cpu0, wall0 = server_cpu_s(server), time.monotonic()
                viewer = driver.service.process.pid if driver is not None else client.pid if client is not None else None
                viewer0 = tree_cpu_s(viewer) if viewer is not None else 0.0
                result, _ = run_demo(guidance_s=guidance_s, run_root=Path(tmp), console=None,
                                     console_server=server, world_actions=actions)
                if viewer is not None:  # the browser's (or client's) processes, all of them
                    out["viewer_cpu_ms_per_s"] = (tree_cpu_s(viewer) - viewer0) / (time.monotonic() - wall0) * 1e3
                if server is not None:
                    out["server_cpu_ms_per_s"] = (server_cpu_s(server) - cpu0) / (time.monotonic() - wall0) * 1e3
                if driver is not None:
                    stats = driver.execute_script("return window.swarmtouchConsole.stats")
                    out["page_latency_ms"] = np.asarray(stats["latency_ms"], float)
                    out["stats"] = stats
            run = load_run(result.run_dir)
            guidance = run.column("phase") == "guidance"
            latency = run.column("latency_ms")[guidance]
            latency = latency[np.isfinite(latency)]
            # A flight that never reached guidance (a drone lost at takeoff on a loaded machine) has none.
            out["lat_p99_ms"] = float(np.percentile(latency, 99)) if latency.size else np.nan
            out["work_p99_ms"] = result.summary["timing"]["work_p99_ms"]
            out["overruns"] = result.summary["timing"]["overruns"]
            out["events"] = list(run.events)
            out["truth"] = np.genfromtxt(result.run_dir / "world_truth.csv", delimiter=",", names=True)
    finally:
        close_viewers(driver, client)
        session.ConsolePublisher = publisher_module.ConsolePublisher
        pin_this_thread(set(range(os.cpu_count() or 1)))
    out["publish_ms"] = np.asarray(TimedPublisher.calls_ms)
    return out


def spread(values) -> str:
    v = np.asarray(values, float)
    return f"{np.median(v):6.2f} ({v.min():.2f}..{v.max():.2f})"


def loop_cost(args) -> None:
    modes = args.modes.split(",")
    rows: list[dict] = []
    for r in range(args.rounds):
        order = modes[r % len(modes):] + modes[:r % len(modes)]
        for mode in order:
            row = fly(args.guidance, mode, pin=not args.no_pin)
            row["round"] = r
            rows.append(row)
            print(f"  round {r} {mode:>12}: work p99 {row['work_p99_ms']:.2f} ms, lat p99 {row['lat_p99_ms']:.2f} ms, "
                  f"load {row['load']:.1f}", flush=True)
    base = {row["round"]: row for row in rows if row["console"] == "none"}
    print(f"\n{len(rows)} flights of {args.guidance:.0f} s guidance, {args.rounds} rounds; "
          f"{'loop on core 0, viewer on core 1' if not args.no_pin else 'not pinned'}; "
          f"load average {spread([r['load'] for r in rows])}")
    print(f"{'console':>12} {'work p99 [ms]':>22} {'d work vs none':>22} {'lat p99 [ms]':>22} {'d lat vs none':>22} "
          f"{'publish mean/p99 [ms]':>22} {'server CPU [ms/s]':>20}")
    for mode in modes:
        mine = [r for r in rows if r["console"] == mode]
        paired = [r for r in mine if r["round"] in base]
        dwork = [r["work_p99_ms"] - base[r["round"]]["work_p99_ms"] for r in paired]
        dlat = [r["lat_p99_ms"] - base[r["round"]]["lat_p99_ms"] for r in paired]
        calls = np.concatenate([r["publish_ms"] for r in mine]) if mine else np.zeros(0)
        pub = f"{calls.mean():.4f}/{np.percentile(calls, 99):.3f}" if calls.size else "-"
        cpu = [r["server_cpu_ms_per_s"] for r in mine if "server_cpu_ms_per_s" in r]
        print(f"{mode:>12} {spread([r['work_p99_ms'] for r in mine]):>22} {spread(dwork) if dwork else '-':>22} "
              f"{spread([r['lat_p99_ms'] for r in mine]):>22} {spread(dlat) if dlat else '-':>22} {pub:>22} "
              f"{spread(cpu) if cpu else '-':>20}")
    page = [r["page_latency_ms"] for r in rows if "page_latency_ms" in r]
    if page:
        page = np.concatenate(page)
        print(f"snapshot -> browser (loop thread to page's onmessage, same clock): {page.size} snapshots, "
              f"p50 {np.percentile(page, 50):.1f} ms, p95 {np.percentile(page, 95):.1f} ms, max {page.max():.1f} ms")
    print("work: a tick's own work p99 (whole run); lat: mocap frame -> last setpoint of the tick p99 (guidance); "
          "d: minus the same round's no-console flight; median (min..max) over rounds")


def alternating(args) -> None:
    """A/B in one flight: the console publishes in every other second; the viewer stays connected."""
    ticks = time_ticks()
    BlockPublisher.enabled = True
    mode = args.modes.split(",")[-1]
    rows, k, failed = [], 0, 0
    while len(rows) < args.ab:
        ticks.clear()
        row = fly(args.guidance, mode, pin=not args.no_pin)
        phases = {e["name"]: e["t_s"] for e in row["events"] if e["kind"] == "phase"}
        if "guidance" not in phases or not np.isfinite(row["lat_p99_ms"]):
            failed += 1
            print(f"  a flight never reached guidance (load {row['load']:.1f}): flown again", flush=True)
            if failed > args.ab:
                raise SystemExit("bench_console: too many flights failed; the machine is too loaded to measure")
            continue
        t = np.array(ticks)
        guided = (t[:, 0] > phases["guidance"] + 1.0) & (t[:, 0] < phases.get("landing", np.inf))
        on = on_block(t[:, 0]) & guided
        off = ~on_block(t[:, 0]) & guided
        lat_on, lat_off = t[on, 2][np.isfinite(t[on, 2])], t[off, 2][np.isfinite(t[off, 2])]
        r = {"work_on": np.percentile(t[on, 1], 99), "work_off": np.percentile(t[off, 1], 99),
             "lat_on": np.percentile(lat_on, 99), "lat_off": np.percentile(lat_off, 99),
             "work_on_p50": np.median(t[on, 1]), "work_off_p50": np.median(t[off, 1]),
             "n": int(on.sum()), "load": row["load"], "page": row.get("page_latency_ms"),
             "cpu": row.get("server_cpu_ms_per_s", 0.0), "publish": row["publish_ms"],
             "viewer_cpu": row.get("viewer_cpu_ms_per_s", np.nan)}
        rows.append(r)
        k += 1
        print(f"  flight {k - 1}: work p99 on {r['work_on']:.2f} / off {r['work_off']:.2f} ms, latency p99 on "
              f"{r['lat_on']:.2f} / off {r['lat_off']:.2f} ms ({r['n']} ticks each), load {r['load']:.1f}", flush=True)
    pin = "loop on core 0, viewer on core 1" if not args.no_pin and mode != "browser-free" else "not pinned"
    print(f"\n{len(rows)} flights with {mode} ({pin}), {args.guidance:.0f} s guidance each, the console publishing "
          f"{TimedPublisher.rate_hz:g} snapshots a second "
          f"in alternate {BlockPublisher.BLOCK_S:.0f} s blocks; load average {spread([r['load'] for r in rows])}")
    print("median (min..max) over flights, per flight the p99 of its publishing blocks' ticks and of its silent ones:")
    for key, what in (("work", "tick work p99"), ("lat", "latency p99"), ("work_p50", "tick work p50")):
        on_key, off_key = (f"{key}_on", f"{key}_off") if key != "work_p50" else ("work_on_p50", "work_off_p50")
        print(f"  {what:16s} publishing {spread([r[on_key] for r in rows])}  silent {spread([r[off_key] for r in rows])}"
              f"  difference {spread([r[on_key] - r[off_key] for r in rows])} ms")
    print(f"  console server thread's CPU {spread([r['cpu'] for r in rows])} ms per second of flight "
          f"(publishing half the time)")
    print(f"  the viewer's processes' CPU {spread([r['viewer_cpu'] for r in rows])} ms per second of flight "
          f"(publishing half the time)")
    calls = np.concatenate([r["publish"] for r in rows])
    built = calls[calls > np.median(calls) * 5]  # the ticks that captured a snapshot
    print(f"  the console's call on the loop thread: {calls.mean() * 1e3:.0f} us a tick on average; the captures "
          f"({TimedPublisher.rate_hz:g} Hz) p50 {np.median(built) * 1e3:.0f} us, p99 {np.percentile(built, 99) * 1e3:.0f} us")
    page = [r["page"] for r in rows if r["page"] is not None and len(r["page"])]
    if page:
        page = np.concatenate(page)
        print(f"snapshot -> browser: {page.size} snapshots, p50 {np.percentile(page, 50):.1f} ms, "
              f"p95 {np.percentile(page, 95):.1f} ms")


def guidance_runtime():
    """A runtime in guidance, as a flight's would be (no links, no world)."""
    from swarmtouch.controller.hand_velocity import HandPose
    from swarmtouch.runtime.config import load_runtime_config
    from swarmtouch.runtime.runner import Phase, Runtime

    runtime = Runtime(load_runtime_config(ROOT / "host/swarmtouch/configs/paper_lab.toml"), console=None)
    n = len(runtime.config.drones)
    runtime._t0 = time.monotonic()
    runtime.core.phase, runtime.core.phase_started_s, runtime.core.guidance_started_s = Phase.GUIDANCE, 0.0, 0.0
    runtime.core.drone_pos = np.random.default_rng(1).uniform(0, 1, (n, 3))
    runtime.core.goals = runtime.core.drone_pos + 0.05
    runtime.core.drone_seen_s[:] = 1e12
    runtime.core.hand_pose, runtime.core.hand_seen_s = HandPose(np.array([0.1, 0.2, 1.0]), stamp_s=0.0), 1e12
    runtime.core.patterns_sent = [(0.0, "EI")]
    return runtime


def micro(args) -> None:
    """The console's call on the loop thread alone, ``--micro`` times each, on a guidance runtime:
    no flight, no server (its slot only), so it shows the call's own cost, not the GIL's."""
    from swarmtouch.console import snapshot
    from swarmtouch.console.publisher import ConsolePublisher, LatestSlot

    runtime = guidance_runtime()
    publisher = ConsolePublisher(LatestSlot())

    def publish():
        publisher.publish(runtime, 1.0, force=True)

    print(f"{args.micro} calls each, load average {os.getloadavg()[0]:.1f}:")
    for name, call in (("Runtime.live_state", lambda: runtime.live_state(1.0)),
                       ("snapshot.capture", lambda: snapshot.capture(runtime, 1.0)),
                       ("ConsolePublisher.publish", publish)):
        took = np.empty(args.micro)
        for k in range(args.micro):
            start = time.perf_counter()
            call()
            took[k] = time.perf_counter() - start
        took *= 1e6
        print(f"  {name:25s} p50 {np.median(took):5.1f} us  p99 {np.percentile(took, 99):5.1f} us  "
              f"mean {took.mean():5.1f} us")


def synthetic(args) -> None:
    """A/B without the flight: an 80 Hz thread doing a tick's worth of Python and numpy, the real
    server, publisher and viewer, the console publishing in alternate seconds. No simulated world
    or cflib threads share the process, so what remains between the blocks is the console's."""
    from tests.console.console_browser_kit import chromium  # noqa: F401  (the browser mode needs it importable)
    from swarmtouch.console.publisher import ConsolePublisher

    mode = args.modes.split(",")[-1]
    runtime = guidance_runtime()
    work = np.random.default_rng(2).normal(size=(64, 64))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        driver = client = None
        with open_console(0, say=None) as server:
            try:
                if mode.startswith("browser"):
                    driver = start_browser(Path(tmp) / "profile", None if args.no_pin or mode == "browser-free"
                                           else VIEWER_CORE)
                    driver.get(server.url)
                else:
                    client = start_client(server.url, None if args.no_pin else VIEWER_CORE)
                if not args.no_pin and mode != "browser-free":
                    pin_this_thread(LOOP_CORE)
                viewer_pid = driver.service.process.pid if driver is not None else client.pid
                viewer_cpu0 = tree_cpu_s(viewer_pid)
                publisher = ConsolePublisher(server.slot, TimedPublisher.rate_hz)
                period, spin_s = 0.0125, args.spin_us * 1e-6
                loop_cpu0 = time.thread_time()
                start = next_tick = time.monotonic()
                while (now := time.monotonic()) - start < args.synthetic:
                    if next_tick - spin_s > now:
                        time.sleep(next_tick - spin_s - now)
                    while spin_s and time.monotonic() < next_tick:  # --spin-us: the last stretch awake
                        pass
                    woke = time.monotonic()
                    t_s = woke - start
                    for _ in range(6):  # ~0.5 ms of numpy and Python, a median tick's work
                        work = np.tanh(work @ work.T * 1e-3)
                        sum(range(500))
                    done = time.monotonic()
                    on = bool(on_block(t_s))
                    if on:
                        publisher.publish(runtime, t_s)
                    rows.append((t_s, on, (woke - next_tick) * 1e3, (done - woke) * 1e3))
                    next_tick += period
                viewer_ms_per_s = (tree_cpu_s(viewer_pid) - viewer_cpu0) / (time.monotonic() - start) * 1e3
                loop_ms_per_s = (time.thread_time() - loop_cpu0) / (time.monotonic() - start) * 1e3
            finally:
                close_viewers(driver, client)
                pin_this_thread(set(range(os.cpu_count() or 1)))
    t = np.array(rows)
    on = t[:, 1] > 0
    print(f"synthetic 80 Hz loop, {args.synthetic:.0f} s, {mode} "
          f"({'loop on core 0, viewer on core 1' if not args.no_pin and mode != 'browser-free' else 'not pinned'}), "
          f"load average {os.getloadavg()[0]:.1f}; the viewer's CPU {viewer_ms_per_s:.0f} ms a second "
          f"(publishing half the time); the loop thread's CPU {loop_ms_per_s:.0f} ms a second "
          f"(sleeping to {args.spin_us:g} us before each deadline, then spinning); publishing / silent seconds:")
    for col, what in ((2, "wake-up lateness"), (3, "tick work")):
        for q in (50, 99):
            a, b = np.percentile(t[on, col], q), np.percentile(t[~on, col], q)
            print(f"  {what:17s} p{q}: {a:6.3f} / {b:6.3f} ms  (difference {a - b:+.3f} ms)")


def land_stages(args) -> None:
    sends = land_sends()
    unix_minus_mono = time.time() - time.monotonic()
    stages = []
    for k in range(args.land):
        sends.clear()
        row = fly(args.guidance + 10, "browser-free", pin=False, click_after_s=args.guidance)
        stats, events, truth = row["stats"], row["events"], row["truth"]
        start = next(e for e in events if e["kind"] == "start")["monotonic_s"]
        stop = next(e for e in events if e["kind"] == "stop_requested")
        click = stats["land_unix_ms"] / 1e3 - unix_minus_mono
        server = next(r for r in stats["replies"] if r.get("cmd") == "land")["received_unix_s"] - unix_minus_mono
        z = np.column_stack([truth[f"cf{i}_z_m"] for i in range(1, 5)])
        down = np.flatnonzero((truth["monotonic_s"] > click) & np.all(z < 0.05, axis=1))
        sent = max(t for t in sends if t > click)
        stage = {"server": server - click, "loop": start + stop["t_s"] - server, "sent": sent - (start + stop["t_s"]),
                 "down": truth["monotonic_s"][down[0]] - sent, "total": truth["monotonic_s"][down[0]] - click,
                 "load": row["load"], "origin": stop.get("origin")}
        # The figure the test used to take: the world's own clock against the run's (they differ
        # by however long the world ran before the run started, and by its slips under load).
        late = np.flatnonzero((truth["t_s"] > stop["t_s"]) & np.all(z < 0.05, axis=1))
        stage["own_clocks_s"] = truth["t_s"][late[0]] - stop["t_s"]
        stages.append(stage)
        print(f"  flight {k}: " + ", ".join(f"{key} {v * 1e3:.0f} ms" if key not in ("total", "load", "origin", "own_clocks_s")
                                          else f"{key} {v:.2f}" if key != "origin" else f"{key} {v}"
                                          for key, v in stage.items()), flush=True)
    print(f"\nLand all, {len(stages)} flights with Chromium on the same machine (load average "
          f"{spread([s['load'] for s in stages])}); median (min..max):")
    for key, what in (("server", "click -> server took the command"), ("loop", "server -> the loop took the stop"),
                      ("sent", "loop -> last land command sent (cflib)"), ("down", "land sent -> every drone below 5 cm"),
                      ("total", "click -> every drone below 5 cm"),
                      ("own_clocks_s", "the same on the world's own clock (wrong)")):
        seconds = key in ("total", "own_clocks_s")
        print(f"  {what:42s} {spread([s[key] * (1 if seconds else 1e3) for s in stages])} {'s' if seconds else 'ms'}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--guidance", type=float, default=12.0, help="seconds of guidance per flight")
    parser.add_argument("--rounds", type=int, default=5, help="rounds of flights, each mode once, in rotated order")
    parser.add_argument("--modes", default="none,server,client,browser", help=f"comma-separated, of {', '.join(MODES)}")
    parser.add_argument("--no-pin", action="store_true", help="leave the loop and the viewers on any core")
    parser.add_argument("--pin-world", action="store_true", help="the simulated world on the viewer's core too")
    parser.add_argument("--synthetic", type=float, default=0.0, help="instead: this many seconds of a synthetic "
                        "80 Hz loop (no flight) with the last of --modes connected, publishing in alternate seconds")
    parser.add_argument("--spin-us", type=float, default=0.0, help="with --synthetic: sleep to this long "
                        "before each tick's deadline, then spin to it (what a competing process costs the wake-up)")
    parser.add_argument("--micro", type=int, default=0, help="instead: time the console's call on the loop "
                        "thread this many times on a guidance runtime (no flight, no server)")
    parser.add_argument("--land", type=int, default=0, help="instead: time Land all's stages over this many flights")
    parser.add_argument("--rate", type=float, default=publisher_module.DEFAULT_RATE_HZ,
                        help="the console's snapshot rate [Hz] (default: the console's own)")
    parser.add_argument("--ab", type=int, default=0, help="instead: this many flights with the last of --modes "
                        "connected, the console publishing in alternate seconds (A/B within a flight)")
    args = parser.parse_args()
    global PIN_WORLD
    PIN_WORLD = args.pin_world
    TimedPublisher.rate_hz = args.rate
    if bad := [m for m in args.modes.split(",") if m not in MODES]:
        parser.error(f"--modes: unknown {', '.join(bad)}; use some of {', '.join(MODES)}")
    if args.micro:
        micro(args)
    elif args.land:
        land_stages(args)
    elif args.ab:
        alternating(args)
    elif args.synthetic:
        synthetic(args)
    else:
        loop_cost(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
