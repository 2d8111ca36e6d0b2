"""How far the study's response-time onset is from the moment the glove's motors start.

``study run`` measures response times from the Ack of the Play command (stimulus.py). The
firmware switches the first motors on and then encodes the Ack, so the Ack's arrival lags the
physical onset by its way back to the host; this script measures that lag against the glove
emulator's own motor clock (CLOCK_MONOTONIC, the clock time.monotonic() reads), over USB serial
at the UNO's 57600 baud and through the XBee emulators (API mode 2, with a radio latency to
stand for the air). Also: how much later the STARTED event reaches the study, and how long a
whole presentation takes against its nominal duration.

    .venv/bin/python bench/bench_study_onset.py            # 60 presentations per link
    .venv/bin/python bench/bench_study_onset.py --quick    # 15

The machine is shared: compare the rows of one run.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "host"), str(ROOT / "sim")]

from swarmtouch import protocol  # noqa: E402
from swarmtouch.links.glove.config import parse_glove_config  # noqa: E402
from swarmtouch.study.patterns import study_patterns  # noqa: E402
from swarmtouch.study.stimulus import GloveStimulus  # noqa: E402
from swarmtouch_sim.glove import GloveEmulator  # noqa: E402
from swarmtouch_sim.glove.xbee_emulator import XBeeModuleEmulator  # noqa: E402


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q / 100 * (len(ordered) - 1))))]


def row(name: str, values_s: list[float]) -> str:
    ms = [v * 1000 for v in values_s]
    return (f"  {name:<34} median {statistics.median(ms):7.2f}  p95 {percentile(ms, 95):7.2f}  "
            f"max {max(ms):7.2f} ms")


def measure(stimulus: GloveStimulus, glove: GloveEmulator, samples: int) -> dict[str, list[float]]:
    patterns = study_patterns(["CD", "EI"])  # first steps on different motors: every onset is a motor turning on
    lag, started, duration = [], [], []
    for i in range(samples):
        pattern = patterns[i % 2]
        mark = glove.mark()
        onset = stimulus.present(pattern)
        events = glove.wait_for(lambda ev: any(e.duty for e in ev), timeout_s=5.0, since=mark)
        motor_on_s = next(e.mono_s for e in events if e.duty)
        lag.append(onset.t_s - motor_on_s)
        glove_onset_ms = stimulus.started_ms(onset, pattern, timeout_s=2.0)
        started.append(time.monotonic() - onset.t_s if glove_onset_ms is not None else float("nan"))
        deadline = time.monotonic() + pattern.duration_ms / 1000 + 2.0
        while not stimulus.ended(onset, pattern) and time.monotonic() < deadline:
            stimulus.wait_for_event(0.05)
        duration.append(time.monotonic() - onset.t_s - pattern.duration_ms / 1000)
        if i % 10 == 9:
            print(f"    {i + 1}/{samples}", flush=True)
    return {"Ack onset - first motor on": lag, "STARTED seen by the study, after": started,
            "end seen - nominal duration": duration}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="15 presentations per link instead of 60")
    parser.add_argument("--radio-latency-ms", type=float, default=5.0, help="one-way XBee radio latency (default 5)")
    args = parser.parse_args()
    samples = 15 if args.quick else 60
    print(f"study onset vs. the glove emulator's motors, {samples} presentations of CD/EI per link "
          f"(each {study_patterns(['CD', 'EI'])[0].duration_ms / 1000:.1f} s)")
    for kind in ("serial", "xbee"):
        with GloveEmulator(clock="real", baud=protocol.UART_BAUD) as glove:
            xbee = None
            if kind == "serial":
                table = {"transport": "serial", "port": glove.port}
                title = f"USB serial, {protocol.UART_BAUD} baud"
            else:
                xbee = XBeeModuleEmulator(glove.port, api_mode=2).start()
                xbee.set_latency(args.radio_latency_ms / 1000)
                table = {"transport": "xbee", "port": xbee.port, "remote": f"{xbee.glove_address:016X}", "api_mode": 2}
                title = f"XBee API 2, radio {args.radio_latency_ms:g} ms each way"
            stimulus = GloveStimulus(parse_glove_config(table), study_patterns(["CD", "EI"]))
            try:
                stimulus.connect()
                print(f"{title}:", flush=True)
                results = measure(stimulus, glove, samples)
            finally:
                stimulus.close()
                if xbee is not None:
                    xbee.close()
        for name, values in results.items():
            print(row(name, [v for v in values if v == v]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
