"""One 80 Hz tick of the runtime, stage by stage, without sockets or other processes
(``bench/bench_runtime.py --micro``): what the runtime's own code costs per tick and per drone.

The stages are the real code on the real objects, in the order a guidance tick runs them:

- ``natnet``: a NAT_FRAMEOFDATA payload from the fake Motive server (NatNet 4.1, rigid bodies
  only, as the demo streams) parsed and turned into a ``MocapFrame`` (the natnet thread's work);
- ``step``: the phase machine's guidance tick (frame, controller, setpoints, the row's state);
- ``row``: the tick's record (:func:`swarmtouch.runtime.record.row`);
- ``extra``: the Foxglove extras the loop copies (:meth:`FoxglovePublisher.extra`);
- ``writer``: the writer thread's work for the tick (``ticks.csv``, ``/swarmtouch/tick``, the
  Foxglove channels, ``/scene`` at its rate), into a real run directory;
- ``live``: a live-state copy (the console takes one at up to 20 Hz; not in ``total``).

Times are this thread's CPU time (``CLOCK_THREAD_CPUTIME_ID``), the mean per tick over all
ticks (so ``/scene``'s ticks and run.mcap's chunk flushes count at their rate): preemption by
other processes does not count, but on a busy machine caches and shared cores still make every
figure larger, so compare ratios between sizes, stages and versions within one run (or the
minimum over alternating runs), not absolute figures across runs. ``cpu_ms_per_tick`` is the
thread's CPU for the whole tick, ``core_pct_at_80hz`` the same as a share of one core.
``reference_us`` is a fixed piece of work (formatting 200 floats as JSON) timed after every
tick, under the same conditions: ``total_per_reference`` (the tick in units of it) compares
across runs and machines far better than microseconds do.
"""

from __future__ import annotations

import gc
import json
import math
import tempfile
import time
from pathlib import Path

import natnet
import numpy as np
import tomli_w

from swarmtouch.foxglove.publisher import FoxglovePublisher, scene_for
from swarmtouch.mocap.natnet_frame import read_bodies
from swarmtouch.mocap.natnet_source import NatNetConfig, NatNetSource
from swarmtouch.runlog import RunLogWriter, new_run_dir
from swarmtouch.runlog.writer import MCAP_FLUSH_S
from swarmtouch.runtime import record
from swarmtouch.runtime.config import load_runtime_config
from swarmtouch.runtime.core import TELEMETRY_EVERY_TICKS, DroneTelemetry, MocapInput, Phase, PhaseMachine, TickInputs
from swarmtouch.runtime.live_state import machine_state
from swarmtouch_sim.demo import demo_config_text
from swarmtouch_sim.mocap import natnet_wire as wire

STAGES = ("natnet", "step", "row", "extra", "writer")
#: The reference work timed after every tick (see the module's docstring).
REFERENCE = [k * 0.1234567 for k in range(200)]
PERIOD_S = 1.0 / 80.0
VERSION = (4, 1)


def config_for(formation: str, n: int):
    """The demo's runtime config for ``n`` drones in ``formation`` (nothing is connected)."""
    info = {"uris": [f"udp://127.0.0.1:{20000 + i}" for i in range(n)], "drones": [f"cf{i + 1}" for i in range(n)],
            "formation": formation, "mocap": {"type": "natnet", "server_ip": "127.0.0.1", "local_ip": "127.0.0.1",
                                              "multicast": False, "command_port": 1510, "data_port": 1511}}
    text = demo_config_text(info, guidance_s=86400.0)
    return load_runtime_config(__import__("tomllib").loads(text), text=text)


def _payload(index: int, hand_m, drones_m, quat) -> bytes:
    bodies = [wire.WireBody(1, "hand", tuple(hand_m), (0.0, 0.0, 0.0, 1.0))]
    bodies += [wire.WireBody(k + 2, f"cf{k + 1}", tuple(p), quat) for k, p in enumerate(drones_m)]
    stamps = wire.FrameStamps(timestamp_s=index * PERIOD_S)
    packet = wire.encode_frame(index, bodies, stamps, natnet_version=VERSION, marker_sets=False)
    return wire.split_packet(packet)[1]


def _source(cfg) -> NatNetSource:
    source = NatNetSource(NatNetConfig(multicast=False))
    source._names = {1: cfg.hand_body, **{k + 2: body for k, body in enumerate(cfg.bodies)}}
    source._modeldefs_received = 1
    return source


def measure(formation: str, n: int, ticks: int) -> dict:
    """Mean CPU microseconds per stage for ``ticks`` guidance ticks of ``n`` drones."""
    cfg = config_for(formation, n)
    machine = PhaseMachine(cfg)
    machine.prepare(0.0)
    machine.start(0.0)
    nominal = np.asarray(cfg.formation.nominal_m, float) + (0.0, 0.0, 1.0)
    machine.phase, machine.phase_started_s, machine.guidance_started_s = Phase.GUIDANCE, 0.0, 0.0
    machine.goals = nominal.copy()
    source = _source(cfg)
    version = natnet.Version(*VERSION)
    foxglove = FoxglovePublisher(n)
    quat = (0.0, 0.0, 0.0, 1.0)
    vbat = tuple(DroneTelemetry(i, 3.9 - 1e-3 * i, 0, 3) for i in range(n))
    # The frames first (the simulator's work): the drones follow their goals with a lag, the hand sweeps.
    payloads, pos = [], nominal.copy()
    for k in range(ticks):
        t = k * PERIOD_S
        hand = (0.4 * math.sin(2.1 * t), 0.6 * math.sin(0.7 * t), 1.0)
        pos = pos + 0.1 * (nominal + np.array(hand) - (0.0, 0.0, 1.0) - pos)
        payloads.append(_payload(k, hand, pos.tolist(), quat))
    samples = {name: [] for name in (*STAGES, "live", "reference")}
    clock = time.thread_time_ns
    with tempfile.TemporaryDirectory() as tmp:
        columns = record.columns(cfg.formation)
        log = RunLogWriter(new_run_dir(Path(tmp), "micro"), columns, cfg.text, scene=scene_for(cfg, columns))
        # The writer's work runs on this thread instead of its own (which would flush run.mcap under
        # it): its thread is stopped, and the chunk is flushed here as often as it would flush it.
        log._queue.put(("stop", 0, None))
        log._thread.join()
        flush_every = round(MCAP_FLUSH_S / PERIOD_S)
        try:
            gc.freeze()  # as the runtime does once connected: the cyclic collector skips what is built so far
            cpu0 = time.thread_time()
            for k, payload in enumerate(payloads):
                now = 0.05 + k * PERIOD_S
                t0 = clock()
                source._on_bodies(read_bodies(payload, version), now)
                received = source.latest()
                t1 = clock()
                telemetry = vbat if k % TELEMETRY_EVERY_TICKS == 0 else None
                out = machine.step(TickInputs(now, MocapInput(received.frame, received.arrival_s), telemetry=telemetry))
                t2 = clock()
                out.row.latency_ms, out.row.period_ms = 1.0 + 1e-3 * (k % 97), 12.5 + 1e-3 * (k % 89)  # as the loop sets them
                values = record.row(out.row, cfg.formation)
                t3 = clock()
                extra = foxglove.extra(None, machine.drone_quat, machine.hand_pose, machine.obstacle_pos,
                                       machine.link_lost, machine.vbat_v)
                t4 = clock()
                log._write_tick(time.time_ns(), values, extra)
                if k % flush_every == flush_every - 1:
                    log._mcap.flush()
                t5 = clock()
                machine_state(machine, now)
                t6 = clock()
                json.dumps(REFERENCE)
                t7 = clock()
                for name, a, b in zip((*STAGES, "live", "reference"), (t0, t1, t2, t3, t4, t5, t6),
                                      (t1, t2, t3, t4, t5, t6, t7)):
                    samples[name].append((b - a) / 1e3)
            cpu_s = time.thread_time() - cpu0
        finally:
            log.close()
            gc.unfreeze()
    if machine.phase != Phase.GUIDANCE or log.scene_error is not None:
        raise RuntimeError(f"micro-bench left guidance ({machine.phase}) or the scene failed ({log.scene_error!r})")
    mean = {name: float(np.mean(v)) for name, v in samples.items()}
    total = sum(mean[s] for s in STAGES)
    return {"drones": n, "formation": formation, "ticks": ticks, **{f"{s}_us": round(mean[s], 1) for s in mean},
            "total_us": round(total, 1), "total_us_per_drone": round(total / n, 2),
            "total_per_reference": round(total / mean["reference"], 2),
            "cpu_ms_per_tick": round(cpu_s / ticks * 1e3, 3),
            "core_pct_at_80hz": round(cpu_s / ticks * 80 * 100, 2)}


def print_table(rows: list[dict]) -> None:
    head = " ".join(f"{s + ' us':>10}" for s in (*STAGES, "live", "reference"))
    print(f"{'drones':>6} {head} {'total us':>9} {'us/drone':>9} {'x ref':>6} {'CPU ms/tick':>11} {'% core@80Hz':>11}")
    for r in rows:
        cells = " ".join(f"{r[s + '_us']:10.1f}" for s in (*STAGES, "live", "reference"))
        print(f"{r['drones']:>6} {cells} {r['total_us']:9.1f} {r['total_us_per_drone']:9.2f} {r['total_per_reference']:6.1f} "
              f"{r['cpu_ms_per_tick']:11.3f} {r['core_pct_at_80hz']:11.2f}")
    base = rows[0]
    for r in rows[1:]:
        ratios = ", ".join(f"{s} x{r[s + '_us'] / max(base[s + '_us'], 1e-9):.1f}" for s in STAGES)
        print(f"  {r['drones']} vs {base['drones']} drones: {ratios}; total x{r['total_us'] / base['total_us']:.1f}")
