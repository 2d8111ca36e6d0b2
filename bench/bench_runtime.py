#!/usr/bin/env python3
"""The whole runtime against the simulated world: mocap-frame-to-last-setpoint latency, tick
jitter and host CPU, for 4, 16 and 50 drones at 80 Hz (targets: p99 <= 2 ms at 4 drones,
<= 5 ms at 50). Not a test: prints its figures. The machine is shared: compare within one run.

    python bench/bench_runtime.py [--guidance 15] [--sizes 4 16 50]
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "host"), str(ROOT / "sim")]

from swarmtouch.runlog import load_run  # noqa: E402
from swarmtouch_sim.demo import run_demo  # noqa: E402

FORMATIONS = {4: "rhombus", 16: "grid:4x4", 50: "grid:5x10"}


def cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--guidance", type=float, default=15.0, help="seconds of guidance per size")
    parser.add_argument("--sizes", type=int, nargs="+", default=[4, 16, 50], choices=sorted(FORMATIONS))
    args = parser.parse_args()
    print(f"{'drones':>6} {'formation':>10} {'lat p50':>8} {'lat p99':>8} {'lat max':>8} {'jitter p99':>10} "
          f"{'work p99':>9} {'overruns':>9} {'CPU %':>6} {'CPU %/drone':>11}")
    for n in args.sizes:
        with tempfile.TemporaryDirectory() as tmp:
            start_cpu, start = cpu_s(), time.monotonic()
            result, _ = run_demo(guidance_s=args.guidance, glove=False, formation=FORMATIONS[n],
                                 run_root=Path(tmp), console=None)
            cpu = (cpu_s() - start_cpu) / (time.monotonic() - start) * 100
            run = load_run(result.run_dir)
            guidance = run.column("phase") == "guidance"
            latency = run.column("latency_ms")[guidance]
            latency = latency[np.isfinite(latency)]
            period = run.column("period_ms")[guidance]
            jitter = np.abs(period[np.isfinite(period)] - 1000 / 80)
            t = result.summary["timing"]
            if not result.summary["completed"] or latency.size == 0:
                print(f"{n:>6} {FORMATIONS[n]:>10}  run did not complete: {result.summary['faults']}")
                continue
            print(f"{n:>6} {FORMATIONS[n]:>10} {np.percentile(latency, 50):8.2f} {np.percentile(latency, 99):8.2f} "
                  f"{latency.max():8.2f} {np.percentile(jitter, 99):10.2f} {t['work_p99_ms']:9.2f} "
                  f"{t['overruns']:9d} {cpu:6.1f} {cpu / n:11.2f}")
    print("latency: mocap frame arrival -> last setpoint of the tick handed to the links [ms]; "
          "jitter: |tick period - 12.5 ms|; CPU: this process (runtime + cflib + natnet) over the whole run")
    return 0


if __name__ == "__main__":
    sys.exit(main())
