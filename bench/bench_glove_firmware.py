#!/usr/bin/env python3
"""Glove firmware figures: flash and RAM, and, running the real UNO ELF in simavr, Play latency,
pattern edge timing and the scheduler tick's CPU cost.

Run from a source checkout: ``python bench/bench_glove_firmware.py`` (builds what it needs).
All timings are simulated AVR time, so they do not depend on how busy this machine is.

Methods
-------
Play latency
    Play frames (each followed by a Stop after the first pulse) at random phases of the
    firmware's millis() clock and the 1.024 ms PWM carrier. Latency = first motor duty change on
    a pin minus the end of the Play frame's last stop bit. The firmware part (until its first
    ``setDuty`` call) is read off a probe on ``PwmMotors::setDuty``.
Edge timing error
    Every measured duty change minus the spec's, timed from the Play's arrival: all six
    built-in patterns in sequence (sessions shifted across the millis() error cycle), and the
    first pulses of the latency sweep.
Scheduler tick
    The firmware runs unchanged. The harness watches the program counter after each
    instruction and counts cycles around ``HardwareSerial::available()``, which ``loop()``
    calls once per iteration before ``glove.tick(millis())``. The gap from available()
    returning 0 to its next call is one pass of millis() + Glove::tick + the loop's own
    overhead; interrupt handlers that fall into the gap are counted separately and removed.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "host"), str(ROOT / "sim")]

from swarmtouch import protocol  # noqa: E402

from swarmtouch_sim import simavr_glove  # noqa: E402
from swarmtouch_sim.glove_scenarios import (  # noqa: E402
    BOOT_MS, MILLIS_CYCLE_MS, builtin_patterns_in_sequence, first_steps_at_random_phases, pattern_edge_errors,
)

CPU_MHZ = simavr_glove.CPU_HZ / 1e6
TICK_BUDGET_CYCLES = simavr_glove.CPU_HZ // 1000  # the player works in whole milliseconds


def memory(artifacts: simavr_glove.Artifacts, build_dir: Path) -> None:
    print("== Flash and RAM (avr-size, atmega328p: 32768 B flash, 2048 B RAM)")
    out = subprocess.run(
        ["make", "-s", "-C", str(ROOT / "firmware" / "glove"), "size-check", f"BUILD={build_dir}"],
        capture_output=True, text=True,
    )
    budget_line = [line for line in out.stdout.splitlines() if line.startswith("glove firmware")]
    print("  " + (budget_line[0] if budget_line else out.stdout.strip()))


def phase_sweep(artifacts: simavr_glove.Artifacts, plays: int) -> list[float]:
    """Play latency at random clock phases; returns the first-pulse edge errors [ms]."""
    print(f"\n== Play frame -> first motor edge ({plays} plays, all patterns, random clock phases; target <= 1 ms)")
    set_duty = simavr_glove.symbol_address(artifacts.elf, "PwmMotors::setDuty")
    scenario = first_steps_at_random_phases(plays)
    run = simavr_glove.run_glove(scenario.script, scenario.duration_ms, artifacts=artifacts,
                                 logged_probes=[("setDuty", set_duty)])
    pin_ms, firmware_ms, edge_errors_ms = [], [], []
    for played in scenario.plays:
        arrived_ms = run.arrival(played.play).last_ms
        window = run.all_duty_changes(arrived_ms - 1.0, arrived_ms + 25.0)
        pin_ms.append(min(c.t_ms for per_motor in window for c in per_motor) - arrived_ms)
        firmware_ms.append(min(t / 1000 for _, t in run.calls if t / 1000 >= arrived_ms) - arrived_ms)
        edge_errors_ms += [e.time_error_ms for e in pattern_edge_errors(run, played)]
    _row("to the first pin edge", pin_ms)
    _row("to the first setDuty() call", firmware_ms)
    print("  note: simavr starts a PWM output at once when analogWrite() reconfigures a timer; on silicon the first"
          "\n        pulse waits for the timer's next BOTTOM, i.e. up to one 1.024 ms carrier period more")
    return edge_errors_ms


def edge_timing(artifacts: simavr_glove.Artifacts, sessions: int, sweep_errors_ms: list[float]) -> None:
    print(f"\n== Edge timing error vs the spec, timed from the Play's arrival (target <= 1 ms)")
    onsets, offsets, worst_by_pattern = [], [], {}
    stack = 0
    for k in range(sessions):
        scenario = builtin_patterns_in_sequence(start_ms=BOOT_MS + k * MILLIS_CYCLE_MS / sessions + k / sessions)
        run = simavr_glove.run_glove(scenario.script, scenario.duration_ms, artifacts=artifacts)
        stack = max(stack, run.stack_bytes)
        for played in scenario.plays:
            for e in pattern_edge_errors(run, played):
                (onsets if e.expected.duty else offsets).append(e.time_error_ms)
                name = played.pattern.name
                worst_by_pattern[name] = max(worst_by_pattern.get(name, 0.0), abs(e.time_error_ms))
    everything = onsets + offsets
    print(f"  all six patterns x {sessions} sessions: worst |error| {max(map(abs, everything)):.3f} ms over "
          f"{len(everything)} edges (mean {statistics.fmean(everything):+.3f} ms)")
    _row("onsets (late > 0)", onsets)
    _row("offsets", offsets)
    print("  worst per pattern: " + ", ".join(f"{n} {w:.3f}" for n, w in worst_by_pattern.items()) + " ms")
    print(f"  first pulses at random phases: worst |error| {max(map(abs, sweep_errors_ms)):.3f} ms over "
          f"{len(sweep_errors_ms)} edges")
    _row("", sweep_errors_ms)
    print("  why: the player's clock counts whole milliseconds from micros() (4 us steps), and loop() ticks"
          "\n       every ~16-18 us; the rest is simavr starting PWM output at once (see above)")
    print(f"  deepest stack seen: {stack} bytes (add to the static RAM above)")


def tick_cost(artifacts: simavr_glove.Artifacts) -> None:
    print("\n== Scheduler tick: cycles from loop()'s idle Serial.available() to its next call"
          " (= millis() + Glove::tick + loop overhead, ISRs removed)")
    available = simavr_glove.symbol_address(artifacts.elf, "HardwareSerial::available()")
    cases = {}
    idle = simavr_glove.GloveScript()
    idle.heartbeats(BOOT_MS, 1500.0)
    cases["idle, link alive"] = idle
    playing = simavr_glove.GloveScript()
    playing.send(BOOT_MS, protocol.Play(pattern=protocol.PatternId.CD, repeat=0, priority=1))
    playing.heartbeats(BOOT_MS + protocol.HEARTBEAT_PERIOD_MS, 3000.0)
    cases["looping CD"] = playing
    for label, script in cases.items():
        end_ms = max(t.due_ms for t in script.transmissions) + 50.0
        run = simavr_glove.run_glove(script, end_ms, artifacts=artifacts, probes=[("available", available)])
        probe = run.probes["available"]
        tick = probe["without_isr"]["gap_zero"]
        tick_isr = probe["with_isr"]["gap_zero"]
        period = probe["with_isr"]["period"]
        print(f"  {label:17s} ticks {tick['count']:8d}  cycles p50 {tick['p50']:4d}  p99 {tick['p99']:4d}  "
              f"max {tick['max']:5d} ({tick['max'] / CPU_MHZ:6.1f} us, {100 * tick['max'] / TICK_BUDGET_CYCLES:4.1f} % of 1 ms)"
              f"  | with ISRs max {tick_isr['max']:5d}  | loop period p50 {period['p50']} cycles"
              f" = {CPU_MHZ * 1000 / period['p50']:.0f} ticks/ms")


def _row(label: str, values_ms: list[float]) -> None:
    print(f"  {label:30s} min {min(values_ms):+.3f}  median {statistics.median(values_ms):+.3f}  "
          f"max {max(values_ms):+.3f} ms")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--build", type=Path, default=simavr_glove.DEFAULT_BUILD, help="build directory")
    parser.add_argument("--plays", type=int, default=96, help="Play frames in the random-phase sweep")
    parser.add_argument("--sessions", type=int, default=2, help="six-pattern sessions (clock phases) for edge timing")
    args = parser.parse_args()
    artifacts = simavr_glove.build(args.build)
    memory(artifacts, args.build)
    sweep_errors_ms = phase_sweep(artifacts, args.plays)
    edge_timing(artifacts, args.sessions, sweep_errors_ms)
    tick_cost(artifacts)
    return 0


if __name__ == "__main__":
    sys.exit(main())
