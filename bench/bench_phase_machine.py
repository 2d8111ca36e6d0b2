"""What the phase machine adds to a guidance tick, beside the controller it steps.

Both in one run, same inputs (the paper lab's 4 drones, a hand sweeping at 80 Hz): the
controller's own ``FormationController.step``, and ``PhaseMachine.step`` (frame intake, hand
rule, the controller, the tick's output: setpoints, extpos, row). The difference is the
machine's cost per tick; the machine is shared, so compare within one run (median of rounds).

Run: ``python bench/bench_phase_machine.py [--ticks 4000]``.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "host")]

from swarmtouch.controller.formation_controller import FormationController  # noqa: E402
from swarmtouch.controller.hand_velocity import HandPose  # noqa: E402
from swarmtouch.mocap.frame import BodyPose, MocapFrame  # noqa: E402
from swarmtouch.runtime.config import load_runtime_config  # noqa: E402
from swarmtouch.runtime.core import MocapInput, Phase, PhaseMachine, TickInputs  # noqa: E402


def frames(config, ticks: int):
    """One frame a tick: the hand sweeping, the drones at their nominal places round it."""
    nominal = np.asarray(config.formation.nominal_m, float)
    period = config.loop.period_s
    for k in range(ticks):
        t = 10.0 + k * period
        hand = np.array([0.4 * math.sin(2.1 * t), 0.0, 1.0])
        bodies = {config.hand_body: BodyPose(tuple(hand))}
        bodies.update({d.body: BodyPose(tuple(hand + p)) for d, p in zip(config.drones, nominal)})
        yield t, MocapFrame(k, t, bodies), hand, hand + nominal


def machine_in_guidance(config) -> PhaseMachine:
    machine = PhaseMachine(config)
    machine.prepare(0.0)
    machine.phase, machine.phase_started_s, machine.guidance_started_s = Phase.GUIDANCE, 10.0, 10.0
    machine.goals = np.asarray(config.formation.nominal_m, float) + (0, 0, 1.0)
    return machine


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=4000)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    doc = tomllib.loads((ROOT / "host/swarmtouch/configs/paper_lab.toml").read_text())
    doc["loop"]["guidance_s"] = 0.0
    config = load_runtime_config(doc)
    feed = list(frames(config, args.ticks))
    controller_us, machine_us = [], []
    for _ in range(args.rounds):
        controller = FormationController(config.formation, config.controller, obstacles=config.obstacles)
        start = time.perf_counter()
        for t, frame, hand, drones in feed:
            controller.step(t, HandPose(hand, stamp_s=t), drones, {})
        controller_us.append((time.perf_counter() - start) / len(feed) * 1e6)
        machine = machine_in_guidance(config)
        start = time.perf_counter()
        for t, frame, _, _ in feed:
            machine.step(TickInputs(t, MocapInput(frame, t)))
        machine_us.append((time.perf_counter() - start) / len(feed) * 1e6)
    c, m = statistics.median(controller_us), statistics.median(machine_us)
    print(f"{args.ticks} guidance ticks x {args.rounds} rounds, 4 drones (median of rounds):")
    print(f"  controller step alone   {c:7.1f} us/tick")
    print(f"  phase machine step      {m:7.1f} us/tick  (the controller included)")
    print(f"  the machine adds        {m - c:7.1f} us/tick  ({(m - c) / (1e6 / config.loop.rate_hz) * 100:.2f} % "
          f"of the {1e3 / config.loop.rate_hz:.1f} ms period)")


if __name__ == "__main__":
    main()
