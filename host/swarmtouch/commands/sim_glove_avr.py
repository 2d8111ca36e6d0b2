"""``swarmtouch sim glove-avr``: play patterns on the glove's real UNO firmware in simavr.

Builds the firmware ELF and the simavr harness (Debian's gcc-avr, arduino-core-avr, simavr,
libsimavr-dev), plays the patterns with heartbeats keeping the link up, and prints what the
motor pins did next to what the spec says, and what the glove answered.
"""

from __future__ import annotations

import argparse

from swarmtouch import protocol

GROUP = "sim"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "glove-avr", help="play patterns on the real glove firmware in simavr and show the motor pins",
        description=__doc__.splitlines()[0],
    )
    parser.add_argument("--play", nargs="+", default=list(protocol.BUILTIN_PATTERNS), metavar="PATTERN",
                        choices=list(protocol.BUILTIN_PATTERNS),
                        help="built-in patterns to play one after the other (default: all six)")
    parser.add_argument("--build", default=None, help="build directory (default: <repo>/build)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from swarmtouch_sim import simavr_glove
    from swarmtouch_sim.glove_scenarios import builtin_patterns_in_sequence, pattern_edge_errors
    from swarmtouch_sim.pattern_timeline import TimelineMismatch

    try:
        artifacts = simavr_glove.build(args.build)
    except simavr_glove.SimavrBuildError as exc:
        print(f"error: {exc}")
        return 1
    scenario = builtin_patterns_in_sequence(args.play)
    print(f"simulating {scenario.duration_ms / 1000:.1f} s of the UNO running {artifacts.elf} ...")
    run_ = simavr_glove.run_glove(scenario.script, scenario.duration_ms, artifacts=artifacts)
    print(f"done in {run_.wall_s:.1f} s; UART receiver on at {run_.uart_ready_us / 1000:.2f} ms, "
          f"deepest stack {run_.stack_bytes} bytes\n")
    worst_ms = 0.0
    for played in scenario.plays:
        arrived_ms = run_.arrival(played.play).last_ms
        print(f"{played.pattern.name} ({played.pattern.state}, {played.pattern.trend}): Play complete at {arrived_ms:.3f} ms")
        try:
            errors = pattern_edge_errors(run_, played)
        except TimelineMismatch as exc:
            print(f"  MISMATCH: {exc}")
            return 1
        for e in sorted(errors, key=lambda e: (e.expected.t_ms, e.motor)):
            print(f"  {e.expected.t_ms - arrived_ms:7.1f} ms  {protocol.FINGERS[e.motor].name:6s} -> duty {e.measured.duty:6.2f}"
                  f"  (spec {e.expected.duty:5.1f})  edge {e.time_error_ms:+.3f} ms")
            worst_ms = max(worst_ms, abs(e.time_error_ms))
    print("\nreplies:")
    for reply in run_.replies:
        print(f"  {reply.start_us / 1000:10.3f} ms  {reply.frame}")
    print(f"\nworst edge error {worst_ms:.3f} ms")
    return 0
