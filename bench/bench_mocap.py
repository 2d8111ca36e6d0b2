"""Motion-capture costs: NatNet frame encode/decode per frame, and server-to-source latency.

Run from the repository root: ``python bench/bench_mocap.py`` (add ``--quick`` for a short run).
Prints figures only; the machine is shared, so compare ratios within one run.

- encode: the fake Motive server building one NAT_FRAMEOFDATA (scene sampling + packing);
- decode: the ``natnet`` package parsing it, ours (:mod:`swarmtouch.mocap.natnet_frame`, what the
  client uses for protocol 3.0 and later), then the source turning it into a MocapFrame;
- latency: from the server stamping a frame (monotonic clock) to the ``natnet`` source
  publishing it, over real loopback UDP, at 120 and 240 Hz, 4 and 50 bodies, unicast and
  multicast.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / "host"), str(ROOT / "sim")]

import natnet  # noqa: E402
from natnet.packet_buffer import PacketBuffer  # noqa: E402

from swarmtouch.mocap import MocapConnectError, create_source, parse_source_config  # noqa: E402
from swarmtouch.mocap.natnet_frame import read_frame  # noqa: E402
from swarmtouch.mocap.trajectory import FigureEightTrajectory  # noqa: E402
from swarmtouch_sim.mocap import FakeMotiveConfig, FakeMotiveServer, MocapScene  # noqa: E402
from swarmtouch_sim.mocap import natnet_wire as wire  # noqa: E402


def drones(count: int):
    poses = {f"cf{i}": ((0.3 * (i % 8), 0.3 * (i // 8), 1.0), (0.0, 0.0, 0.0, 1.0)) for i in range(count)}
    return lambda: poses


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def bench_codec(bodies: int, version: tuple[int, int], markers: bool, repeats: int) -> tuple[float, float, float, float, int]:
    scene = MocapScene(FigureEightTrajectory(), extra_bodies=drones(bodies - 1))
    server = FakeMotiveServer(scene, FakeMotiveConfig(natnet_version=version, realtime=False, stream_markers=markers))
    start = time.perf_counter()
    for i in range(repeats):
        packet = server._build_frame(i, i / 120.0)
    encode_us = (time.perf_counter() - start) / repeats * 1e6
    _, payload = wire.split_packet(packet)
    nat_version = natnet.Version(*version)
    start = time.perf_counter()
    for _ in range(repeats):
        frame = natnet.DataFrame.read_from_buffer(PacketBuffer(payload), nat_version)
    decode_us = (time.perf_counter() - start) / repeats * 1e6
    start = time.perf_counter()
    for _ in range(repeats):
        read_frame(payload, nat_version)
    fast_us = (time.perf_counter() - start) / repeats * 1e6
    source = create_source(parse_source_config({"type": "natnet"}))
    source._names = {i + 1: name for i, name in enumerate(m.name for m in scene.models())}
    start = time.perf_counter()
    for _ in range(repeats):
        source._on_frame(frame)
    convert_us = (time.perf_counter() - start) / repeats * 1e6
    return encode_us, decode_us, fast_us, convert_us, len(packet)


def bench_latency(bodies: int, rate_hz: float, multicast: bool, markers: bool, duration_s: float) -> list[float]:
    scene = MocapScene(FigureEightTrajectory(), extra_bodies=drones(bodies - 1))
    config = FakeMotiveConfig(rate_hz=rate_hz, multicast=multicast, stream_markers=markers)
    server = FakeMotiveServer(scene, config).start()
    source = create_source(parse_source_config({**server.natnet_source_settings(), "connect_timeout_s": 3.0})).start()
    clock_hz = server.config.clock_hz
    arrivals: dict[int, float] = {}
    transmits: dict[int, float] = {}
    source.add_listener(lambda frame, arrival_s: arrivals.__setitem__(frame.frame_number, arrival_s))
    source._client.on_data_frame_received_event.handlers.append(
        lambda df: transmits.__setitem__(df.prefix.frame_number, df.suffix.stamp_transmit / clock_hz)
    )
    time.sleep(duration_s)
    source.close()
    server.close()
    return [(arrivals[n] - transmits[n]) * 1e3 for n in arrivals if n in transmits]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats, shorter latency runs")
    args = parser.parse_args()
    repeats = 300 if args.quick else 2000
    duration_s = 1.5 if args.quick else 4.0

    print("NatNet frame codec, per frame (us); bodies incl. the hand; markers: 4 per body streamed too")
    print(f"{'version':>7} {'markers':>7} {'bodies':>6} {'bytes':>6} {'encode':>8} {'natnet decode':>14} "
          f"{'our decode':>11} {'to MocapFrame':>14}")
    for version in ((3, 1), (4, 1)):
        for markers in (True, False):
            for bodies in (1, 4, 16, 50):
                encode_us, decode_us, fast_us, convert_us, size = bench_codec(bodies, version, markers, repeats)
                print(
                    f"{version[0]}.{version[1]:<5} {'yes' if markers else 'no':>7} {bodies:>6} {size:>6} {encode_us:>8.1f} "
                    f"{decode_us:>14.1f} {fast_us:>11.1f} {convert_us:>14.1f}"
                )

    print("\nServer frame stamp -> source publish latency over loopback UDP (ms); server and source share")
    print("this process (and its GIL), so the 50-body rows carry both sides' cost")
    print(f"{'mode':>9} {'rate':>5} {'bodies':>6} {'markers':>7} {'frames':>6} {'p50':>7} {'p99':>7} {'max':>7}")
    for multicast in (False, True):
        for rate_hz, bodies, markers in ((120.0, 4, True), (240.0, 4, True), (120.0, 50, False), (240.0, 50, False), (240.0, 50, True)):
            mode = "multicast" if multicast else "unicast"
            try:
                latencies = bench_latency(bodies, rate_hz, multicast, markers, duration_s)
            except MocapConnectError as exc:
                print(f"{mode:>9} {rate_hz:>5.0f} {bodies:>6} {'yes' if markers else 'no':>7}  overloaded: {exc}")
                continue
            print(
                f"{mode:>9} {rate_hz:>5.0f} {bodies:>6} {'yes' if markers else 'no':>7} {len(latencies):>6} "
                f"{statistics.median(latencies):>7.3f} {percentile(latencies, 0.99):>7.3f} {max(latencies):>7.3f}"
            )


if __name__ == "__main__":
    main()
