"""How glove commands reach the glove: the connection options, the link config they make, and
connecting with the link's message turned into a one-line error.

Shared by ``swarmtouch glove ...`` and ``swarmtouch study run``.
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path
from typing import Callable

from swarmtouch import protocol
from swarmtouch.links.glove.link import GloveConnectError, GloveLink
from swarmtouch.links.glove.config import GloveLinkConfig, parse_glove_config
from swarmtouch.paramsets import ConfigError


class CommandError(Exception):
    """A failure to report as one line on stderr, with the exit code to return."""

    def __init__(self, message: str, code: int = 1) -> None:
        super().__init__(message)
        self.code = code


def add_connection_options(parser: argparse.ArgumentParser) -> None:
    """Add --port, --baud, --xbee, --remote, --api-mode and --config (read by :func:`link_config`)."""
    group = parser.add_argument_group("how to reach the glove")
    group.add_argument("--port", help="serial port or pyserial URL: the UNO's USB port, or with --xbee the host "
                                      "XBee's port (e.g. /dev/ttyACM0, /dev/ttyUSB0)")
    group.add_argument("--baud", type=int, help=f"line speed (default {protocol.UART_BAUD})")
    group.add_argument("--xbee", action="store_true", help="through a local XBee in API mode (digi-xbee)")
    group.add_argument("--remote", help="with --xbee: the glove XBee's 64-bit address, e.g. 0013A20040A1B2C3")
    group.add_argument("--api-mode", type=int, choices=(1, 2), help="with --xbee: the host XBee's AP (default 2)")
    group.add_argument("--config", type=Path, help="a TOML file whose [glove] table says all of the above; "
                                                  "options given here override it")


def link_config(args: argparse.Namespace) -> GloveLinkConfig:
    """The link's config from ``--config`` and the connection options (options win)."""
    table: dict = {}
    if args.config is not None:
        try:
            document = tomllib.loads(args.config.read_text(encoding="utf-8"))
        except OSError as exc:
            raise CommandError(f"cannot read {args.config}: {exc.strerror}", 2) from None
        except tomllib.TOMLDecodeError as exc:
            raise CommandError(f"{args.config} is not valid TOML: {exc}", 2) from None
        if not isinstance(document.get("glove"), dict):
            raise CommandError(f"{args.config} has no [glove] table", 2)
        table = dict(document["glove"])
    if args.xbee:
        table["transport"] = "xbee"
    for option, key in (("port", "port"), ("baud", "baud"), ("remote", "remote"), ("api_mode", "api_mode")):
        value = getattr(args, option)
        if value is not None:
            table[key] = value
    if "port" not in table:
        raise CommandError("say where the glove is: --port /dev/ttyACM0 (USB), or --xbee --port /dev/ttyUSB0 "
                           "--remote 0013A200XXXXXXXX, or --config FILE", 2)
    if table.get("transport", "serial") == "xbee" and "remote" not in table:
        raise CommandError("--xbee needs --remote: the glove XBee's 64-bit address (SH+SL, on its label)", 2)
    try:
        return parse_glove_config(table)
    except ConfigError as exc:
        raise CommandError(str(exc), 2) from None


def connect(args: argparse.Namespace, on_link_lost: Callable[[str], None] | None = None, **callbacks) -> GloveLink:
    """Connect as the options say; raises :class:`CommandError` with the link's message."""
    config = link_config(args)

    def lost(why: str) -> None:
        print(f"  link lost: {why}", file=sys.stderr)
        if on_link_lost is not None:
            on_link_lost(why)

    link = GloveLink(config, on_link_lost=lost,
                     on_link_restored=lambda identity: print("  link restored", file=sys.stderr), **callbacks)
    try:
        link.connect()
    except GloveConnectError as exc:
        raise CommandError(str(exc)) from None
    return link
