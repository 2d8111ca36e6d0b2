"""``swarmtouch sim swarm``: run the simulated Crazyflie swarm standalone.

Prints one cflib URI per drone, then serves them until interrupted. Any cflib script (ours, a
user's, cfclient) can fly the drones with those URIs.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

from swarmtouch.signals import Interrupts

GROUP = "sim"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "swarm", help="simulate N Crazyflies that cflib flies over UDP (CrazySim's ports)",
        description="Simulate N Crazyflies; drone i answers on udp://HOST:BASE_PORT+i.")
    parser.add_argument("--drones", type=int, default=4, help="number of drones (default 4)")
    parser.add_argument("--host", default="127.0.0.1",
                        help="address to listen on (default 127.0.0.1; 0.0.0.0 for other machines)")
    parser.add_argument("--base-port", type=int, default=19850,
                        help="UDP port of drone 0 (default 19850, as CrazySim); 0 picks free ports")
    parser.add_argument("--speed", type=float, default=1.0,
                        help="simulated seconds per real second (default 1.0)")
    parser.add_argument("--position-source", choices=("onboard", "extpos"), default="onboard",
                        help="'onboard': the drones know their position (like Lighthouse); "
                             "'extpos': only from positions the host sends (motion capture)")
    parser.add_argument("--controller", choices=("pid", "mellinger"), default="pid",
                        help="firmware controller (stabilizer.controller 1 or 2; default pid, the "
                             "firmware's; the shared real flights flew mellinger)")
    parser.add_argument("--noise", type=float, default=0.0, metavar="STD_M",
                        help="standard deviation of the onboard position estimate noise, metres")
    parser.add_argument("--status-every", type=float, default=0.0, metavar="S",
                        help="print positions every S seconds (default: never)")
    parser.add_argument("--truth-udp", metavar="HOST:PORT",
                        help="also send the true states (swarmtouch_sim.swarm.truth_stream) there, "
                             "for a motion-capture simulator in another process")
    parser.add_argument("--truth-rate", type=float, default=100.0, metavar="HZ",
                        help="rate of the truth stream in simulated time (default 100 Hz)")
    parser.add_argument("--counters-on-exit", action="store_true",
                        help="print each drone's packet counters as JSON lines when stopping")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from swarmtouch_sim.swarm import SimulatedSwarm, SwarmConfig, TruthSender
    from swarmtouch_sim.swarm.config import ControllerParams, EstimatorParams

    if args.drones < 1:
        print("--drones must be at least 1", file=sys.stderr)
        return 2
    if args.speed <= 0:
        print("--speed must be positive", file=sys.stderr)
        return 2
    try:
        config = SwarmConfig(n_drones=args.drones, host=args.host, base_port=args.base_port,
                             estimator=replace(EstimatorParams(), position_source=args.position_source,
                                               position_noise_std_m=args.noise),
                             controller=ControllerParams(kind=args.controller))
        swarm = SimulatedSwarm(config, clock="realtime", speed=args.speed)
    except (ValueError, OSError) as exc:
        print(f"cannot start the simulated swarm: {exc}", file=sys.stderr)
        return 1
    truth = None
    if args.truth_udp:
        host, _, port = args.truth_udp.rpartition(":")
        if not host or not port.isdigit() or args.truth_rate <= 0:
            print("--truth-udp wants HOST:PORT and --truth-rate a positive rate, e.g. "
                  "--truth-udp 127.0.0.1:19900 --truth-rate 100", file=sys.stderr)
            swarm.close()
            return 2
        truth = TruthSender(host, int(port))
        swarm.add_state_listener(truth, 1.0 / args.truth_rate)
    with Interrupts() as interrupts, swarm:
        stop = interrupts.event
        print(f"simulating {args.drones} Crazyflies (Ctrl-C to stop); cflib URIs:", flush=True)
        for uri in swarm.uris:
            print(uri, flush=True)
        while not stop.wait(args.status_every or 0.5):
            if args.status_every:
                st = swarm.states()
                line = "  ".join(f"{i}:({p[0]:+.2f},{p[1]:+.2f},{p[2]:.2f})"
                                 for i, p in enumerate(st.pos_m))
                print(f"t={st.t_s:7.2f}s {line}", flush=True)
        if args.counters_on_exit:
            for i in range(args.drones):
                print(json.dumps({"drone": i, **dataclasses.asdict(swarm.counters(i))}), flush=True)
    if truth is not None:
        truth.close()
    print("simulated swarm stopped", flush=True)
    return 0
