#!/usr/bin/env python3
"""What the Foxglove channels cost the 80 Hz loop (issue 14: at most 0.3 ms p99 at 4 drones).

Three figures per tick, for 4 and 16 drones (``--sizes``), measured in one run (the machine is shared:
compare within a run):

- loop: what the control loop itself does, ``FoxglovePublisher.extra`` + ``RunLogWriter.tick``,
  against ``RunLogWriter.tick`` alone (the baseline the loop paid before);
- build+encode: what the writer thread does per tick for the Foxglove channels (build the
  foxglove-sdk messages, encode them), off the loop but sharing its GIL;
- the same with a live server attached (logging each message to a foxglove-sdk channel).

    python bench/bench_foxglove.py [--ticks 4000]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "host"), str(ROOT / "sim")]

from swarmtouch.controller.formation import grid, rhombus  # noqa: E402
from swarmtouch.foxglove.publisher import FoxglovePublisher, scene_every_ticks  # noqa: E402
from swarmtouch.foxglove.scene import SceneBuilder  # noqa: E402
from swarmtouch.runlog import RunLogWriter, new_run_dir  # noqa: E402
from swarmtouch.runtime import record  # noqa: E402


def row(formation, k: int) -> list:
    pos = np.asarray(formation.nominal_m) + (0.001 * k, 0.0, 1.0)
    return record.row(record.TickState(t_s=k / 80, phase="guidance", hand_pos_m=np.array([0.0, 0.001 * k, 1.2]),
                                       drone_pos_m=pos, goals_m=pos + 0.02, controller=None, pattern_sent="",
                                       latency_ms=1.0, period_ms=12.5, overrun=False), formation)


def grid_of(n: int):
    """A grid formation of ``n`` drones (rows of 4 up to 16 drones, of 10 above)."""
    cols = 4 if n <= 16 else 10
    if n % cols:
        raise SystemExit(f"--sizes: {n} is not a full grid of rows of {cols}; use 4, 8, 12, 16 or a multiple of 10")
    return grid(n // cols, cols)


def pct(samples: list[float]) -> str:
    a = np.asarray(samples) * 1e3
    return f"median {np.median(a):6.3f} ms  mean {np.mean(a):6.3f} ms  p99 {np.percentile(a, 99):6.3f} ms"


def bench(formation, ticks: int, root: Path) -> None:
    n = formation.n_drones
    columns = record.columns(formation)
    scene = SceneBuilder(columns, formation.drones, [(link.child, link.parent) for link in formation.links],
                         ((-3, -3, 0), (3, 3, 2.5)), scene_every_ticks=scene_every_ticks(n, 80.0))
    rows = [row(formation, k) for k in range(ticks)]
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    publisher = FoxglovePublisher(n)
    link_lost = np.zeros(n, dtype=bool)
    plain = RunLogWriter(new_run_dir(root, "plain"), columns, "")
    fox = RunLogWriter(new_run_dir(root, "fox"), columns, "", scene=scene)
    base, loop = [], []
    for k in range(ticks):
        t0 = time.perf_counter()
        plain.tick(rows[k])
        t1 = time.perf_counter()
        fox.tick(rows[k], publisher.extra(None, quat, None, {}, link_lost))
        t2 = time.perf_counter()
        base.append(t1 - t0)
        loop.append(t2 - t1)
        if k % 8 == 0:
            time.sleep(0.001)  # let the writer threads drain, as the loop's sleeps do
    plain.close()
    fox.close()
    extra = publisher.extra(None, quat, None, {}, link_lost)
    build = []
    for k in range(min(ticks, 2000)):
        t0 = time.perf_counter()
        for _, message in scene.messages(rows[k], extra, k):
            if not isinstance(message, dict):
                message.encode()
        build.append(time.perf_counter() - t0)
    from swarmtouch.foxglove.live import LiveServer

    live = LiveServer("127.0.0.1", 0, on_land=lambda: "", on_emergency_stop=lambda: "")
    served = RunLogWriter(new_run_dir(root, "live"), columns, "", scene=scene)
    served.live = live
    t0 = time.perf_counter()
    for k in range(min(ticks, 2000)):
        served.tick(rows[k], extra)
    served.close()
    per_tick_live = (time.perf_counter() - t0) / min(ticks, 2000)
    live.close()
    print(f"{n:3d} drones  loop, tick() alone:         {pct(base)}")
    print(f"{n:3d} drones  loop, extra() + tick():     {pct(loop)}")
    print(f"{n:3d} drones  writer, build + encode:     {pct(build)}  (/scene every {scene.scene_every_ticks} ticks)")
    print(f"{n:3d} drones  writer, all channels + live: mean {per_tick_live * 1e3:6.3f} ms per tick")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=4000)
    parser.add_argument("--sizes", default="4,16", help="swarm sizes, comma-separated (4: the rhombus, n: a grid)")
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            bench(rhombus() if n == 4 else grid_of(n), args.ticks, Path(tmp))


if __name__ == "__main__":
    main()
