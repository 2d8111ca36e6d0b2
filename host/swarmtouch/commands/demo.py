"""``swarmtouch demo``: the project's main job, the whole system in simulation.

Until the runtime lands (issue 7) this runs the most complete thing that exists and says so.
"""

from __future__ import annotations

import argparse

from swarmtouch.commands import protocol_info


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("demo", help="run the whole system in simulation")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    print("swarmtouch demo: the simulated runtime is not built yet; showing the glove protocol,")
    print("which is the part of the system that exists so far.\n")
    return protocol_info.run(args)
