"""Benchmarks of the Crazyflie swarm link against the simulated swarm (a separate process).

Prints, for 4/16/50 drones:
  * connect time to fully_connected (cold, and with the TOC cache warm);
  * per-tick cost of send_setpoints + send_extpos at 80 Hz, host CPU, and loss
    (what the simulator received against what the loop posted);
and, in one process, the latency from a setpoint leaving the host to the simulated drone
reacting (thrust/attitude command) and moving 1 cm.

Run: .venv/bin/python bench/bench_swarm_link.py [--drones 4 16 50] [--seconds 5]
The machine is shared: compare figures within one run.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "host"), str(ROOT / "sim")]

from swarmtouch.links.crazyflie import CrazyflieSwarmLink, SwarmLinkConfig  # noqa: E402

logging.getLogger("cflib.crazyflie.toccache").setLevel(logging.ERROR)
logging.getLogger("swarmtouch.links.crazyflie.swarm_link").setLevel(logging.ERROR)


class SimProcess:
    """``swarmtouch sim swarm`` in its own process, as a user would run it."""

    def __init__(self, n_drones: int) -> None:
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "host"), str(ROOT / "sim")]))
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "swarmtouch", "sim", "swarm", "--drones", str(n_drones),
             "--base-port", "0", "--counters-on-exit"], stdout=subprocess.PIPE, text=True, env=env)
        self.proc.stdout.readline()
        self.uris = [self.proc.stdout.readline().strip() for _ in range(n_drones)]

    def cpu_s(self) -> float:
        """User + system CPU seconds the simulator process has used."""
        fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def stop(self) -> list[dict]:
        """Stop it; returns its per-drone counters."""
        self.proc.send_signal(signal.SIGINT)
        out, _ = self.proc.communicate(timeout=30)
        return [json.loads(line) for line in out.splitlines() if line.startswith("{")]


def bench_connect(n: int, cache_dir: str) -> tuple[float, float]:
    sim = SimProcess(n)
    try:
        times = []
        for cache in (None, cache_dir):
            cfg = SwarmLinkConfig(connect_timeout_s=60.0, telemetry_period_ms=0, toc_cache_dir=cache)
            link = CrazyflieSwarmLink(sim.uris, cfg)
            start = time.perf_counter()
            link.connect()
            times.append(time.perf_counter() - start)
            link.close()
        return times[0], times[1]
    finally:
        sim.stop()


def bench_streaming(n: int, seconds: float) -> dict:
    sim = SimProcess(n)
    try:
        cfg = SwarmLinkConfig(connect_timeout_s=60.0)
        with CrazyflieSwarmLink(sim.uris, cfg) as link:
            pos = np.zeros((n, 3))
            pos[:, 0] = np.arange(n) * 0.5
            pos[:, 2] = 0.0
            ticks = int(seconds * 80)
            costs = []
            cpu0, wall0, sim_cpu0 = time.process_time(), time.perf_counter(), sim.cpu_s()
            next_tick = time.perf_counter()
            for k in range(ticks):
                t0 = time.perf_counter()
                link.send_extpos(pos)
                link.send_setpoints(pos)
                costs.append(time.perf_counter() - t0)
                next_tick += 1 / 80
                time.sleep(max(next_tick - time.perf_counter(), 0.0))
            link.flush(5.0)
            cpu = time.process_time() - cpu0
            wall = time.perf_counter() - wall0
            sim_cpu = sim.cpu_s() - sim_cpu0
            counters = link.counters()
            link.stop_streaming()
        sim_counts = sim.stop()
    except BaseException:
        sim.stop()
        raise
    costs_ms = np.array(costs) * 1e3
    posted = ticks * n
    received = sum(c["setpoints_received"] for c in sim_counts) - n  # minus close_link's stop
    return dict(n=n, tick_mean_ms=costs_ms.mean(), tick_p99_ms=np.percentile(costs_ms, 99),
                host_cpu_pct=100 * cpu / wall, sim_cpu_pct=100 * sim_cpu / wall,
                superseded=sum(c.stream_superseded for c in counters),
                setpoints_posted=posted, setpoints_received=received,
                extpos_received=sum(c["extpos_received"] for c in sim_counts))


def bench_latency(trials: int) -> dict:
    from swarmtouch_sim.swarm import SimulatedSwarm, SwarmConfig

    react, move = [], []
    with SimulatedSwarm(SwarmConfig(n_drones=1, base_port=0)) as swarm:
        with CrazyflieSwarmLink(swarm.uris, SwarmLinkConfig(connect_timeout_s=10.0)) as link:
            link.takeoff(0.5, 1.0)
            time.sleep(2.5)
            x = 0.0
            for k in range(trials):
                for _ in range(160):  # settle at x for 2 s
                    link.send_setpoints(np.array([[x, 0.0, 0.5]]))
                    time.sleep(1 / 80)
                base = swarm.state(0)
                x += 0.3 if k % 2 == 0 else -0.3
                sent = time.perf_counter()
                link.send_setpoints(np.array([[x, 0.0, 0.5]]))
                t_react = t_move = None
                while t_move is None and time.perf_counter() - sent < 1.0:
                    s = swarm.state(0)
                    now = time.perf_counter()
                    if t_react is None and abs(s.rpy_rad[1] - base.rpy_rad[1]) > np.radians(0.5):
                        t_react = now - sent
                    if abs(s.pos_m[0] - base.pos_m[0]) > 0.01:
                        t_move = now - sent
                    time.sleep(0.0005)
                    if int((now - sent) * 80) > int((now - sent - 0.0005) * 80):
                        link.send_setpoints(np.array([[x, 0.0, 0.5]]))
                react.append(t_react)
                move.append(t_move)
    r = np.array([v for v in react if v is not None]) * 1e3
    m = np.array([v for v in move if v is not None]) * 1e3
    return dict(react_median_ms=np.median(r), react_p90_ms=np.percentile(r, 90),
                move_median_ms=np.median(m), move_p90_ms=np.percentile(m, 90))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    parser.add_argument("--drones", type=int, nargs="+", default=[4, 16, 50])
    parser.add_argument("--seconds", type=float, default=5.0, help="streaming time per swarm size")
    parser.add_argument("--latency-trials", type=int, default=10)
    args = parser.parse_args()

    print("connect to fully_connected (simulator in its own process):")
    with tempfile.TemporaryDirectory() as cache:
        for n in args.drones:
            cold, warm = bench_connect(n, cache)
            print(f"  {n:3d} drones: {cold:6.2f} s cold, {warm:6.2f} s with TOC cache")

    print(f"\nstreaming extpos + setpoints at 80 Hz for {args.seconds:.0f} s:")
    print("  drones  tick mean  tick p99  host CPU  sim CPU  superseded  setpoints recv/posted")
    for n in args.drones:
        r = bench_streaming(n, args.seconds)
        print(f"  {r['n']:6d}  {r['tick_mean_ms']:6.3f} ms {r['tick_p99_ms']:6.3f} ms "
              f"{r['host_cpu_pct']:7.1f}% {r['sim_cpu_pct']:7.1f}%  {r['superseded']:10d}  "
              f"{r['setpoints_received']}/{r['setpoints_posted']}")

    print("\nsetpoint step to simulated drone (one process; includes UDP, sender thread, "
          "10 ms control tick):")
    lat = bench_latency(args.latency_trials)
    print(f"  attitude reacts: median {lat['react_median_ms']:.1f} ms, p90 {lat['react_p90_ms']:.1f} ms")
    print(f"  moved 1 cm:      median {lat['move_median_ms']:.1f} ms, p90 {lat['move_p90_ms']:.1f} ms")


if __name__ == "__main__":
    main()
