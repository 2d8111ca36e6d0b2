#!/usr/bin/env python3
"""The whole runtime against the simulated world: mocap-frame-to-last-setpoint latency, tick
jitter, overruns and CPU, per swarm size, with the links in the runtime's process (hosts 0) and
split over link-host processes on Zenoh (hosts N). Not a test: prints its figures. The machine is
shared: compare within one run (the load average is printed).

Targets (issue 16): 50 drones p99 <= 5 ms and 0 overruns; CPU of the SwarmTouch processes
(runtime + link hosts, not the simulator) <= 0.5 % of a core per drone during guidance; 100 drones
complete; 4 drones p99 <= 2 ms.

    python bench/bench_runtime.py [--guidance 30] [--sizes 4 16 50 100] [--hosts 0 4] [--json] [--loss-timeout-s 2]
    python bench/bench_runtime.py --micro [--ticks 800] [--sizes 4 16 50 100] [--json]

``--micro`` times one tick of the runtime's own code stage by stage, in this process, without the
simulator or the links (bench/tick_micro.py): per-drone microseconds and ratios within one run.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "host"), str(ROOT / "sim")]

from swarmtouch.runlog import load_run  # noqa: E402
from swarmtouch_sim.demo import run_demo  # noqa: E402

FORMATIONS = {4: "rhombus", 16: "grid:4x4", 50: "grid:5x10", 100: "grid:10x10"}
TICK = os.sysconf("SC_CLK_TCK")


def self_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def children() -> dict[int, tuple[str, float]]:
    """Descendant processes of this one: pid -> (kind, CPU seconds so far)."""
    procs = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        procs[int(entry.name)] = (int(stat[1]), cmd, (int(stat[11]) + int(stat[12])) / TICK)
    mine, frontier = {}, {os.getpid()}
    while frontier:
        found = {pid for pid, (ppid, _, _) in procs.items() if ppid in frontier and pid not in mine}
        for pid in found:
            cmd = procs[pid][1]
            mine[pid] = ("link_host" if "link-host" in cmd or "link_host" in cmd else "simulator", procs[pid][2])
        frontier = found
    return mine


class CpuMarks:
    """CPU of this process, the link hosts and the simulator between guidance start and end."""

    def __init__(self) -> None:
        self.marks: dict[str, tuple[float, float, dict]] = {}

    def on_phase(self, runtime, world, phase) -> None:
        name = getattr(phase, "value", str(phase))
        if name == "guidance" and "start" not in self.marks:
            self.marks["start"] = (time.monotonic(), self_cpu_s(), children())
        elif "start" in self.marks and "end" not in self.marks and name != "guidance":
            self.marks["end"] = (time.monotonic(), self_cpu_s(), children())

    def percent(self) -> dict[str, float]:
        (t0, s0, c0), (t1, s1, c1) = self.marks["start"], self.marks["end"]
        wall = t1 - t0
        out = {"runtime": (s1 - s0) / wall * 100, "link_host": 0.0, "simulator": 0.0, "link_hosts": 0}
        for pid, (kind, cpu) in c1.items():
            out[kind] += (cpu - c0.get(pid, (kind, 0.0))[1]) / wall * 100
            out["link_hosts"] += kind == "link_host"
        return out


def measure(n: int, hosts: int, guidance_s: float, loss_timeout_s: float | None = None) -> dict:
    marks = CpuMarks()
    swarm_link = {"hosts": hosts} if hosts else {}
    if loss_timeout_s is not None:
        swarm_link.update(lost_link_timeout_s=loss_timeout_s, lost_runtime_timeout_s=loss_timeout_s,
                          lost_host_timeout_s=loss_timeout_s)
    with tempfile.TemporaryDirectory() as tmp:
        result, _ = run_demo(guidance_s=guidance_s, glove=False, formation=FORMATIONS[n], run_root=Path(tmp),
                             console=None, world_actions=marks.on_phase, swarm_link=swarm_link or None)
        run = load_run(result.run_dir)
        guidance = run.column("phase") == "guidance"
        latency = run.column("latency_ms")[guidance]
        latency = latency[np.isfinite(latency)]
        period = run.column("period_ms")[guidance]
        jitter = np.abs(period[np.isfinite(period)] - 1000 / 80)
        t = result.summary["timing"]
    row = {"drones": n, "hosts": hosts, "formation": FORMATIONS[n], "completed": bool(result.summary["completed"])}
    if not row["completed"] or latency.size == 0 or "end" not in marks.marks:
        row["faults"] = result.summary.get("faults")
        return row
    cpu = marks.percent()
    swarmtouch_cpu = cpu["runtime"] + cpu["link_host"]
    row.update(latency_p50_ms=round(float(np.percentile(latency, 50)), 2),
               latency_p99_ms=round(float(np.percentile(latency, 99)), 2), latency_max_ms=round(float(latency.max()), 2),
               jitter_p99_ms=round(float(np.percentile(jitter, 99)), 2), work_p99_ms=round(float(t["work_p99_ms"]), 2),
               overruns=int(t["overruns"]), guidance_ticks=int(guidance.sum()),
               cpu_runtime_pct=round(cpu["runtime"], 1), cpu_link_hosts_pct=round(cpu["link_host"], 1),
               cpu_swarmtouch_pct=round(swarmtouch_cpu, 1), cpu_per_drone_pct=round(swarmtouch_cpu / n, 3),
               cpu_simulator_pct=round(cpu["simulator"], 1), link_host_processes=cpu["link_hosts"])
    return row


def micro(args) -> int:
    sys.path.insert(0, str(ROOT / "bench"))
    from tick_micro import measure as measure_tick, print_table

    rows = [measure_tick(FORMATIONS[n], n, args.ticks) for n in args.sizes]
    load = round(os.getloadavg()[0], 2)
    if args.json:
        print(json.dumps({"machine_cpus": os.cpu_count(), "load_avg_1min": load, "micro": rows}))
    else:
        print_table(rows)
        print(f"CPU us per tick per stage, mean over the ticks (one thread, in-process; load {load}); "
              "CPU ms/tick: the whole tick")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--guidance", type=float, default=30.0, help="seconds of guidance per size")
    parser.add_argument("--sizes", type=int, nargs="+", default=[4, 16, 50, 100], choices=sorted(FORMATIONS))
    parser.add_argument("--hosts", type=int, nargs="+", default=[0, 4],
                        help="link-host processes per run (0: links in the runtime's process)")
    parser.add_argument("--json", action="store_true", help="print one JSON object with every figure per size")
    parser.add_argument("--loss-timeout-s", type=float, default=None,
                        help="lost_link/lost_runtime/lost_host timeouts (default: the config's 0.5 s); a shared "
                             "machine at load 15 stalls processes past 0.5 s and the runs end in losses")
    parser.add_argument("--micro", action="store_true", help="time one tick's stages in-process (bench/tick_micro.py)")
    parser.add_argument("--ticks", type=int, default=800, help="--micro: ticks per size")
    args = parser.parse_args()
    if args.micro:
        return micro(args)
    rows = []
    head = (f"{'drones':>6} {'hosts':>5} {'lat p50':>8} {'lat p99':>8} {'lat max':>8} {'jit p99':>8} {'work p99':>8} "
            f"{'overruns':>8} {'CPU rt %':>8} {'CPU hosts %':>11} {'%/drone':>8} {'sim CPU %':>9} {'load':>5}")
    if not args.json:
        print(head, flush=True)
    for n in args.sizes:
        for hosts in args.hosts:
            if hosts > n:
                continue
            row = measure(n, hosts, args.guidance, args.loss_timeout_s)
            row["loss_timeout_s"] = args.loss_timeout_s or 0.5
            row["load_avg_1min"] = round(os.getloadavg()[0], 2)
            rows.append(row)
            if args.json:
                continue
            if "latency_p99_ms" not in row:
                print(f"{n:>6} {hosts:>5}  run did not complete: {row.get('faults')}", flush=True)
                continue
            print(f"{n:>6} {hosts:>5} {row['latency_p50_ms']:8.2f} {row['latency_p99_ms']:8.2f} {row['latency_max_ms']:8.2f} "
                  f"{row['jitter_p99_ms']:8.2f} {row['work_p99_ms']:8.2f} {row['overruns']:8d} {row['cpu_runtime_pct']:8.1f} "
                  f"{row['cpu_link_hosts_pct']:11.1f} {row['cpu_per_drone_pct']:8.3f} {row['cpu_simulator_pct']:9.1f} "
                  f"{row['load_avg_1min']:5.2f}", flush=True)
    if args.json:
        print(json.dumps({"machine_cpus": os.cpu_count(), "guidance_s": args.guidance, "runs": rows}))
    else:
        print("latency: mocap frame arrival -> last setpoint of the tick handed to the link (with hosts: published on "
              "Zenoh) [ms]; jitter: |tick period - 12.5 ms|; CPU during guidance, % of one core: runtime process, "
              "link-host processes, their sum per drone, and the simulator (not SwarmTouch's)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
