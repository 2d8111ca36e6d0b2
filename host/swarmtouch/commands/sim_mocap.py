"""``swarmtouch sim mocap``: run the fake OptiTrack Motive server standalone.

It streams a hand (synthetic sweep, figure eight, hold, or a recorded CSV) as NatNet on this
machine until Ctrl-C, and prints the ``[mocap]`` settings that connect SwarmTouch to it.
"""

from __future__ import annotations

import argparse
import tomli_w

from swarmtouch.mocap.trajectory import HAND_PROFILES, hand_trajectory
from swarmtouch.signals import Interrupts

GROUP = "sim"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "mocap",
        help="run a fake OptiTrack Motive server (NatNet) streaming a simulated hand",
        description="Stream a simulated hand as OptiTrack Motive would, until Ctrl-C.",
    )
    parser.add_argument(
        "--hand", default="sweep", metavar="PROFILE_OR_CSV",
        help=f"hand motion: {', '.join(HAND_PROFILES)}, or a recorded CSV (default: sweep, back and forth)",
    )
    parser.add_argument("--peak-speed", type=float, default=1.0, metavar="M_PER_S", help="peak hand speed (default 1.0)")
    parser.add_argument("--speed", type=float, default=1.0, help="playback speed of a recorded CSV (default 1.0)")
    parser.add_argument("--rate", type=float, default=120.0, metavar="HZ", help="frame rate, 80-240 like Motive (default 120)")
    parser.add_argument("--natnet", default="4.1", choices=["3.0", "3.1", "4.0", "4.1"], help="NatNet version (default 4.1)")
    parser.add_argument("--multicast", action="store_true", help="stream multicast instead of unicast")
    parser.add_argument("--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1)")
    parser.add_argument("--command-port", type=int, default=1510, help="command port (default 1510, as Motive)")
    parser.add_argument("--data-port", type=int, default=1511, help="data port (default 1511, as Motive)")
    parser.add_argument("--multicast-address", default="239.255.42.99", help="multicast group (default Motive's)")
    parser.add_argument("--noise-mm", type=float, default=0.0, help="position noise, standard deviation in mm")
    parser.add_argument("--dropout", type=float, default=0.0, metavar="P", help="chance a body is lost in a frame")
    parser.add_argument("--y-up", action="store_true", help="stream y-up like Motive's default (the source then needs up_axis = \"y\")")
    parser.add_argument("--duration", type=float, default=None, metavar="S", help="stop after this many seconds")
    parser.add_argument("--obstacles", metavar="CSV", help="also stream these obstacles as rigid bodies of their names "
                        "(name,x_m,y_m[,z_m], e.g. a shared flight's obstacles.csv)")
    parser.set_defaults(func=run)


def _settings_toml(settings: dict, y_up: bool) -> str:
    if y_up:
        settings = {**settings, "up_axis": "y"}
    return tomli_w.dumps({"mocap": settings}).rstrip("\n")


def _obstacle_bodies(path: str):
    """A scene body feed: every obstacle of the CSV at its x, y (and z, default 1 m), not moving."""
    import csv

    from swarmtouch.obstacle_field import read_obstacles_csv

    specs = read_obstacles_csv(path)
    with open(path, newline="") as handle:
        heights = {row["name"]: float(row.get("z_m") or 1.0) for row in csv.DictReader(handle)}
    poses = {o.name: ((*o.center_m, heights[o.name]), (0.0, 0.0, 0.0, 1.0)) for o in specs}
    return lambda: poses


def run(args: argparse.Namespace) -> int:
    from swarmtouch_sim.mocap import FakeMotiveConfig, FakeMotiveServer, MocapScene, SceneConfig

    try:
        trajectory = hand_trajectory(args.hand, peak_speed_mps=args.peak_speed, loop=True, speed=args.speed)
        major, minor = (int(part) for part in args.natnet.split("."))
        obstacles = _obstacle_bodies(args.obstacles) if args.obstacles else None
        scene = MocapScene(
            trajectory, extra_bodies=obstacles,
            config=SceneConfig(
                position_noise_m=args.noise_mm / 1000.0, dropout_probability=args.dropout, up_axis="y" if args.y_up else "z"
            ),
        )
        config = FakeMotiveConfig(
            natnet_version=(major, minor), rate_hz=args.rate, multicast=args.multicast, host=args.host,
            command_port=args.command_port, data_port=args.data_port, multicast_address=args.multicast_address,
        )
    except ValueError as exc:  # ConfigError (a bad obstacle file) is one too
        print(f"swarmtouch sim mocap: {exc}")
        return 2
    try:
        server = FakeMotiveServer(scene, config).start()
    except OSError as exc:
        print(
            f"swarmtouch sim mocap: cannot serve on {args.host} ports {args.command_port}/{args.data_port}: "
            f"{exc.strerror}. Is Motive or another fake server running? Pick others with --command-port/--data-port."
        )
        return 1
    mode = f"multicast to {args.multicast_address}:{server.data_port}" if args.multicast else "unicast"
    print(
        f"Fake Motive (NatNet {args.natnet}, {mode}) on {args.host}: command port {server.command_port}, "
        f"data port {server.data_port}; streaming rigid body 'hand' ({args.hand}) at {args.rate:g} Hz."
    )
    print("Connect SwarmTouch with these settings in its config file:\n")
    print(_settings_toml(server.natnet_source_settings(), args.y_up))
    print("\nCtrl-C stops.", flush=True)
    try:
        with Interrupts() as interrupts:
            interrupts.event.wait(args.duration)
    finally:
        stats = server.stats()
        server.close()
    print(f"Sent {stats.frames_sent} frames ({stats.datagrams_sent} datagrams); requests: {stats.requests or 'none'}.")
    return 0
