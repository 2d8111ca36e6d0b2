"""``swarmtouch link-host``: own some drones' radio links for a runtime on another machine.

Run it on the PC with the Crazyradio; the runtime's config assigns drones to ``--name``
(``[[swarm_link.host]] name = "radio1", remote = true, drones = [...]``). It waits for the
runtime, connects and flies the drones it is given, lands them itself if the runtime falls silent
for ``lost_runtime_timeout_s``, and after the runtime closes waits for the next run.
"""

from __future__ import annotations

import argparse
import logging
import re
import signal
import sys


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "link-host", help="own some drones' Crazyradio links for a runtime on another machine (Zenoh)",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--connect", required=True, metavar="ENDPOINT", action="append",
                        help="the runtime's Zenoh endpoint, e.g. tcp/192.168.1.10:7447 (its swarm_link.listen)")
    parser.add_argument("--name", required=True, help="this host's name in the runtime's [[swarm_link.host]]")
    parser.add_argument("--once", action="store_true", help="exit after one run (the runtime's own hosts)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from swarmtouch.links.crazyflie import init_cflib_drivers
    from swarmtouch.signals import STOP_SIGNALS, Interrupts
    from swarmtouch.links.crazyflie.hosts.host import LinkHost

    for endpoint in args.connect:
        if not re.fullmatch(r"(tcp|udp|quic|tls)/[^/\s]+:\d+", endpoint):
            print(f"swarmtouch link-host: --connect {endpoint!r} is not a Zenoh endpoint; "
                  "write it like tcp/192.168.1.10:7447", file=sys.stderr)
            return 2
    if not args.name.strip() or "/" in args.name or "*" in args.name:
        print(f"swarmtouch link-host: --name {args.name!r} must be a word without '/' or '*'", file=sys.stderr)
        return 2
    logging.basicConfig(level=logging.WARNING, format=f"link-host {args.name}: %(levelname)s %(message)s")
    logging.getLogger("cflib.crazyflie.toccache").setLevel(logging.ERROR)
    init_cflib_drivers()
    host = LinkHost(args.name, args.connect, once=args.once)
    # Ctrl-C, SIGTERM or a closed terminal (SIGHUP): stop waiting, land this host's drones.
    signals = STOP_SIGNALS + ((signal.SIGHUP,) if hasattr(signal, "SIGHUP") else ())
    try:
        with Interrupts(signals=signals) as interrupts:
            host.start()
            print(f"link host {args.name}: waiting for the runtime at {', '.join(args.connect)}", flush=True)
            while not host.finished.wait(0.2) and not interrupts.event.is_set():
                pass
            if interrupts.event.is_set():
                print(f"link host {args.name}: interrupted ({interrupts.last}), landing its drones", file=sys.stderr)
    finally:
        host.stop()
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m swarmtouch.commands.link_host``: the command without building the whole CLI
    (the runtime starts its hosts this way: no study/figure imports, about a second faster)."""
    parser = argparse.ArgumentParser(prog="swarmtouch link-host")
    sub = parser.add_subparsers(dest="command", required=True)
    register(sub)
    args = parser.parse_args(["link-host", *(sys.argv[1:] if argv is None else argv)])
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
