"""Glove link benchmarks: latency from play() to the motor, command rate, XBee send stalls, and
how long play() ever blocks its caller.

Runs the real host stack (GloveLink, pyserial, digi-xbee) against the glove emulator (the
firmware's core, real-time clock) and the XBee module emulator, all on this machine:

    .venv/bin/python bench/bench_glove_link.py            # full run (a couple of minutes)
    .venv/bin/python bench/bench_glove_link.py --quick    # fewer samples
    .venv/bin/python bench/bench_glove_link.py --contention 2   # XBee section with 2 busy CPUs

digi-xbee's synchronous calls lose their wake-up when the sender thread is descheduled between
sending and waiting, so its stalls show on a loaded machine: ``--contention N`` runs N busy-loop
processes during the XBee send section only (bounded, killed after it).

The emulator stamps each motor change with CLOCK_MONOTONIC, the clock time.monotonic() reads,
so play() -> motor latency needs no pipe in between. The machine is shared: compare the rows of
one run, not runs of different days.
"""

from __future__ import annotations

import argparse
import contextlib
import multiprocessing
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "host"), str(ROOT / "sim")]

from digi.xbee.devices import RemoteXBeeDevice, XBeeDevice  # noqa: E402
from digi.xbee.exception import TimeoutException  # noqa: E402
from digi.xbee.models.address import XBee64BitAddress  # noqa: E402

from swarmtouch import protocol  # noqa: E402
from swarmtouch.links.glove.link import GloveLink  # noqa: E402
from swarmtouch.links.glove.config import parse_glove_config  # noqa: E402
from swarmtouch.links.glove.xbee_serial_iface import UrlSerialInterface  # noqa: E402
from swarmtouch_sim.glove import GloveEmulator  # noqa: E402
from swarmtouch_sim.glove.xbee_emulator import XBeeModuleEmulator  # noqa: E402

# Patterns whose first step drives different motors, so every play() shows up as a motor turning on.
ALTERNATING = ("CD", "EI")


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q / 100 * (len(ordered) - 1))))]


def ms(seconds: float) -> str:
    return f"{seconds * 1000:8.3f}"


def settings(kind: str, glove: GloveEmulator, xbee: XBeeModuleEmulator | None) -> dict:
    if kind == "serial":
        return {"transport": "serial", "port": glove.port}
    return {"transport": "xbee", "port": xbee.port, "remote": f"{xbee.glove_address:016X}", "api_mode": xbee.api_mode}


def play_to_motor(link: GloveLink, glove: GloveEmulator, samples: int) -> tuple[list[float], list[float]]:
    """Latency play() -> first motor turning on, and how long each play() call blocked."""
    latencies, blocked = [], []
    for i in range(samples):
        mark = glove.mark()
        start = time.monotonic()
        handle = link.play(ALTERNATING[i % 2], repeat=0)
        blocked.append(time.monotonic() - start)
        events = glove.wait_for(lambda ev: any(e.duty for e in ev), timeout_s=5.0, since=mark)
        latencies.append(next(e.mono_s for e in events if e.duty) - start)
        handle.wait(5.0)
    return latencies, blocked


def command_rate(link: GloveLink, commands: int) -> tuple[float, list[float]]:
    """Commands issued back to back (up to 32 queued): acked per second, and play() block times."""
    blocked = []
    handles = []
    start = time.monotonic()
    for i in range(commands):
        t = time.monotonic()
        handles.append(link.play(ALTERNATING[i % 2], repeat=0))
        blocked.append(time.monotonic() - t)
        if len(handles) >= 32:  # stay under the link's queue limit; the rest of the time is the glove's
            handles[-32].wait(10.0)
    results = [h.wait(10.0) for h in handles]
    elapsed = time.monotonic() - start
    failed = [r for r in results if r is None or not r.ok]
    if failed:
        print(f"    {len(failed)} of {commands} commands failed, e.g. {failed[0]}")
    return commands / elapsed, blocked


def stop_and_wait_latency(link: GloveLink, commands: int) -> tuple[list[float], list[float]]:
    """Each command waited for before the next: call -> Ack (the latency a lone command sees),
    and how long each play() call blocked."""
    latencies, blocked = [], []
    for i in range(commands):
        start = time.monotonic()
        handle = link.play(ALTERNATING[i % 2], repeat=0)
        blocked.append(time.monotonic() - start)
        result = handle.wait(10.0)
        latencies.append(result.latency_s if result is not None and result.ok else float("inf"))
    return latencies, blocked


def digi_sync_send(xbee: XBeeModuleEmulator, sends: int, timeout_s: float) -> list[float]:
    """digi-xbee's synchronous send_data, for comparison: each call's duration."""
    device = XBeeDevice(comm_iface=UrlSerialInterface(xbee.port, protocol.UART_BAUD), _sync_ops_timeout=timeout_s)
    device.open()
    remote = RemoteXBeeDevice(device, XBee64BitAddress.from_hex_string(f"{xbee.glove_address:016X}"))
    frame = protocol.encode_frame(protocol.Heartbeat(), 0)
    durations = []
    try:
        for _ in range(sends):
            start = time.monotonic()
            try:
                device.send_data(remote, frame)
            except TimeoutException:
                pass
            durations.append(time.monotonic() - start)
    finally:
        device.close()
    return durations


def _spin(seconds: float) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        pass


@contextlib.contextmanager
def cpu_contention(processes: int, limit_s: float = 300.0):
    """``processes`` busy loops for the duration of the block (each ends by itself after ``limit_s``)."""
    hogs = [multiprocessing.Process(target=_spin, args=(limit_s,), daemon=True) for _ in range(processes)]
    for hog in hogs:
        hog.start()
    try:
        yield
    finally:
        for hog in hogs:
            hog.terminate()
            hog.join()


def row(label: str, values: list[float]) -> str:
    return (f"  {label:<44} p50 {ms(statistics.median(values))} ms  p99 {ms(percentile(values, 99))} ms  "
            f"max {ms(max(values))} ms  (n={len(values)})")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="fewer samples (a smoke run)")
    parser.add_argument("--contention", type=int, default=0, metavar="N",
                        help="busy-loop processes during the XBee send section (default 0)")
    args = parser.parse_args()
    samples = 60 if args.quick else 300
    rate_commands = 300 if args.quick else 2000
    xbee_sends = 1000 if args.quick else 10_000
    digi_sends = 200 if args.quick else 3000
    worst_block: list[float] = []

    print("glove link benchmark (GloveLink + pyserial / digi-xbee -> emulators -> firmware core, real time)")
    for paced in (False, True):
        baud = protocol.UART_BAUD if paced else 0
        print(f"\nUART {'paced at %d baud' % baud if paced else 'unpaced (pty speed)'}:")
        for kind in ("serial", "xbee"):
            with GloveEmulator(clock="real", baud=baud) as glove:
                xbee = XBeeModuleEmulator(glove.port, api_mode=2).start() if kind == "xbee" else None
                try:
                    with GloveLink(parse_glove_config(settings(kind, glove, xbee))) as link:
                        link.connect()
                        latency, blocked = play_to_motor(link, glove, samples)
                        worst_block += blocked
                        print(row(f"{kind}: play() -> motor on", latency))
                        lone, blocked = stop_and_wait_latency(link, samples)
                        worst_block += blocked
                        print(row(f"{kind}: play() -> Ack (one at a time)", lone))
                        rate, blocked = command_rate(link, rate_commands)
                        worst_block += blocked
                        print(f"  {kind + ': commands acked per second':<44} {rate:8.0f} /s  "
                              f"(~{2 * rate:.0f} glove frames/s both ways; stop-and-wait)")
                finally:
                    if xbee is not None:
                        xbee.close()

    load = f", {args.contention} busy CPU loops running" if args.contention else ""
    print(f"\n{xbee_sends} commands through digi-xbee (API 2, unpaced{load}), one at a time, each a Transmit "
          "Request + Status + the glove's Ack:")
    with GloveEmulator(clock="real") as glove, XBeeModuleEmulator(glove.port, api_mode=2) as xbee, \
            cpu_contention(args.contention):
        with GloveLink(parse_glove_config(settings("xbee", glove, xbee))) as link:
            link.connect()
            latencies, blocked = stop_and_wait_latency(link, xbee_sends)
            worst_block += blocked
            stalls = sum(1 for x in latencies if x > 0.050)
            print(row("call -> Ack", latencies))
            print(f"  {'commands longer than 50 ms':<44} {stalls:8d}")
            print(f"  {'transport counters':<44} {dict(link.counters().transport)}")
        timeout_s = 0.5
        durations = digi_sync_send(xbee, digi_sends, timeout_s)
        stalls = sum(1 for d in durations if d > 0.050)
        print(f"\ndigi-xbee's synchronous send_data for comparison ({digi_sends} sends, its timeout set to {timeout_s} s):")
        print(row("send_data() duration", durations))
        print(f"  {'sends that stalled > 50 ms':<44} {stalls:8d}   (each then waited out the whole timeout)")

    print(f"\n{'longest play() call (all runs above)':<46} {ms(max(worst_block))} ms  "
          f"p99 {ms(percentile(worst_block, 99))} ms  (n={len(worst_block)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
