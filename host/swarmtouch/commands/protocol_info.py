"""``swarmtouch protocol``: show the glove protocol this host speaks."""

from __future__ import annotations

import argparse

from swarmtouch import protocol


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("protocol", help="show the glove protocol: schema hash, patterns, messages")
    parser.set_defaults(func=run)


def _finger_levels(levels: tuple[int, ...]) -> str:
    names = {lv.value: lv.name for lv in protocol.LEVELS}
    return " ".join(f"{f.number}:{names[v]}" for f, v in zip(protocol.FINGERS, levels) if v)


def run(args: argparse.Namespace) -> int:
    print(f"SwarmTouch glove protocol v{protocol.PROTOCOL_VERSION}, schema 0x{protocol.SCHEMA_HASH:08X} "
          f"({protocol.SPEC_SOURCE}); glove firmware {'.'.join(map(str, protocol.FIRMWARE_VERSION))}")
    print(f"UART {protocol.UART_BAUD} baud, watchdog {protocol.WATCHDOG_TIMEOUT_MS} ms, "
          f"largest frame {protocol.MAX_ENCODED_FRAME_BYTES + 2} bytes on the wire")
    print("\nBuilt-in patterns (finger:level per step, then on-time / gap):")
    for p in protocol.BUILTIN_PATTERNS.values():
        steps = "  |  ".join(f"{_finger_levels(s.levels)} {s.duration_ms}/{s.gap_ms} ms" for s in p.steps)
        print(f"  {p.name}  {p.state:10s} {p.trend:10s} {p.side:5s}  {steps}")
    print("\nMessages:")
    for cls in protocol.MESSAGES_BY_NAME.values():
        kind = "universal " if cls.UNIVERSAL else ""
        print(f"  0x{cls.MSG_ID:02X} {cls.__name__:15s} {kind}{cls.DIRECTION}")
    return 0
