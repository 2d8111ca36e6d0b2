"""``swarmtouch glove ...``: list, play and upload tactile patterns, read the glove's status,
and calibrate its motors, over the USB cable or an XBee radio."""

from __future__ import annotations

import argparse
import logging
import sys
import threading
from pathlib import Path
from typing import Callable

from swarmtouch import protocol
from swarmtouch.enum_values import name_or_number
from swarmtouch.signals import Interrupts
from swarmtouch.commands.glove_connection import CommandError, add_connection_options, connect
from swarmtouch.links.glove.link import GloveLink, GloveQueryError
from swarmtouch.links.glove.patterns import (
    PatternFileError,
    describe_step,
    load_custom_patterns,
    pattern_id,
    pattern_name,
)

GROUP = "glove"

LEVEL_NAMES = [level.name for level in protocol.LEVELS if level.value]
FINGER_NAMES = [finger.name for finger in protocol.FINGERS]

DEFINE_HELP = """\
FILE holds [[patterns]] tables, in the spec's own format:

  [[patterns]]
  slot = 0                  # 0..3, plays as `swarmtouch glove play custom0`
  name = "EI-stronger"
  steps = [
      { fingers = [3], level = "low" },                  # the level's pulse, then 600 ms
      { fingers = [2, 4], level = "mid", gap_ms = 400 },
      { levels = ["high", "off", "off", "off", "high"], duration_ms = 250 },
  ]

`swarmtouch glove patterns --toml` prints the built-in patterns in this format.
Custom patterns live in the glove's RAM: define them again after it restarts."""


# ---------------------------------------------------------------------------------- parsers


def register(subparsers: argparse._SubParsersAction) -> None:
    patterns = subparsers.add_parser("patterns", help="list the built-in patterns and their steps")
    patterns.add_argument("--toml", action="store_true", help="print them as a custom pattern file to edit")
    patterns.set_defaults(func=run_patterns)

    play = subparsers.add_parser("play", help="play a pattern and wait until it has finished")
    play.add_argument("pattern", help=f"{', '.join(protocol.BUILTIN_PATTERNS)}, custom0..custom"
                                      f"{protocol.MAX_CUSTOM_PATTERNS - 1}, or a pattern id")
    play.add_argument("--repeat", type=int, default=1, help="times to play; 0 = until Ctrl-C (default 1)")
    play.add_argument("--priority", type=int, default=0, help="0..255 (default 0)")
    add_connection_options(play)
    play.set_defaults(func=run_play)

    stop = subparsers.add_parser("stop", help="stop whatever the glove plays")
    add_connection_options(stop)
    stop.set_defaults(func=run_stop)

    status = subparsers.add_parser("status", help="the glove's firmware, calibration and link counters")
    add_connection_options(status)
    status.set_defaults(func=run_status)

    calibrate = subparsers.add_parser(
        "calibrate", help="guided: feel each level on each motor, adjust its duty, store the duties",
        description="Plays each intensity level on each motor with its current duty and lets you adjust it "
                    "until the motor vibrates at the level's frequency (low 150 Hz, mid 200 Hz, high 250 Hz; "
                    "a phone vibration-meter app or a microphone and a spectrum view help). "
                    "The duties are then stored in the glove's EEPROM.")
    calibrate.add_argument("--pulse-ms", type=int, default=800, help="how long each trial vibrates (default 800)")
    calibrate.add_argument("--step", type=int, default=5, help="duty change of one + or - (default 5)")
    calibrate.add_argument("--kick-ms", type=int, help=f"full-duty start kick per pulse, 0..{protocol.MAX_KICK_MS} "
                                                       "(default: keep the glove's)")
    calibrate.add_argument("--no-save", action="store_true", help="set the duties but do not write the EEPROM")
    add_connection_options(calibrate)
    calibrate.set_defaults(func=run_calibrate)

    define = subparsers.add_parser("define", help="upload custom patterns from a TOML file",
                                   description=DEFINE_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    define.add_argument("file", type=Path)
    add_connection_options(define)
    define.set_defaults(func=run_define)


# ---------------------------------------------------------------------------------- helpers


def _print_event(event: protocol.Event) -> None:
    kind = name_or_number(protocol.EventKind, event.kind)
    print(f"  glove {event.uptime_ms / 1000:9.3f} s  {kind:<9} {pattern_name(event.pattern)}", flush=True)


def _command_main(body: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    """Run ``body`` with the glove link's errors turned into a message and an exit code."""

    def run(args: argparse.Namespace) -> int:
        logging.basicConfig(level=logging.WARNING, format="  %(levelname)s: %(message)s")
        try:
            return body(args)
        except CommandError as exc:
            print(f"swarmtouch glove: {exc}", file=sys.stderr)
            return exc.code
        except (PatternFileError, ValueError) as exc:
            print(f"swarmtouch glove: {exc}", file=sys.stderr)
            return 2
        except GloveQueryError as exc:
            print(f"swarmtouch glove: the glove did not answer: {exc}", file=sys.stderr)
            return 1

    run.__name__ = body.__name__
    return run


def _require(result, what: str) -> None:
    if result is None:
        raise CommandError(f"{what}: no answer from the glove")
    if not result.ok:
        raise CommandError(f"{what}: {result.detail or result.outcome.value}")


# ---------------------------------------------------------------------------------- commands


def run_patterns(args: argparse.Namespace) -> int:
    patterns = sorted(protocol.BUILTIN_PATTERNS.values(), key=lambda p: p.id)
    if args.toml:
        print("# Built-in patterns as a custom pattern file: edit, then `swarmtouch glove define FILE`.")
        for slot, p in enumerate(patterns[: protocol.MAX_CUSTOM_PATTERNS]):
            print(f"\n[[patterns]]\nslot = {slot}\nname = \"{p.name}-custom\"  # {p.state}, {p.trend}\nsteps = [")
            for s in p.steps:
                levels = ", ".join(f'"{protocol.LEVELS[v].name}"' for v in s.levels)
                print(f"    {{ levels = [{levels}], duration_ms = {s.duration_ms}, gap_ms = {s.gap_ms} }},")
            print("]")
        return 0
    print("Built-in patterns (finger:level per step, then on-time / gap; fingers 1 thumb .. 5 little; side: where "
          "obstacles pushed the formation, left = thumb and index, right = ring and little):")
    for p in patterns:
        print(f"  {p.name} (id {p.id})  {p.state:<10} {p.trend:<10} {p.side:<5}  "
              + "  |  ".join(map(describe_step, p.steps)))
    levels = ", ".join(f"{lv.name} {lv.frequency_hz} Hz (duty {lv.default_duty})" for lv in protocol.LEVELS if lv.value)
    print(f"Levels: {levels}.")
    print(f"Custom slots custom0..custom{protocol.MAX_CUSTOM_PATTERNS - 1}: `swarmtouch glove define FILE`.")
    return 0


@_command_main
def run_play(args: argparse.Namespace) -> int:
    target = pattern_id(args.pattern)
    finished = threading.Event()

    def on_event(event: protocol.Event) -> None:
        _print_event(event)
        if event.pattern == target and event.kind in (protocol.EventKind.FINISHED, protocol.EventKind.PREEMPTED,
                                                      protocol.EventKind.STOPPED, protocol.EventKind.WATCHDOG):
            finished.set()

    lost: list[str] = []

    def on_link_lost(why: str) -> None:  # the glove's watchdog has stopped the pattern
        lost.append(why)
        finished.set()

    with connect(args, on_event=on_event, on_link_lost=on_link_lost) as link:
        # Catch Ctrl-C from the moment the pattern may start, so it always ends with the link's
        # Stop: a KeyboardInterrupt raised between play() and the wait would skip it.
        with Interrupts(event=finished):
            _require(link.play(target, repeat=args.repeat, priority=args.priority).wait(5.0), f"play {args.pattern}")
            if args.repeat == 0:
                print(f"playing {pattern_name(target)} until Ctrl-C", flush=True)
            finished.wait()
    return 1 if lost else 0


@_command_main
def run_stop(args: argparse.Namespace) -> int:
    with connect(args) as link:
        _require(link.stop().wait(5.0), "stop")
    print("stopped")
    return 0


@_command_main
def run_status(args: argparse.Namespace) -> int:
    with connect(args) as link:
        rtt_s = link.ping()
        status = link.status()
        calibration = link.get_calibration()
        counters = link.counters()
    source = protocol.CalibrationSource(calibration.source).name.lower()
    print(f"glove firmware {status.fw_major}.{status.fw_minor}.{status.fw_patch}, protocol 0x{status.schema_hash:08X}, "
          f"up {status.uptime_ms / 1000:.1f} s, through {link.transport.describe()} (round trip {rtt_s * 1000:.1f} ms)")
    print(f"playing: {pattern_name(status.pattern)} (priority {status.priority})")
    print(_supply_line(status.supply_mv, link.config.supply_warning_mv))
    print(f"calibration from {source}, kick {calibration.kick_ms} ms:")
    print_table(calibration.duty)
    glove_counts = {name: getattr(status, name) for name in ("frames_ok", "bad_cobs", "bad_length", "oversize",
                                                             "bad_crc", "bad_schema", "unknown_id", "nacks",
                                                             "watchdog_stops")}
    print("glove frames: " + ", ".join(f"{k} {v}" for k, v in glove_counts.items()))
    host = {"sent": counters.frames_sent_total, "received": counters.frames_received_total,
            "retries": counters.retries, "delivery_failures": counters.delivery_failures}
    print("host frames: " + ", ".join(f"{k} {v}" for k, v in host.items()))
    return 0


def _supply_line(supply_mv: int, warning_mv: int) -> str:
    if not supply_mv:
        return "supply: not measured yet"
    line = f"supply: {supply_mv / 1000:.2f} V"
    if warning_mv and supply_mv < warning_mv:
        line += f"  LOW: below supply_warning_mv = {warning_mv}; charge or replace the glove's battery"
    return line


@_command_main
def run_define(args: argparse.Namespace) -> int:
    patterns = load_custom_patterns(args.file)  # every error is reported before connecting
    with connect(args) as link:
        for pattern in patterns:
            _require(link.define_pattern(pattern.slot, pattern.steps).wait(5.0), f"define slot {pattern.slot}")
            print(f"slot {pattern.slot} ({pattern.name}): {len(pattern.steps)} steps, play it with "
                  f"`swarmtouch glove play custom{pattern.slot}` (pattern id {pattern.pattern_id})")
            for step in pattern.steps:
                print(f"    {describe_step(step)}")
    print("custom patterns live in the glove's RAM: define them again after it restarts")
    return 0


@_command_main
def run_calibrate(args: argparse.Namespace) -> int:
    if not 1 <= args.pulse_ms <= 65535 or not 1 <= args.step <= 255:
        raise CommandError("--pulse-ms must be 1..65535 and --step 1..255", 2)
    with connect(args) as link:
        current = link.get_calibration()
        duty = list(current.duty)
        kick_ms = current.kick_ms if args.kick_ms is None else args.kick_ms
        if kick_ms != current.kick_ms:  # trials play raw duties; the kick matters for patterns only
            _require(link.set_calibration(duty, kick_ms).wait(5.0), "set the kick")
        print("For each motor and level: [Enter] keep, + or - to change by "
              f"{args.step}, a number 0-255 to set it, r to feel it again, q to quit without saving.")
        for motor, finger in enumerate(FINGER_NAMES):
            for k, level in enumerate(protocol.LEVELS[1:]):
                index = motor * 3 + k
                duty[index] = _adjust(link, motor, finger, level, duty[index], args)
        print_table(duty)
        save = not args.no_save
        _require(link.set_calibration(duty, kick_ms, save=save).wait(5.0), "store the calibration")
    print("saved in the glove's EEPROM" if save else "set on the glove (not saved: it is lost at power-off)")
    return 0


def _adjust(link: GloveLink, motor: int, finger: str, level: protocol.Level, duty: int,
            args: argparse.Namespace) -> int:
    while True:
        _require(link.test_motor(motor, duty, args.pulse_ms).wait(5.0), f"vibrate the {finger}")
        answer = _ask(f"{finger} {level.name} ({level.frequency_hz} Hz) duty {duty}> ")
        if answer == "":
            return duty
        if answer == "q":
            raise CommandError("calibration abandoned: nothing was saved", 1)
        if answer == "r":
            continue
        if answer and set(answer) <= {"+"}:
            duty = min(255, duty + args.step * len(answer))
        elif answer and set(answer) <= {"-"}:
            duty = max(0, duty - args.step * len(answer))
        elif answer.isdigit() and 0 <= int(answer) <= 255:
            duty = int(answer)
        else:
            print("  Enter keeps it; + / - change it; 0-255 sets it; r replays; q quits")


def _ask(prompt: str) -> str:
    try:
        return input(prompt).strip().lower()
    except EOFError:
        raise CommandError("calibration abandoned (end of input): nothing was saved", 1) from None


def print_table(duty) -> None:
    """The duties as a finger x level table."""
    print("  " + " " * 8 + "".join(f"{name:>6}" for name in LEVEL_NAMES))
    for motor, finger in enumerate(FINGER_NAMES):
        print(f"  {finger:<8}" + "".join(f"{duty[motor * 3 + k]:>6}" for k in range(3)))



