"""The ``swarmtouch`` command line.

Each command lives in its own module under :mod:`swarmtouch.commands` and exposes
``register(subparsers)``; a module with ``GROUP = "name"`` registers under
``swarmtouch NAME ...`` (for example ``swarmtouch sim swarm``). Add a command by adding its
module to :data:`COMMAND_MODULES`.
"""

from __future__ import annotations

import argparse
import importlib
import sys

COMMAND_MODULES: tuple[str, ...] = (
    "swarmtouch.commands.demo",
    "swarmtouch.commands.protocol_info",
    "swarmtouch.commands.sim_mocap",
    "swarmtouch.commands.sim_glove_avr",
    "swarmtouch.commands.formation",
    "swarmtouch.commands.sim_swarm",
    "swarmtouch.commands.replay_flight",
    "swarmtouch.commands.glove",
    "swarmtouch.commands.sim_glove",
    "swarmtouch.commands.run",
    "swarmtouch.commands.plot",
    "swarmtouch.commands.study",
    "swarmtouch.commands.link_host",
)

GROUP_HELP = {
    "sim": "run a simulator standalone (swarm, glove, motion capture)",
    "glove": "talk to the vibrotactile glove",
    "study": "run and analyse the tactile-pattern user study",
}


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser with every registered command."""
    parser = argparse.ArgumentParser(
        prog="swarmtouch",
        description="Guide a Crazyflie swarm with your hand and feel it on a vibrotactile glove.",
    )
    from swarmtouch import __version__

    parser.add_argument("--version", action="version", version=f"swarmtouch {__version__}")
    top = parser.add_subparsers(dest="command", metavar="COMMAND")
    groups: dict[str, argparse._SubParsersAction] = {}
    for name in COMMAND_MODULES:
        module = importlib.import_module(name)
        group = getattr(module, "GROUP", None)
        if group is None:
            module.register(top)
            continue
        if group not in groups:
            group_parser = top.add_parser(group, help=GROUP_HELP.get(group, ""))
            groups[group] = group_parser.add_subparsers(dest=f"{group}_command", metavar="COMMAND")
            group_parser.set_defaults(func=lambda args, p=group_parser: p.print_help() or 2)
        module.register(groups[group])
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    from swarmtouch.paramsets import ConfigError

    try:
        return int(func(args) or 0)
    except ConfigError as exc:
        # Bad input gets one line that says what to fix, never a traceback (exit 1).
        print(f"swarmtouch {args.command}: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
