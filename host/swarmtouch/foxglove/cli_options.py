"""``--foxglove [PORT]`` and ``--foxglove-host`` for ``swarmtouch run`` and ``swarmtouch demo``."""

from __future__ import annotations

import argparse

from swarmtouch.foxglove.live import DEFAULT_PORT


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        port = -1
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"{text!r} is not a TCP port: give 0..65535 (0 picks a free one)")
    return port


def add_options(parser: argparse.ArgumentParser) -> None:
    """Add the live-Foxglove options to ``parser``."""
    parser.add_argument("--foxglove", nargs="?", type=_port, const=DEFAULT_PORT, metavar="PORT",
                        help=f"serve the flight live to Foxglove (Open connection -> ws://HOST:PORT; default port "
                             f"{DEFAULT_PORT}), with Land all / Emergency stop services")
    parser.add_argument("--foxglove-host", default="127.0.0.1", metavar="HOST",
                        help="address the Foxglove server listens on (default 127.0.0.1, this machine only; "
                             "0.0.0.0 lets anyone on the network land or stop the swarm)")


def live_address(args: argparse.Namespace) -> tuple[str, int] | None:
    """``(host, port)`` to serve on, or None without ``--foxglove``."""
    return None if args.foxglove is None else (args.foxglove_host, args.foxglove)
