"""``swarmtouch sim glove [--xbee]``: the glove emulator (and an XBee pair) for the host to use.

Runs the glove firmware's core natively behind a pty, prints the port(s) and the command lines to
reach it, then prints every motor change until Ctrl-C.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from pathlib import Path

from swarmtouch import protocol
from swarmtouch.signals import Interrupts

GROUP = "sim"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "glove", help="run the glove emulator (the firmware's core behind a pty), optionally behind an XBee pair",
        description="Starts the glove firmware's core compiled natively, its UART on a new pty, and prints how "
                    "to reach it. With --xbee the glove's UART is wired to an emulated XBee in transparent "
                    "mode and the host gets an emulated XBee in API mode, as with the real radios.")
    parser.add_argument("--xbee", action="store_true", help="put an XBee pair between the host and the glove")
    parser.add_argument("--api-mode", type=int, choices=(1, 2), default=2, help="the host XBee's API mode (default 2)")
    parser.add_argument("--link", type=Path, help="also make this symlink to the host's port (a stable name)")
    parser.add_argument("--eeprom", type=Path, help="file backing the glove's EEPROM (calibration survives restarts)")
    parser.add_argument("--unpaced", action="store_true",
                        help=f"move UART bytes as fast as the pty can, not at {protocol.UART_BAUD} baud")
    parser.add_argument("--latency-ms", type=float, default=0.0, help="with --xbee: radio latency each way")
    parser.add_argument("--loss", type=float, default=0.0, help="with --xbee: chance an RF packet is lost (0..1)")
    parser.add_argument("--duration", type=float, help="exit after this many seconds (default: run until Ctrl-C)")
    parser.add_argument("--quiet", action="store_true", help="do not print motor changes")
    parser.set_defaults(func=run)


def _finger(motor: int) -> str:
    return protocol.FINGERS[motor].name if 0 <= motor < len(protocol.FINGERS) else f"motor {motor}"


def run(args: argparse.Namespace) -> int:
    if not 0.0 <= args.loss <= 1.0 or args.latency_ms < 0:
        print("swarmtouch sim glove: --loss must be 0..1 and --latency-ms at least 0", file=sys.stderr)
        return 2
    with Interrupts() as interrupts:
        return _serve(args, interrupts.event)


def _serve(args: argparse.Namespace, stop: threading.Event) -> int:
    from swarmtouch_sim.glove import EmulatorBuildError, GloveEmulator, GloveEmulatorError
    from swarmtouch_sim.glove.xbee_emulator import XBeeModuleEmulator

    glove_link = None if args.xbee else args.link
    try:
        glove = GloveEmulator(clock="real", baud=0 if args.unpaced else protocol.UART_BAUD, link_path=glove_link,
                              eeprom_path=args.eeprom).start()
    except (EmulatorBuildError, GloveEmulatorError) as exc:
        print(f"swarmtouch sim glove: {exc}", file=sys.stderr)
        return 1
    xbee = None
    try:
        version = ".".join(map(str, protocol.FIRMWARE_VERSION))
        print(f"glove emulator: firmware core {version}, protocol 0x{protocol.SCHEMA_HASH:08X}, "
              f"UART {'unpaced' if args.unpaced else f'{protocol.UART_BAUD} baud'}")
        if args.xbee:
            xbee = XBeeModuleEmulator(glove.port, api_mode=args.api_mode, link_path=args.link).start()
            xbee.set_latency(args.latency_ms / 1000.0)
            xbee.set_loss(args.loss)
            remote = f"{xbee.glove_address:016X}"
            print(f"host XBee (API mode {args.api_mode}) on {xbee.port}; glove XBee {remote} (transparent)")
            print(f"  swarmtouch glove play EI --xbee --port {xbee.port} --remote {remote} --api-mode {args.api_mode}")
            print(f'  [glove] transport = "xbee"  port = "{xbee.port}"  remote = "{remote}"  api_mode = {args.api_mode}')
        else:
            print(f"glove USB serial on {glove.port}")
            print(f"  swarmtouch glove play EI --port {glove.port}")
            print(f'  [glove] transport = "serial"  port = "{glove.port}"')
        print("motor changes (glove clock):" if not args.quiet else "running", "- Ctrl-C to stop", flush=True)
        seen = 0
        deadline_s = None if args.duration is None else time.monotonic() + args.duration
        while not stop.wait(0.05):
            events = glove.motor_events(seen)
            seen += len(events)
            if not args.quiet:
                for e in events:
                    print(f"  {e.t_ms / 1000:9.3f} s  {_finger(e.motor):<7} duty {e.duty}", flush=True)
            if not glove.running:
                print("swarmtouch sim glove: the glove emulator stopped", file=sys.stderr)
                return 1
            if deadline_s is not None and time.monotonic() >= deadline_s:
                break
    finally:
        if xbee is not None:
            xbee.close()
        glove.close()
    return 0
