"""A bounded libFuzzer run of the glove (frame reader + dispatch + scheduler), seeded from the
protocol's test vectors. Its duration is SWARMTOUCH_FUZZ_SECONDS: 20 s by default, so `make test`
keeps within its 5-minute budget (it was 60 s), and 600 s in `make fuzz` for a longer search."""

from __future__ import annotations

import json
import os
import subprocess

from tests.firmware.native import BUILD, ROOT, make
from swarmtouch import protocol

FUZZ_SECONDS = int(os.environ.get("SWARMTOUCH_FUZZ_SECONDS", "20"))
TIME_ESCAPE = b"\xf5"


def _seed_corpus(directory) -> int:
    vectors = json.loads((ROOT / "protocol" / "vectors.json").read_text())
    seeds = [bytes.fromhex(v["hex"]) for v in vectors["valid"] + vectors["invalid"] + vectors["streams"]]
    # Random mutation cannot forge a CRC, so seed every command the scheduler acts on.
    steps = (protocol.Step((3, 0, 1, 0, 2), 40, 10), protocol.Step((0, 2, 0, 2, 0), 25, 0))
    commands = [protocol.Play(p.id, repeat, priority) for p in protocol.BUILTIN_PATTERNS.values() for repeat, priority in ((0, 1), (1, 0), (3, 2))]
    commands += [
        protocol.DefinePattern(slot=1, steps=steps),
        protocol.Play(protocol.CUSTOM_PATTERN_BASE + 1, 0, 0),
        protocol.TestMotor(motor=2, duty=99, duration_ms=120, priority=0),
        protocol.SetCalibration(duty=tuple(range(30, 45)), kick_ms=15, save=1),
        protocol.Stop(), protocol.Heartbeat(), protocol.GetStatus(),
    ]
    plays = [protocol.encode_frame(c, i) for i, c in enumerate(commands)]
    # Frames followed by the passage of time reach step boundaries, repeats and the watchdog.
    seeds += [p + TIME_ESCAPE + b"\xff" + TIME_ESCAPE + b"\x40" for p in plays]
    seeds.append(b"".join(plays) + TIME_ESCAPE + b"\x90")
    for i, seed in enumerate(seeds):
        (directory / f"seed-{i:03d}").write_bytes(seed)
    return len(seeds)


def test_fuzzing_finds_no_crash_and_no_stuck_motor(tmp_path):
    make("fuzz")
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    assert _seed_corpus(corpus) > 50
    result = subprocess.run(
        [
            str(BUILD / "fuzz" / "fuzz_glove"), str(corpus),
            f"-max_total_time={FUZZ_SECONDS}", "-timeout=10", "-rss_limit_mb=2048",
            "-max_len=512", "-print_final_stats=1", f"-artifact_prefix={tmp_path}/",
        ],
        capture_output=True, text=True, timeout=FUZZ_SECONDS + 120,
    )
    crashes = sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(("crash-", "timeout-", "oom-")))
    assert result.returncode == 0 and not crashes, f"fuzzer found {crashes}:\n{result.stderr[-4000:]}"
    assert "Done" in result.stderr, result.stderr[-2000:]
